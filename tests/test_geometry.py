"""Geometry kernels: compiled == numpy reference; analytic areas; scale robustness."""

import numpy as np
import pytest

from meshtool.kernels.geometry import (face_areas, face_areas_reference, face_degenerate,
                                       face_degenerate_reference)


def _random_mesh(rng, nv=200, nf=1000):
    v = rng.normal(size=(nv, 3))
    f = rng.integers(0, nv, size=(nf, 3))
    f[:20, 1] = f[:20, 0]                       # repeated index
    v[5] = np.nan                               # a NaN vertex
    v[6] = np.inf
    f[20:30, 2] = 5
    f[30:35, 0] = 6
    v[7:10] = v[10]                             # three equal positions -> zero area
    f[40] = (7, 8, 9)
    return v, f


def test_compiled_matches_reference():
    rng = np.random.default_rng(1)
    v, f = _random_mesh(rng)
    np.testing.assert_allclose(face_areas(v, f), face_areas_reference(v, f), rtol=1e-12, atol=0)
    np.testing.assert_array_equal(face_degenerate(v, f), face_degenerate_reference(v, f))
    d = face_degenerate(v, f)
    assert d[:20].all() and d[20:35].all() and d[40]


def test_right_triangle_area_and_extreme_scales():
    v = np.array([[0, 0, 0], [3.0, 0, 0], [0, 4.0, 0]])
    f = np.array([[0, 1, 2]])
    assert face_areas(v, f)[0] == 6.0
    for s in (1e-30, 1e30):
        assert face_areas(v * s, f)[0] == pytest.approx(6.0 * s * s, rel=1e-12)
        assert not face_degenerate(v * s, f)[0]
    # far from the origin: area relative to the first corner keeps the digits
    assert face_areas(v + 1e6, f)[0] == pytest.approx(6.0, rel=1e-9)


def test_empty():
    assert face_areas(np.zeros((0, 3)), np.zeros((0, 3), int)).shape == (0,)
    assert face_degenerate(np.zeros((0, 3)), np.zeros((0, 3), int)).shape == (0,)


def test_valid_faces_compiled_matches_reference():
    from meshtool.kernels.normals import _valid_faces, _valid_faces_reference, normalized_positions
    rng = np.random.default_rng(2)
    v, f = _random_mesh(rng)
    v = normalized_positions(v)
    finite = np.isfinite(v).all(axis=1)
    v = np.where(finite[:, None], v, 0.0)
    got = _valid_faces(v, finite, f)
    np.testing.assert_array_equal(got, _valid_faces_reference(v, finite, f))
    assert not got[:20].any() and not got[40]


def test_mesh_corner_normals_are_gathered_lazily_and_equal_the_vertex_normals():
    import pickle
    from meshtool.mesh import Mesh
    from meshtool.errors import BadMeshError
    rng = np.random.default_rng(3)
    v = rng.normal(size=(50, 3))
    f = rng.integers(0, 50, size=(80, 3))
    vn = v / np.linalg.norm(v, axis=1, keepdims=True)
    m = Mesh(vertices=v, faces=f, corner_normals=None, vertex_normals=vn)
    assert "corner_normals" not in m.__dict__            # nothing gathered yet
    cn = m.corner_normals
    np.testing.assert_array_equal(cn, vn[f])
    assert not cn.flags.writeable and m.corner_normals is cn
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(m)).corner_normals, vn[f])
    with pytest.raises(BadMeshError, match="vertex_normals"):
        Mesh(vertices=v, faces=f, corner_normals=None)
    # areas come from the construction pass and equal the reference
    np.testing.assert_allclose(m.face_areas(), face_areas_reference(v, f), rtol=1e-12)
    assert not m.face_areas().flags.writeable


def test_per_face_kernels_give_the_same_answer_on_any_number_of_threads(monkeypatch):
    """Above jit.SERIAL_ITEMS faces the per-face kernels split the faces over the kernel
    threads; each face's answer is its own, so any split gives the serial arrays."""
    from meshtool.kernels import jit
    from meshtool.kernels import normals as kn
    from meshtool.kernels.geometry import face_areas_and_degenerate
    rng = np.random.default_rng(3)
    v = rng.normal(size=(3000, 3))
    v[7] = np.inf
    f = rng.integers(0, 3000, size=(jit.SERIAL_ITEMS + 777, 3))
    f[5] = (4, 4, 9)                                       # a repeated vertex
    with jit.num_threads(1):
        area1, degen1 = face_areas_and_degenerate(v, f)
        prep1 = kn.prepare(v, f)
    monkeypatch.setattr(jit, "get_num_threads", lambda: 3)
    area3, degen3 = face_areas_and_degenerate(v, f)
    prep3 = kn.prepare(v, f)
    assert np.array_equal(area1, area3) and np.array_equal(degen1, degen3)
    assert np.array_equal(prep1.valid, prep3.valid)
    assert degen1[5] and not prep1.valid[5] and degen1.any() and not degen1.all()


@pytest.mark.parametrize("weighting", ["angle", "area", "uniform"])
def test_vertex_normals_are_the_same_on_any_number_of_threads(monkeypatch, weighting):
    """From PARALLEL_FACES faces the vertices are split over the kernel threads, each vertex
    still summing its faces in face order: any split gives the serial normals bit for bit,
    also where faces span the ranges (vertex order shuffled)."""
    from meshtool.kernels import jit
    from meshtool.kernels import normals as kn
    from meshtool.bench.kernels import bumpy_sphere
    v, f = bumpy_sphere(kn.PARALLEL_FACES + 5000, seed=2)
    perm = np.random.default_rng(0).permutation(len(v))   # faces spanning every range
    v, f = v[perm], np.argsort(perm)[f]
    with jit.num_threads(1):
        one = kn.vertex_normals(v, f, weighting)
    for n in (2, 3, 7):
        monkeypatch.setattr(jit, "get_num_threads", lambda n=n: n)
        assert np.array_equal(kn.vertex_normals(v, f, weighting), one, equal_nan=True)
    assert np.isfinite(one).all(axis=1).mean() > 0.99


def test_finite_rows_is_isfinite_all_over_the_row():
    from meshtool.kernels.geometry import finite_rows
    a = np.arange(30, dtype=np.float64).reshape(10, 3)
    for row, col, bad in ((1, 0, np.nan), (3, 1, np.inf), (6, 2, -np.inf), (9, 0, np.nan)):
        a[row, col] = bad
    ok = finite_rows(a)
    assert np.array_equal(ok, np.isfinite(a).all(axis=1)) and ok.sum() == 6
    assert finite_rows(np.zeros((0, 3))).shape == (0,)
    assert np.array_equal(finite_rows(a.astype(np.float32)), ok)
    from meshtool.kernels import jit, threads
    old = threads.PARALLEL_ROWS, jit.get_num_threads
    threads.PARALLEL_ROWS, jit.get_num_threads = 1, (lambda: 3)       # rows split
    try:
        assert np.array_equal(finite_rows(a), ok)
    finally:
        threads.PARALLEL_ROWS, jit.get_num_threads = old


def test_overlapped_runs_on_another_thread_only_with_two_or_more():
    """jit.overlapped: with one kernel thread (--jobs 1) the work runs at once on the caller's
    thread; with more, on a thread of its own whose kernels get one thread fewer; an error
    reaches whoever asks for the result."""
    import threading

    from meshtool.kernels import jit

    def where():
        return threading.current_thread() is threading.main_thread(), jit.get_num_threads()

    with jit.num_threads(1):
        fut = jit.overlapped(where)
        assert fut.done() and fut.result() == (True, 1)
    if jit.max_threads() >= 2:
        with jit.num_threads(2):
            assert jit.overlapped(where).result(timeout=30) == (False, 1)
            assert jit.overlapped(where, threads=2).result(timeout=30) == (False, 2)
            assert jit.overlapped(where, threads=9).result(timeout=30) == (False, 2)

    def fail():
        raise IndexError("face indices outside [0, 3)")

    for n in (1, 2):
        with jit.num_threads(n):
            with pytest.raises(IndexError, match="outside"):
                jit.overlapped(fail).result(timeout=30)


def test_index_range_is_remembered_only_for_arrays_that_cannot_change():
    """asset.index_range: an array read-only down to its memory is read once (the bake's
    checks of one faces array); a writable array, or a read-only view of a writable one, is
    read every time and sees a change; the memory of a dead array is forgotten."""
    import gc

    from meshtool.kernels import geometry as asset
    base = np.arange(12).reshape(4, 3)
    view = base.view()
    view.setflags(write=False)
    assert asset.index_range(view) == (0, 11) and id(view) not in asset._RANGES
    base[0, 0] = -5                                   # through the writable base
    assert asset.index_range(view) == (-5, 11)
    frozen = np.arange(30).reshape(10, 3).copy()
    frozen.setflags(write=False)
    assert asset.index_range(frozen) == (0, 29) and id(frozen) in asset._RANGES
    asset._RANGES[id(frozen)] = (asset._RANGES[id(frozen)][0], 7, 8)    # the memo is used
    assert asset.index_range(frozen) == (7, 8)
    from_bytes = np.frombuffer(np.arange(6, dtype=np.int64).tobytes(), dtype=np.int64)
    assert asset._immutable(from_bytes) and asset.index_range(from_bytes) == (0, 5)
    for a, n, ok in ((np.zeros((0, 3), int), 0, True), (np.array([[0, 1, 2]]), 3, True),
                     (np.array([[0, 1, 3]]), 3, False), (np.array([[-1, 1, 2]]), 3, False)):
        assert asset.indices_within(a, n) is ok
    key = id(frozen)
    del frozen
    gc.collect()
    assert key not in asset._RANGES


def test_ply_reader_faces_are_read_only_down_to_their_memory(tmp_path):
    from meshtool.kernels import geometry as asset
    from meshtool.bench.bake import write_input_ply
    from meshtool.io import read_asset
    write_input_ply(tmp_path / "m.ply", 3000)
    a = read_asset(tmp_path / "m.ply")
    assert asset._immutable(a.faces)
    with pytest.raises(ValueError, match="read-only"):
        a.faces[0, 0] = 1
