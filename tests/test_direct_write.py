"""Large files: outputs are written with O_DIRECT (meshtool.io.atomic.DirectWriter), the same
bytes as the buffered writer for any record size and staging capacity, a file system that
refuses direct I/O at open or at a write gets the buffered path, and the atomic protocol holds;
large PLY inputs are memory-mapped (meshtool.resolve.read_file_view), read as from bytes."""

from __future__ import annotations

import errno
import os

import numpy as np
import pytest

import meshtool
from meshtool.io import atomic, ply_write
from meshtool.io.ply_write import PlyElement, PlyProperty


@pytest.fixture
def direct(tmp_path):
    """Skip where the file system of the test's folder refuses O_DIRECT (the writers then
    take the buffered path, which the rest of the suite tests)."""
    w = atomic.DirectWriter.open(tmp_path / ".probe")
    if w is None:
        pytest.skip(f"O_DIRECT is refused in {tmp_path} (file system without direct I/O)")
    w.close()
    os.unlink(tmp_path / ".probe")


def _elements(n_vertices=5003, n_faces=9001, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n_vertices, 3))
    f = rng.integers(0, n_vertices, size=(n_faces, 3))
    q = rng.random(n_faces)
    tag = rng.integers(0, 255, size=n_faces).astype(np.uint8)
    return [PlyElement("vertex", n_vertices, (PlyProperty(("x", "y", "z"), v, np.dtype("<f4")),)),
            PlyElement("face", n_faces, (
                PlyProperty(("vertex_indices",), f, np.dtype("<i4"), np.dtype("u1")),
                PlyProperty(("quality",), q, np.dtype("<f8")),
                PlyProperty(("tag",), tag, np.dtype("u1"))))]


def _buffered(tmp_path, elements, record=None, name="buffered.ply"):
    out = tmp_path / name
    old = ply_write.DIRECT_BYTES
    ply_write.DIRECT_BYTES = 1 << 62
    try:
        ply_write.write_elements(out, elements, comments=[("comment", "hi")], record=record)
    finally:
        ply_write.DIRECT_BYTES = old
    return out.read_bytes()


@pytest.mark.parametrize("capacity", [4096, 3 * 4096, 1 << 20])
def test_direct_bytes_equal_buffered_bytes(direct, tmp_path, monkeypatch, capacity):
    """Records of 24 and 22 bytes against 4096-byte alignment, a staging buffer smaller than
    a block of records (many flushes, rows per block cut to fit) or larger than the file."""
    elements = _elements()
    want = _buffered(tmp_path, elements, {"a": 1})
    calls = []
    real_open = atomic.DirectWriter.open.__func__

    def open_small(cls, path, capacity_=None):
        w = real_open(cls, path, capacity)
        calls.append(w)
        return w

    monkeypatch.setattr(ply_write, "DIRECT_BYTES", 0)
    monkeypatch.setattr(atomic.DirectWriter, "open", classmethod(open_small))
    size = ply_write.write_elements(tmp_path / "d.ply", elements, comments=[("comment", "hi")],
                                    record={"a": 1})
    assert len(calls) == 1 and calls[0] is not None      # the direct path ran
    assert (tmp_path / "d.ply").read_bytes() == want and size == len(want)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["buffered.ply", "d.ply"]


def test_direct_write_with_a_pending_checksum(direct, tmp_path, monkeypatch):
    from concurrent.futures import Future
    elements = _elements(n_vertices=700, n_faces=1300)
    want = _buffered(tmp_path, elements, {"checksum": "c" * 40})
    fut = Future()
    fut.set_result("c" * 40)
    monkeypatch.setattr(ply_write, "DIRECT_BYTES", 0)
    ply_write.write_elements(tmp_path / "p.ply", elements, comments=[("comment", "hi")],
                             record={"checksum": ply_write.Pending("0" * 40, fut)})
    assert (tmp_path / "p.ply").read_bytes() == want


def test_no_direct_io_at_open_or_at_a_write_falls_back_to_buffered(direct, tmp_path, monkeypatch):
    elements = _elements(n_vertices=3000, n_faces=4000)
    want = _buffered(tmp_path, elements)
    monkeypatch.setattr(ply_write, "DIRECT_BYTES", 0)
    refused = []

    def no_direct(path, flags, mode=0o777):
        if flags & os.O_DIRECT:
            refused.append(path)
            raise OSError(errno.EINVAL, "Invalid argument")
        return real(path, flags, mode)

    real = os.open
    monkeypatch.setattr(atomic.os, "open", no_direct)
    ply_write.write_elements(tmp_path / "a.ply", elements, comments=[("comment", "hi")])
    monkeypatch.setattr(atomic.os, "open", real)
    assert refused and (tmp_path / "a.ply").read_bytes() == want
    # opened with O_DIRECT, but the first direct write is refused: the rest goes buffered
    real_write = os.write
    seen = []

    def write(fd, data):
        import fcntl
        if fcntl.fcntl(fd, fcntl.F_GETFL) & os.O_DIRECT:
            seen.append(len(data))
            raise OSError(errno.EINVAL, "Invalid argument")
        return real_write(fd, data)

    monkeypatch.setattr(atomic.os, "write", write)
    ply_write.write_elements(tmp_path / "b.ply", elements, comments=[("comment", "hi")])
    assert len(seen) == 1 and (tmp_path / "b.ply").read_bytes() == want


def test_a_failing_direct_write_leaves_no_file(direct, tmp_path, monkeypatch):
    elements = _elements(n_vertices=3000, n_faces=4000)
    monkeypatch.setattr(ply_write, "DIRECT_BYTES", 0)

    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic.os, "write", full)
    with pytest.raises(OSError, match="No space"):
        ply_write.write_elements(tmp_path / "c.ply", elements)
    assert list(tmp_path.iterdir()) == []


def test_direct_writer_stages_any_sizes(direct, tmp_path):
    """reserve/commit and write of sizes around the alignment and the capacity."""
    rng = np.random.default_rng(1)
    chunks = [rng.integers(0, 256, size=n, dtype=np.uint8).tobytes()
              for n in (1, 4095, 4096, 4097, 8191, 12288, 3, 20000, 0, 777)]
    w = atomic.DirectWriter.open(tmp_path / "x.bin", capacity=8192)
    assert w is not None and w.capacity == 8192
    try:
        for k, c in enumerate(chunks):
            if k % 2 and len(c) <= w.capacity:
                w.reserve(len(c))[:] = c
                w.commit(len(c))
            else:
                w.write(c)
        with pytest.raises(ValueError, match="capacity"):
            w.reserve(w.capacity + 1)
        assert w.finish() == sum(map(len, chunks))
    finally:
        w.close()
    assert (tmp_path / "x.bin").read_bytes() == b"".join(chunks)


def test_large_glb_bytes_written_directly(direct, tmp_path, monkeypatch):
    data = np.random.default_rng(2).integers(0, 256, size=50_001, dtype=np.uint8).tobytes()
    monkeypatch.setattr(atomic, "DIRECT_BYTES", 0)
    opened = []
    real_open = atomic.DirectWriter.open.__func__

    def open_(cls, p):
        opened.append(real_open(cls, p))
        return opened[-1]

    monkeypatch.setattr(atomic.DirectWriter, "open", classmethod(open_))
    atomic.atomic_write_bytes(tmp_path / "x.glb", data)
    assert len(opened) == 1 and opened[0] is not None           # the direct path ran
    assert (tmp_path / "x.glb").read_bytes() == data
    assert [p.name for p in tmp_path.iterdir()] == ["x.glb"]


def test_bake_output_is_the_same_direct_or_buffered(tmp_path, monkeypatch):
    from meshtool.bench.bake import write_input_ply
    src = tmp_path / "in.ply"
    write_input_ply(src, 6000)
    r = meshtool.bake(meshtool.load(src))
    monkeypatch.setattr(ply_write, "DIRECT_BYTES", 1 << 62)
    meshtool.save(r, tmp_path / "b.ply")
    monkeypatch.setattr(ply_write, "DIRECT_BYTES", 0)
    meshtool.save(r, tmp_path / "d.ply")
    assert (tmp_path / "b.ply").read_bytes() == (tmp_path / "d.ply").read_bytes()
    assert oct((tmp_path / "d.ply").stat().st_mode & 0o777) == \
        oct((tmp_path / "b.ply").stat().st_mode & 0o777)


def _asset_arrays(asset):
    out = {"vertices": asset.vertices, "faces": asset.faces, "normals": asset.normals}
    for a in asset.attributes:
        out[f"{a.domain}:{a.name}"] = a.values
        if a.counts is not None:
            out[f"{a.domain}:{a.name}:counts"] = a.counts
    return out, list(asset.comments), list(asset.warnings)


@pytest.mark.parametrize("make", ["meshlab_ascii", "meshlab_binary", "lists", "hardcase"])
def test_mapped_ply_reads_as_read_bytes(tmp_path, monkeypatch, make):
    """The PLY reader on a memory map (any file from MAP_BYTES) gives the asset it gives on
    the file's bytes: every array, comment and warning."""
    import asset_fixtures as af
    import hardcases as hc
    from meshtool import resolve
    from meshtool.io import read_asset
    path = tmp_path / "in.ply"
    if make == "meshlab_ascii":
        af.meshlab_ply(path)
    elif make == "meshlab_binary":
        af.meshlab_ply(path, binary=True)
    elif make == "lists":
        af.binary_ply_with_lists(path)
    else:
        v, f, n = hc.base_mesh(8)
        path.write_bytes(hc.ply_binary(v, f, n) + b"\0\0\0")   # trailing bytes: a warning
    want = _asset_arrays(read_asset(path))
    monkeypatch.setattr(resolve, "MAP_BYTES", 0)
    mapped = []
    real = resolve.read_file_view

    def view(p):
        d = real(p)
        mapped.append(type(d).__name__)
        return d

    import meshtool.io.ply_read as pr
    monkeypatch.setattr(pr, "read_file_view", view)
    got = _asset_arrays(read_asset(path))
    assert mapped == ["mmap"]
    assert got[1:] == want[1:] and sorted(got[0]) == sorted(want[0])
    for k, a in want[0].items():
        b = got[0][k]
        assert (a is None and b is None) or np.array_equal(np.asarray(a), np.asarray(b),
                                                           equal_nan=True), k


def test_mapped_read_errors_are_the_read_errors(tmp_path, monkeypatch):
    from meshtool import resolve
    from meshtool.errors import BadFileError
    monkeypatch.setattr(resolve, "MAP_BYTES", 0)
    (tmp_path / "empty.ply").write_bytes(b"")
    (tmp_path / "dir.ply").mkdir()
    for name, msg in (("missing.ply", "not found"), ("empty.ply", "empty"),
                      ("dir.ply", "directory")):
        with pytest.raises(BadFileError, match=msg):
            resolve.read_file_view(tmp_path / name)
