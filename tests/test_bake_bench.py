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
