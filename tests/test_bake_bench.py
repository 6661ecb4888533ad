"""The bake benchmark compares like with like (no timings are checked)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np


def _header(path):
    data = path.read_bytes()
    return data[: data.index(b"end_header")].decode().splitlines()


def test_bench_input_and_bare_io_write_the_same_layout(tmp_path):
    import plyfile
    from meshtool.bench.bake import _BARE_IO, write_input_ply
    from meshtool.batch import bake_files
    src = tmp_path / "in.ply"
    n = write_input_ply(src, 2000)
    ply = plyfile.PlyData.read(str(src))
    assert ply["face"].count == n and n > 1500
    assert [p.name for p in ply["vertex"].properties] == ["x", "y", "z"]
    bare = tmp_path / "bare.ply"
    subprocess.run([sys.executable, "-c", _BARE_IO, str(src), str(bare)], check=True,
                   timeout=120)
    (r,) = bake_files([src], tmp_path / "out", jobs=1, summary=False, crease_angle_deg=None)
    ours = [l for l in _header(tmp_path / "out" / "in.ply") if not l.startswith("comment")]
    theirs = [l for l in _header(bare) if not l.startswith("comment")]
    assert ours == theirs                           # same elements, properties and types
    a = plyfile.PlyData.read(str(bare))
    np.testing.assert_array_equal(np.stack(a["face"]["vertex_indices"]),
                                  np.stack(ply["face"]["vertex_indices"]))


def test_stage_times_reach_summary_json_and_the_bench(tmp_path):
    """Each baked file's summary.json entry holds its stage times and the peak resident
    memory at the end of each stage (what ``bench bake`` prints); the output's own record
    holds neither (the same input gives the same bytes)."""
    import json

    from meshtool.batch import bake_files
    from meshtool.bench.bake import _stages, write_input_ply
    src = tmp_path / "in.ply"
    write_input_ply(src, 2000)
    (r,) = bake_files([src], tmp_path / "out", jobs=1, crease_angle_deg=None)
    stages = _stages(tmp_path / "out")
    assert list(stages) == ["read", "normals", "bake", "write"] == list(r.stages)
    peaks = [s["peak_rss_bytes"] for s in stages.values()]
    assert peaks == sorted(peaks) and peaks[0] > 10 * 2**20          # it only grows
    assert all(s["seconds"] >= 0 for s in stages.values())
    assert sum(s["seconds"] for s in stages.values()) <= r.seconds
    head = (tmp_path / "out" / "in.ply").read_bytes().split(b"end_header")[0]
    assert b"stages" not in head and b"peak_rss" not in head
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["files"][0]["stages"] == stages
