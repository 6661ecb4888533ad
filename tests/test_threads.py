"""meshtool.kernels.threads: new arrays filled on the kernel threads are the arrays numpy makes on
one (casts of every kind of source, a row split of any size), and the readers and kernels
that use it give the same results split or not."""

from __future__ import annotations

import numpy as np
import pytest

from meshtool.kernels import threads
from meshtool.kernels import jit


@pytest.fixture
def split(monkeypatch):
    monkeypatch.setattr(threads, "PARALLEL_ROWS", 1)
    monkeypatch.setattr(jit, "get_num_threads", lambda: 3)


@pytest.mark.parametrize("src_dtype, dtype", [(np.int32, np.int64), (np.float32, np.float64),
                                              (np.float64, np.float32), (np.uint8, np.int64)])
def test_cast_is_astype(split, src_dtype, dtype):
    rng = np.random.default_rng(1)
    rec = np.zeros(1001, dtype=[("n", "u1"), ("i", src_dtype, (3,))])   # a strided source
    rec["i"] = (rng.normal(size=(1001, 3)) * 100).astype(src_dtype)
    if np.dtype(src_dtype).kind == "f":
        rec["i"][5] = [np.nan, np.inf, -0.0]
    with np.errstate(over="ignore", invalid="ignore"):
        want = rec["i"].astype(dtype)
        got = threads.cast(rec["i"], dtype)
    assert got.dtype == dtype and got.flags.c_contiguous
    np.testing.assert_array_equal(got, want)
    assert threads.cast(rec["i"][:0], dtype).shape == (0, 3)
    assert threads.cast(np.float32(2.5), np.float64) == 2.5


def test_fill_rows_covers_every_row_once(monkeypatch):
    for n_threads in (1, 2, 3, 7):
        monkeypatch.setattr(threads, "PARALLEL_ROWS", 1)
        monkeypatch.setattr(jit, "get_num_threads", lambda n=n_threads: n)
        for n in (0, 1, 2, 10, 1001):
            seen = np.zeros(n, dtype=np.int64)

            def work(lo, hi, seen=seen):
                seen[lo:hi] += 1

            threads.fill_rows(work, n)
            assert (seen == 1).all()


def test_without_the_kernels_module_one_thread(monkeypatch):
    """A reader used alone (no numba loaded) fills on the calling thread."""
    import sys
    monkeypatch.setattr(threads, "PARALLEL_ROWS", 1)
    monkeypatch.delitem(sys.modules, "meshtool.kernels.jit")
    calls = []
    threads.fill_rows(lambda lo, hi: calls.append((lo, hi)), 100)
    assert calls == [(0, 100)]


def test_ply_read_split_is_the_serial_read(tmp_path, monkeypatch):
    import asset_fixtures as af

    from meshtool.bench.bake import write_input_ply
    from meshtool.io import read_asset
    for name, make in (("bumpy.ply", lambda p: write_input_ply(p, 4000)),
                       ("meshlab.ply", lambda p: af.meshlab_ply(p, binary=True))):
        path = tmp_path / name
        make(path)
        one = read_asset(path)
        monkeypatch.setattr(threads, "PARALLEL_ROWS", 1)
        monkeypatch.setattr(jit, "get_num_threads", lambda: 2)
        two = read_asset(path)
        monkeypatch.undo()
        np.testing.assert_array_equal(one.vertices, two.vertices)
        np.testing.assert_array_equal(one.faces, two.faces)
        assert one.faces.dtype == two.faces.dtype == np.int32     # the file's `int` list
