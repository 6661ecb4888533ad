"""The compiled kernels (numba) give the numpy reference's results, in float32 and float64."""

from __future__ import annotations

import numpy as np
import pytest

import meshtool
from meshtool.kernels import criteria as ref

fast = pytest.importorskip("meshtool.kernels.criteria_fast")

NAMES = ("face_eta", "face_eta_naive", "face_eta_linear", "face_eta_quadratic", "face_bound",
         "face_excess")


def corpus(rng):
    parts = []
    for spread in (1e-6, 1e-4, 1e-2, 0.3, 1.0, 5.0):
        base = rng.normal(size=(400, 1, 3))
        cn = base + spread * rng.normal(size=(400, 3, 3))
        cn /= np.linalg.norm(cn, axis=2, keepdims=True)
        cn[::3] *= rng.uniform(0.5, 1.5, size=(len(cn[::3]), 3, 1))
        parts.append(cn)
    special = np.array([
        [[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0]],
        [[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]],
        [[0, 0, 1.0], [0, 0, 1.0], [0, 1.0, 0]],
        [[0, 0, np.nan], [0, 0, 1.0], [0, 1.0, 0]],
        [[0, 0, 0.0], [0, 0, 1.0], [0, 1.0, 0]],
        [[0, 0, np.inf], [0, 0, 1.0], [0, 1.0, 0]],
        [[0, 0, 1.0], [0, 0, 2.0], [0, 0, 3.0]],
    ])
    return np.concatenate(parts + [special])


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("name", NAMES)
def test_fast_equals_reference(name, dtype):
    cn = corpus(np.random.default_rng(5)).astype(dtype)
    a = getattr(ref, name)(cn)
    b = getattr(fast, name)(cn)
    assert b.dtype == dtype and b.shape == (len(cn),)
    assert np.array_equal(np.isinf(a), np.isinf(b)) and not np.isnan(b).any()
    fin = np.isfinite(a)
    # same operations in the same order: equal to an ulp or two
    np.testing.assert_array_max_ulp(a[fin], b[fin], maxulp=2)


def test_face_all_and_record_equal_single_kernels():
    cn = corpus(np.random.default_rng(6))
    outs = fast.face_all(cn)
    for name, out in zip(NAMES, outs):
        np.testing.assert_array_equal(out, getattr(fast, name)(cn))
    crit = meshtool.face_criteria(cn)
    np.testing.assert_array_equal(crit.bound, outs[4])
    np.testing.assert_array_equal(crit.eta, outs[0])


def test_non_contiguous_input():
    cn = corpus(np.random.default_rng(8))
    view = np.asfortranarray(cn)[::2]
    np.testing.assert_array_equal(fast.face_eta(view), ref.face_eta(cn[::2]))
    np.testing.assert_array_equal(fast.face_bound(view), ref.face_bound(cn[::2]))


def test_read_ceilings_sum_the_nine_numbers():
    cn = corpus(np.random.default_rng(9))[:100]
    np.testing.assert_allclose(fast.face_read_ceiling(cn), cn.reshape(-1, 9).sum(axis=1),
                               rtol=1e-12)
    vn, faces = shared_vertex_corpus(np.random.default_rng(9))
    np.testing.assert_allclose(fast.face_read_ceiling(vertex_normals=vn, faces=faces),
                               vn[faces].reshape(-1, 9).sum(axis=1), rtol=1e-12)


# ----------------------------------------------------------------------------- the fused pass

def reference(cn, name):
    """The numpy reference of one output of the fused pass."""
    if name.startswith("error_"):
        return ref.face_method_error(cn, name[len("error_"):])
    return getattr(ref, "face_" + name)(cn)


def shared_vertex_corpus(rng, n_vertices=700, n_faces=3000):
    """(V, 3) normals (unit, non-unit, zero, NaN, inf, huge, equal neighbours) and faces that
    share them (the layout the bake reads)."""
    vn = rng.normal(size=(n_vertices, 3))
    vn /= np.linalg.norm(vn, axis=1, keepdims=True)
    vn[:200] = vn[200:400] + 1e-3 * rng.normal(size=(200, 3))           # small angles
    vn[400:450] *= rng.uniform(0.5, 1.5, size=(50, 1))                  # not unit
    vn[450] = 0
    vn[451] = np.nan
    vn[452] = np.inf
    vn[453] *= 1e30
    faces = rng.integers(0, n_vertices, size=(n_faces, 3))
    faces[:20] = [[450, 451, 452], [0, 0, 0], [453, 1, 2], [5, 5, 6]] * 5
    return vn, faces


@pytest.mark.parametrize("in_dtype, dtype", [(np.float32, None), (np.float64, None),
                                             (np.float32, np.float64)])
@pytest.mark.parametrize("layout", ["corner", "vertex-int64", "vertex-int32"])
def test_fused_pass_equals_the_reference_for_every_output(layout, in_dtype, dtype):
    """One pass writes every value the numpy reference gives on the same numbers (the
    float32 normals exactly widened where the compute dtype is float64), for both input
    layouts, int32 and int64 faces."""
    vn, faces = shared_vertex_corpus(np.random.default_rng(11))
    with np.errstate(over="ignore"):
        vn = vn.astype(in_dtype)
    compute = np.dtype(dtype or in_dtype)
    if layout == "corner":
        got = fast.fused(vn[faces], want=fast.OUTPUTS, dtype=dtype)
    else:
        f = faces.astype(np.int32 if layout.endswith("32") else np.int64)
        got = fast.fused(vertex_normals=vn, faces=f, want=fast.OUTPUTS, dtype=dtype)
    cn = vn.astype(compute)[faces]
    for name in fast.OUTPUTS:
        want = reference(cn, name)
        assert got[name].dtype == compute and got[name].shape == (len(faces),), name
        assert np.array_equal(np.isinf(got[name]), np.isinf(want)), name
        assert not np.isnan(got[name]).any(), name
        fin = np.isfinite(want)
        np.testing.assert_array_max_ulp(got[name][fin], want[fin], maxulp=2)
    assert np.isinf(got["bound"][:20:4]).all()                   # zero / NaN / inf corners


@pytest.mark.parametrize("layout", ["corner", "vertex"])
def test_any_subset_of_outputs_gives_the_same_numbers(layout):
    """What is asked for does not change a value: each single output, the bake's pair and the
    five diffuse criteria (each its own kernel) and the whole set agree bit for bit."""
    rng = np.random.default_rng(12)
    if layout == "corner":
        src = {"corner_normals": corpus(rng)}
    else:
        vn = rng.normal(size=(500, 3))
        vn /= np.linalg.norm(vn, axis=1, keepdims=True)
        vn[:50] = vn[50:100] + 1e-4 * rng.normal(size=(50, 3))
        src = {"vertex_normals": vn, "faces": rng.integers(0, 500, size=(4000, 3))}
    everything = fast.fused(**src, want=fast.OUTPUTS)
    five = fast.OUTPUTS[:5]
    assert fast._pass_for(five) == "five" and fast._pass_for(("eta", "bound")) == "eta_bound"
    assert fast._pass_for(("eta", "excess")) == "all"
    for want in [(name,) for name in fast.OUTPUTS] + [("eta", "bound"), ("bound", "eta"),
                                                     ("bound", "eta_quadratic", "eta"), five,
                                                     five[::-1], ("eta_naive", "excess")]:
        got = fast.fused(**src, want=want)
        assert list(got) == list(dict.fromkeys(want))
        for name in want:
            np.testing.assert_array_equal(got[name], everything[name], err_msg=str(want))


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_threads_and_chunks_do_not_change_a_value(threads, monkeypatch):
    """A pass split into one range per thread, each in chunks, gives the serial result: the
    ranges cover every face once, the scratch buffers take only what nobody asked for."""
    from meshtool.kernels import jit
    vn, faces = shared_vertex_corpus(np.random.default_rng(13), n_faces=5003)
    serial = fast.fused(vertex_normals=vn, faces=faces, want=fast.OUTPUTS)
    monkeypatch.setattr(fast, "SERIAL_FACES", 0)
    monkeypatch.setattr(fast, "CHUNK_FACES", 777)
    with jit.num_threads(threads):
        split = fast.fused(vertex_normals=vn, faces=faces, want=("eta_linear", "bound"))
        pair = fast.fused(vertex_normals=vn, faces=faces, want=("eta", "bound"))
    for name, out in list(split.items()) + list(pair.items()):
        np.testing.assert_array_equal(out, serial[name])


def test_ranges_cover_every_face_once():
    for n, parts in [(1, 4), (10, 3), (1000, 7), (65536, 2)]:
        r = fast._ranges(n, parts)
        assert r[0][0] == 0 and r[-1][1] == n
        assert all(a[1] == b[0] for a, b in zip(r, r[1:])) and all(hi > lo for lo, hi in r)


def test_calls_from_several_python_threads_at_once(monkeypatch):
    """The kernels are serial and nogil: a Dask worker's task threads may call them together
    (the parallel=True kernels of before aborted the process under numba's workqueue layer)."""
    from concurrent.futures import ThreadPoolExecutor
    monkeypatch.setattr(fast, "SERIAL_FACES", 0)
    cns = [corpus(np.random.default_rng(s)) for s in range(6)]
    want = [fast.fused(cn)["bound"] for cn in cns]
    with ThreadPoolExecutor(6) as ex:
        got = list(ex.map(lambda cn: fast.fused(cn)["bound"], cns * 3))
    for g, w in zip(got, want * 3):
        np.testing.assert_array_equal(g, w)


def test_pool_is_made_again_in_a_forked_child(monkeypatch):
    """Threads do not survive a fork: a child must not wait forever on the parent's pool."""
    import multiprocessing as mp
    monkeypatch.setattr(fast, "SERIAL_FACES", 0)
    cn = corpus(np.random.default_rng(14))
    fast.fused(cn)                                # the parent's pool exists now
    ctx = mp.get_context("fork")
    with ctx.Pool(1) as pool:
        got = pool.apply_async(_bound_in_child, (cn,)).get(timeout=300)
    np.testing.assert_array_equal(got, fast.fused(cn)["bound"])


def _bound_in_child(cn):
    fast.SERIAL_FACES = 0
    return fast.fused(cn)["bound"]


def test_out_of_range_faces_are_refused():
    vn, faces = shared_vertex_corpus(np.random.default_rng(15))
    for bad in (-1, len(vn)):
        f = faces.copy()
        f[7, 1] = bad
        with pytest.raises(IndexError, match=r"out of range \[0, 700\)"):
            fast.fused(vertex_normals=vn, faces=f)
    f = faces.copy()
    f[0, 0] = len(vn) - 1                           # the last vertex is fine
    fast.fused(vertex_normals=vn, faces=f)
    with pytest.raises(ValueError, match="unknown outputs"):
        fast.fused(vn[faces], want=("eta", "specular"))


def test_excess_is_the_longest_corner_normal_minus_one():
    """Within what the input's rounding allows: |N_i|^2 is within gamma_3 |N|^2 in float64 and
    ``-u / (1 + sqrt(1 - u))`` adds a few roundings of a number below |N|^2 (4 u |N|^2 in all),
    and numpy's norm itself is within 2 u |N|."""
    rng = np.random.default_rng(16)
    cn = rng.normal(size=(500, 3, 3))
    cn /= np.linalg.norm(cn, axis=2, keepdims=True)
    x = cn * rng.uniform(0.5, 1.5, size=(500, 3, 1))
    lengths = np.linalg.norm(x, axis=2)
    want = lengths.max(axis=1) - 1
    u = np.finfo(np.float64).eps / 2
    tol = 4 * u * lengths.max(axis=1) ** 2 + 2 * u * lengths.max(axis=1)
    for mod in (ref, fast):
        got = mod.face_excess(x)
        assert np.all(np.abs(got - want) <= tol), mod.__name__
