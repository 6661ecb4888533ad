"""Peak memory of the bake path (issue 3: a lean pipeline). tracemalloc counts every numpy
buffer exactly, so the peak of each stage (read + normals, flags, write) of a positions-only
binary PLY is a deterministic figure (no timing involved). The bounds have room for allocator
detail but not for one more (F, 3) int64 copy of the faces (24 B/face) in a stage."""

from __future__ import annotations

import tracemalloc

import hardcases as hc

from meshtool.io.ply_write import WRITE_ROWS
from meshtool.loading import load
from meshtool.pipeline import bake, save

# measured 2026-12-12 at 0.48M and 5.1M faces, peak bytes per face of each stage (before the
# reader's and compute_normals' copies were removed, the per-face material arrays of a
# scene-less bake and the float32 copies of the face properties: 118 / 107 / +16 B/face)
LOAD_BYTES_PER_FACE = 56      # 52 since 2026-12-24 (int32 faces from the PLY's `int` list, the
#                              prepared positions freed before the areas), smooth normals
# the default policy for a file without normals (a 30 degree crease split, batch issue 14)
# finds the smooth fans of every vertex even where nothing splits: 267 B/face measured
# 2026-12-17 at 0.48M faces; a regression against the smooth load, to bring down with issue 17
# item 3 (the bake near the I/O limit)
LOAD_CREASE_BYTES_PER_FACE = 290
BAKE_BYTES_PER_FACE = 80      # 69 since 2026-12-24 (the mesh, eta, bound, flags, float32 normals)


def _stage_peaks(path, out, crease_angle_deg=None) -> dict:
    """Peak traced bytes of load, bake and save, and the bytes held when save starts."""
    peaks = {}
    tracemalloc.start()
    try:
        mesh = load(path, crease_angle_deg=crease_angle_deg)
        peaks["load"] = tracemalloc.get_traced_memory()[1]
        tracemalloc.reset_peak()
        result = bake(mesh)
        peaks["bake"] = tracemalloc.get_traced_memory()[1]
        peaks["held"] = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        save(result, out)
        peaks["save"] = tracemalloc.get_traced_memory()[1]
        return peaks
    finally:
        tracemalloc.stop()


def test_peak_memory_of_load_bake_save_per_face(tmp_path):
    v, f, _ = hc.base_mesh(490, curvature=0.3)
    src = hc.write(tmp_path, "big.ply", hc.ply_binary(v, f, None))
    small = hc.write(tmp_path, "small.ply", hc.ply_binary(*hc.base_mesh(8)[:2], None))
    _stage_peaks(small, tmp_path / "warm.ply", "auto")   # kernels loaded (or compiled) untraced
    p = _stage_peaks(src, tmp_path / "out.ply")
    n_f, n_v = len(f), len(v)
    assert p["load"] / n_f <= LOAD_BYTES_PER_FACE, p
    crease = _stage_peaks(src, tmp_path / "out_crease.ply", "auto")
    assert crease["load"] / n_f <= LOAD_CREASE_BYTES_PER_FACE, crease
    assert p["bake"] / n_f <= BAKE_BYTES_PER_FACE, p
    # the writer: one reused block per element (face record 13 + 4 x 4 bytes, vertex record
    # 6 x 4 bytes) and the float32 quality; the other face properties are cast per block
    blocks = min(n_f, WRITE_ROWS) * (13 + 16) + min(n_v, WRITE_ROWS) * 24
    assert p["save"] - p["held"] <= 1.2 * (blocks + 4 * n_f), p
    assert (tmp_path / "out.ply").stat().st_size > 29 * n_f
