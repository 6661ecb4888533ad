"""The lean bake of issue 17 item 3: faces in 32 bits where the file stores them so, a
bake_file that keeps only the float32 normals it writes, and the statistics without (F,)
temporaries. Each of these changes memory only: the flags, criteria and output bytes are the
ones of the int64 / float64 path, bit for bit."""

from __future__ import annotations

import tracemalloc

import hardcases as hc
import numpy as np
import pytest

from meshtool.bake.file import bake_file
from meshtool.bake.records import BakeParameters
from meshtool.io import read_asset
from meshtool.kernels.geometry import index_dtype
from meshtool.loading import load
from meshtool.mesh import Mesh
from meshtool.pipeline import bake, save


@pytest.mark.parametrize("dtype, kept", [
    (np.int8, np.int32), (np.uint8, np.int32), (np.int16, np.int32), (np.uint16, np.int32),
    (np.int32, np.int32), (np.uint32, np.int64), (np.int64, np.int64), (np.uint64, np.int64)])
def test_index_dtype(dtype, kept):
    assert index_dtype(np.zeros((2, 3), dtype=dtype)) == kept


def _ply(tmp_path, index_type: str, n: int = 30):
    v, f, _ = hc.base_mesh(n, curvature=0.4)
    data = hc.ply_binary(v, f, None)
    if index_type != "int":      # the same bytes: uint32 indices below 2^31 read the same
        data = data.replace(b"property list uchar int vertex_indices",
                            f"property list uchar {index_type} vertex_indices".encode())
    return hc.write(tmp_path, f"m_{index_type}.ply", data), f


@pytest.mark.parametrize("index_type, kept", [("int", np.int32), ("uint", np.int64)])
def test_ply_faces_keep_32_bits_where_signed(tmp_path, index_type, kept):
    path, f = _ply(tmp_path, index_type)
    asset = read_asset(path)
    assert asset.faces.dtype == kept and not asset.faces.flags.writeable
    np.testing.assert_array_equal(asset.faces, f)
    mesh = load(path)
    assert mesh.faces.dtype == kept


def test_int32_and_int64_faces_bake_the_same_bytes(tmp_path):
    path, _ = _ply(tmp_path, "int")
    m32 = load(path, crease_angle_deg=None)
    m64 = m32.replace(faces=np.asarray(m32.faces, dtype=np.int64))
    assert m32.faces.dtype == np.int32 and m64.faces.dtype == np.int64
    r32, r64 = bake(m32), bake(m64)
    for name in ("eta", "bound", "normalize", "vertex_normals"):
        assert getattr(r32, name).tobytes() == getattr(r64, name).tobytes(), name
    save(r32, tmp_path / "a.ply")
    save(r64, tmp_path / "b.ply")
    assert (tmp_path / "a.ply").read_bytes() == (tmp_path / "b.ply").read_bytes()


@pytest.mark.parametrize("crease", [None, 20.0])
def test_with_stored_normals_bakes_the_same(tmp_path, crease):
    """Vertex normals (no crease) and split corner normals (a 20 degree crease on the curved
    patch): float32 in the mesh, the face areas carried over, the same bake."""
    path, _ = _ply(tmp_path, "int", 12)
    mesh = load(path, crease_angle_deg=crease)
    stored = mesh.with_stored_normals()
    normals = stored.vertex_normals if crease is None else stored.corner_normals
    assert normals.dtype == np.float32
    assert stored.__dict__["_face_areas"] is mesh.__dict__["_face_areas"]
    assert stored.with_stored_normals() is stored
    a, b = bake(mesh), bake(stored)
    for name in ("eta", "bound", "normalize"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    for key in ("faces_normalize", "skip_rate", "skip_rate_area", "eta_max", "eta_mean",
                "faces_undefined", "faces_degenerate"):
        assert getattr(a.stats, key) == getattr(b.stats, key), key
    save(a, tmp_path / "a.ply")
    save(b, tmp_path / "b.ply")
    assert (tmp_path / "a.ply").read_bytes() == (tmp_path / "b.ply").read_bytes()


def test_with_stored_normals_of_a_mesh_built_in_memory():
    n = np.tile([0.0, 0.0, 1.0], (3, 1))
    m = Mesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 2]],
             corner_normals=None, vertex_normals=n)
    s = m.with_stored_normals()
    assert s.vertex_normals.dtype == np.float32 and s.faces.dtype == m.faces.dtype
    assert bake(s).normalize.tolist() == bake(m).normalize.tolist() == [False]


#: bake_file's traced peak of a positions-only binary PLY (int32 faces, smooth normals): the
#: faces 12 B/face, positions 12, prepared positions 12 and the float64 normals 12 while
#: the normals are computed; then the areas 8, float32 normals 6, eta and bound 16. Measured
#: 2026-12-24: 57 B/face at 0.48M faces. The bound has room for allocator detail, not for
#: one more (F, 3) int32 copy of the faces (12 B/face).
BAKE_FILE_BYTES_PER_FACE = 64


def test_bake_file_peak_memory_per_face(tmp_path, monkeypatch):
    """As at 21M faces: the output goes through the direct writer (its two staging buffers
    are a fixed 32 MB, mapped, not traced), not the buffered one that packs a small file's
    element in one block."""
    import meshtool.io.ply_write as pw
    monkeypatch.setattr(pw, "DIRECT_BYTES", 1 << 20)
    v, f, _ = hc.base_mesh(490, curvature=0.3)
    src = hc.write(tmp_path, "big.ply", hc.ply_binary(v, f, None))
    small = hc.write(tmp_path, "small.ply", hc.ply_binary(*hc.base_mesh(8)[:2], None))
    params = BakeParameters(crease_angle_deg=None)
    bake_file(small, tmp_path / "warm.ply", params=params)   # kernels loaded, untraced
    tracemalloc.start()
    try:
        bake_file(src, tmp_path / "out.ply", params=params)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak / len(f) <= BAKE_FILE_BYTES_PER_FACE, peak / len(f)
