"""Memory budget (issue 7): a mesh too big for memory fails with a clear ResourceError before
anything big is read; header counts are peeked without reading the file."""

from __future__ import annotations

import os

import pytest

from meshtool.errors import MeshtoolError, ResourceError
from meshtool.resources import (BYTES_PER_FACE, BYTES_PER_VERTEX, check_file_memory,
                                check_memory, declared_counts, estimate_bytes,
                                available_memory_bytes)

import hardcases as hc

V, F, N = hc.base_mesh()


def test_estimate_is_linear_in_faces_and_vertices():
    from meshtool.resources import FIXED_BYTES
    assert estimate_bytes(0, 0) == FIXED_BYTES > 0
    assert estimate_bytes(2_000_000, 0) - estimate_bytes(1_000_000, 0) == 1_000_000 * BYTES_PER_FACE
    assert estimate_bytes(0, 10) - estimate_bytes(0, 0) == 10 * BYTES_PER_VERTEX


def test_check_memory_raises_resource_error_naming_the_path():
    with pytest.raises(ResourceError) as info:
        check_memory(20_000_001, 10_000_000, "big mesh.ply", budget_bytes=2**30)
    msg = str(info.value)
    assert msg.startswith("big mesh.ply: mesh of 20,000,001 faces and 10,000,000 vertices needs about ")
    assert "more than the memory budget of 1.00 GiB" in msg
    assert isinstance(info.value, MeshtoolError)


def test_check_memory_passes_within_the_budget_and_at_its_edge():
    need = estimate_bytes(1000, 500)
    assert check_memory(1000, 500, "x.ply", budget_bytes=need) == need     # equal fits
    with pytest.raises(ResourceError):
        check_memory(1000, 500, "x.ply", budget_bytes=need - 1)


def test_available_memory_is_positive_and_below_total():
    avail = available_memory_bytes()
    assert avail is not None and avail > 0
    total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    assert avail <= total


@pytest.mark.parametrize("name, data", [
    ("m.ply", lambda: hc.ply_binary(V, F, N)),
    ("a.ply", lambda: hc.ply_ascii(V, F, N)),
    ("m.stl", lambda: hc.stl_binary(V, F)),
    ("a.stl", lambda: hc.stl_ascii(V, F)),
    ("m.off", lambda: hc.off_ascii(V, F)),
    ("m.obj", lambda: hc.obj_text(V, F, N)),
    ("m.glb", lambda: hc.glb_bytes(V, F, N)),
])
def test_declared_counts_match_the_file(tmp_path, name, data):
    path = hc.write(tmp_path, name, data())
    nf, nv = declared_counts(path)
    assert nf == len(F)
    assert nv == (3 * len(F) if name.endswith(".stl") else len(V))


def test_declared_counts_of_gltf_follow_node_instances(tmp_path):
    path = hc.gltf_files(tmp_path, "inst", V, F, N)
    import json
    doc = json.loads(path.read_text())
    doc["nodes"] = [{"children": [1, 2]}, {"mesh": 0}, {"mesh": 0}]
    path.write_text(json.dumps(doc))
    assert declared_counts(path) == (2 * len(F), 2 * len(V))


def test_declared_counts_of_obj_across_chunk_boundaries(tmp_path):
    # 16 MiB chunks: put many face records so that some straddle a boundary
    line = b"f 1 2 3\n"
    n = (1 << 24) // len(line) + 1000
    path = hc.write(tmp_path, "many.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n" + line * n)
    assert declared_counts(path) == (n, 3)


def _sparse_ply(tmp_path, n_faces, n_vertices):
    """A binary PLY whose header claims n_faces and whose size matches (a sparse file)."""
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {n_vertices}\n"
              "property float x\nproperty float y\nproperty float z\n"
              f"element face {n_faces}\nproperty list uchar int vertex_indices\nend_header\n").encode()
    path = tmp_path / "huge.ply"
    with open(path, "wb") as fh:
        fh.write(header)
        fh.truncate(len(header) + 12 * n_vertices + 13 * n_faces)
    return path


def test_20m_face_header_fails_the_budget_before_reading(tmp_path):
    path = _sparse_ply(tmp_path, 20_000_000, 10_000_000)
    assert declared_counts(path) == (20_000_000, 10_000_000)
    with pytest.raises(ResourceError) as info:
        check_file_memory(path, budget_bytes=2**30)
    assert str(info.value).startswith(f"{path}: mesh of 20,000,000 faces")
    # within a big enough budget the same file passes the check
    assert check_file_memory(path, budget_bytes=estimate_bytes(20_000_000, 10_000_000))


def test_header_beyond_any_machine_fails_against_available_memory(tmp_path):
    path = hc.write(tmp_path, "lie.ply", hc.ply_binary(V, F, header_faces=10**13))
    with pytest.raises(ResourceError) as info:
        check_file_memory(path)
    assert "more than the available memory" in str(info.value)


def test_binary_stl_count_is_trusted_only_when_the_size_agrees(tmp_path):
    ok = hc.write(tmp_path, "ok.stl", hc.stl_binary(V, F))
    assert declared_counts(ok)[0] == len(F)
    lie = hc.write(tmp_path, "lie.stl", hc.stl_binary(V, F, count=4_000_000_000))
    nf, _ = declared_counts(lie)
    assert nf == 0          # not an ASCII STL either: no facets counted, the reader reports it


@pytest.mark.parametrize("ext", [".ply", ".stl", ".off", ".obj", ".glb", ".gltf"])
@pytest.mark.parametrize("data", [b"", b"\x00" * 100, b"glTF\x02\x00\x00\x00" + b"\xff" * 30,
                                  b"ply\nelement face 99999999999999999999999\nend_header\n",
                                  b"OFF BINARY\n\x01", b"{\"nodes\": [{\"children\": [0]}], \"scenes\": [{\"nodes\": [0]}]}"])
def test_declared_counts_never_raises(tmp_path, ext, data):
    path = hc.write(tmp_path, "junk" + ext, data)
    got = declared_counts(path)
    assert got is None or (len(got) == 2 and min(got) >= 0)
    if got is not None:
        check_file_memory(path, budget_bytes=10**30)


def test_declared_counts_of_missing_file_is_none(tmp_path):
    assert declared_counts(tmp_path / "nope.ply") is None
    assert check_file_memory(tmp_path / "nope.ply") is None


def test_bake_cli_refuses_a_mesh_too_big_for_memory_before_reading_it(tmp_path, capsys):
    """The pipeline calls check_file_memory before loading: a sparse PLY whose header and size
    agree on 2e9 faces (26 GB, nothing allocated on disk) fails with one clear error line
    (ResourceError), and the other file of the batch is baked."""
    from meshtool.cli import main
    src = tmp_path / "in"
    src.mkdir()
    big = _sparse_ply(src, 2_000_000_000, 1_000_000_000)
    hc.write(src, "ok.ply", hc.ply_binary(V, F, N))
    rc = main(["bake", str(src), "-o", str(tmp_path / "out"), "--jobs", "1", "--quiet"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert rc == 1
    assert lines == [lines[0]] and lines[0].startswith(f"error: {big}: mesh of 2,000,000,000 faces")
    assert "more than the available memory" in lines[0] and "Traceback" not in err
    assert (tmp_path / "out" / "ok.ply").is_file()
    assert not (tmp_path / "out" / "huge.ply").exists()


def test_declared_counts_of_a_gltf_node_dag_is_unknown_not_exponential(tmp_path):
    """Node k has node k+1 as a child twice: 2^40 instances if walked as a tree. Invalid glTF
    (a node with two parents): no count (the reader reports it), and no exponential walk."""
    import json
    path = hc.gltf_files(tmp_path, "dag", V, F, N)
    doc = json.loads(path.read_text())
    doc["nodes"] = [{"children": [k + 1, k + 1]} for k in range(40)] + [{"mesh": 0}]
    doc["scenes"] = [{"nodes": [0]}]
    path.write_text(json.dumps(doc))
    with hc.time_bound(5):
        assert declared_counts(path) is None
        assert check_file_memory(path, budget_bytes=1) is None
