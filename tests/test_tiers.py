"""Tier error bounds (issue 16 item 1): each method's worst relative length error over a face,
against brute-force dense barycentric sampling, the closed forms at hand-made faces, the
class boundaries, monotonicity, and the per-face class.

The proofs are in docs/numerics.md ("Tiered normalization"); these tests hold the code to them.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, strategies as st
from scipy.optimize import brentq

import meshtool
from meshtool.errors import BadParameterError
from meshtool.kernels import criteria as ref
from meshtool.kernels import tiers
from meshtool.kernels.tiers import DEFAULT_METHODS, METHODS, face_tier, method_error

fast = pytest.importorskip("meshtool.kernels.criteria_fast")

CHEAP = ("none", "newton", "taylor")


def barycentric_grid(m):
    i, j = np.meshgrid(np.arange(m + 1), np.arange(m + 1))
    ok = i + j <= m
    return np.stack([i[ok], j[ok], (m - i - j)[ok]], axis=1) / m


def two_normals_at(b):
    """A face with two unit corner normals whose midpoint has length 1 - b (the third corner
    equals the first): its exact bound is b."""
    theta = 2 * np.arccos(1 - b)
    na = np.array([0.0, 0.0, 1.0])
    nb = np.array([0.0, np.sin(theta), np.cos(theta)])
    return np.stack([na, nb, na])


def sampled_errors(cn, m=60, shininess=None):
    """Brute force: every method applied (as a shader would) to the interpolated normals at a
    barycentric grid of m(m+1)/2 points plus the corners; the largest |len - 1| per face (or
    |len^n - 1| with a shininess)."""
    lam = barycentric_grid(m)
    p = np.einsum("sc,fck->fsk", lam, cn)
    out = {}
    for name in DEFAULT_METHODS:
        length = np.linalg.norm(METHODS[name].apply(p), axis=2)
        sign = np.sign((METHODS[name].apply(p) * p).sum(axis=2))     # flipped (newton, r > sqrt 3)
        if shininess is None:
            err = np.abs(sign * length - 1)
        else:
            with np.errstate(invalid="ignore"):
                err = np.where(sign > 0, np.abs(length ** shininess - 1), 1.0)
        out[name] = err.max(axis=1)
    return out, np.linalg.norm(p, axis=2)


def random_faces(rng, n, spread, unit):
    base = rng.normal(size=(n, 1, 3))
    base /= np.linalg.norm(base, axis=2, keepdims=True)
    cn = base + spread * rng.normal(size=(n, 3, 3))
    cn /= np.linalg.norm(cn, axis=2, keepdims=True)
    if not unit:
        cn = cn * rng.uniform(0.8, 1.25, size=(n, 3, 1))
    return cn


# ----------------------------------------------------------------------------- the methods

def test_length_functions_are_the_methods_applied():
    """phi(r) is |method(N)| for |N| = r (signed where newton flips the vector, r > sqrt 3);
    each is 1 at r = 1; newton is largest there, taylor increasing (phi' = 15 (1 - r^2)^2 / 8)."""
    rng = np.random.default_rng(1)
    n = rng.normal(size=(1000, 3))
    r = np.linalg.norm(n, axis=1)
    for name, m in METHODS.items():
        out = m.apply(n)
        signed = np.linalg.norm(out, axis=1) * np.sign((out * n).sum(axis=1))
        np.testing.assert_allclose(signed, m.length(r), rtol=1e-12, atol=1e-12, err_msg=name)
        assert m.length(1.0) == pytest.approx(1.0, abs=1e-15)
    rr = np.linspace(0, 1.9, 20001)
    assert np.all(np.diff(METHODS["taylor"].length(rr)) >= 0)
    assert np.all(METHODS["newton"].length(rr) <= 1 + 1e-15)
    np.testing.assert_allclose(METHODS["taylor"].length(rr), (15 * rr - 10 * rr ** 3 + 3 * rr ** 5) / 8,
                               atol=1e-12)


@pytest.mark.parametrize("name", CHEAP)
def test_error_is_monotone_in_the_bound(name):
    """docs/numerics.md: each error function is nondecreasing in b on [0, 1) (and in x)."""
    b = np.linspace(0, 1, 100001)[:-1]
    for excess in (None, np.zeros_like(b), b / 2, b):
        e = method_error(name, b, excess)
        assert np.all(np.diff(e) >= 0), (name, excess is None)
    x = np.linspace(0, 0.9, 9001)
    e = method_error(name, np.full_like(x, 0.9), x)
    assert np.all(np.diff(e) >= 0)


def test_closed_forms_at_the_issue_figures():
    """issue 16: with |N| >= 1 - b one Newton step errs by |(1 - b)(3 - (1 - b)^2)/2 - 1|,
    about 1.5 b^2, within 0.005 up to b = 0.0583 (the issue's "0.005 to 0.058" class)."""
    b = np.array([1e-3, 0.01, 0.058])
    x = np.zeros(3)
    got = method_error("newton", b, x)
    # the issue's form cancels (terms of size 1): equal within its rounding, a few u absolute
    u = np.finfo(np.float64).eps / 2
    assert np.all(np.abs(got - np.abs((1 - b) * (3 - (1 - b) ** 2) / 2 - 1)) <= 8 * u)
    np.testing.assert_allclose(got[:1], 1.5 * b[:1] ** 2, rtol=1e-3)
    assert method_error("newton", np.array([0.0583]), np.zeros(1))[0] <= 0.005
    assert method_error("newton", np.array([0.0584]), np.zeros(1))[0] > 0.005
    assert np.all(np.abs(method_error("taylor", b, x)
                         - np.abs(METHODS["taylor"].length(1 - b) - 1)) <= 32 * u)
    np.testing.assert_array_equal(method_error("none", b, x), b)
    np.testing.assert_array_equal(method_error("exact", b, x), 0)


def test_the_excess_side_dominates_at_equal_deviation():
    """E(1 + t) >= E(1 - t) for every method (why (bound, excess) determine the worst case
    exactly: the short end 1 - b is only not attained when the excess is the bound)."""
    t = np.linspace(0, 0.99, 991)
    for name in CHEAP:
        lo, _ = tiers.length_deviation(name, t, np.zeros_like(t))
        _, hi = tiers.length_deviation(name, t, t)
        assert np.all(np.abs(hi) >= np.abs(lo) - 1e-17), name


# ----------------------------------------------------------------------------- brute force

def _check_against_sampling(cn, m=60):
    crit = meshtool.face_criteria(cn, methods=DEFAULT_METHODS)
    sampled, lengths = sampled_errors(cn, m)
    h = 1 / m
    d = np.stack([((cn[:, i] - cn[:, j]) ** 2).sum(axis=1) for i, j in ((0, 1), (0, 2), (1, 2))],
                 axis=1)
    # the grid's shortest |p| is above the true minimum by at most (test_criteria's bound
    # test) min(2 h max|Ni - Nj|, 2 h^2 sum D / |p|); the longest is a corner (on the grid)
    dr = np.minimum(2 * h * np.sqrt(d.max(axis=1)),
                    2 * h * h * d.sum(axis=1) / np.maximum(lengths.min(axis=1), 1e-300))
    r_lo = np.maximum(1 - crit.bound, 0)
    slope = {"none": np.ones_like(r_lo),                          # |E'| on [r_lo, r_lo + dr]
             "newton": 1.5 * np.abs((r_lo + dr) ** 2 - 1) + 1.5 * np.abs(r_lo ** 2 - 1),
             "taylor": 15 / 8 * np.maximum((1 - r_lo ** 2) ** 2, (1 - (r_lo + dr) ** 2) ** 2),
             "exact": np.zeros_like(r_lo)}
    for name in DEFAULT_METHODS:
        e = crit.method_error[name]
        # an upper bound everywhere (up to float64 rounding of the sampling itself) ...
        assert np.all(e >= sampled[name] - 1e-12), name
        # ... and attained: above the sampled worst case at most by the grid's resolution
        assert np.all(e - sampled[name] <= slope[name] * dr + 1e-12), name


@pytest.mark.parametrize("spread", [1e-3, 0.03, 0.2, 0.6])
@pytest.mark.parametrize("unit", [True, False], ids=["unit", "non-unit"])
def test_errors_equal_dense_barycentric_sampling(spread, unit):
    _check_against_sampling(random_faces(np.random.default_rng(7), 300, spread, unit))


@given(seed=st.integers(0, 2 ** 32 - 1), spread=st.sampled_from([1e-3, 0.03, 0.2, 0.6]),
       unit=st.booleans())
@example(seed=0, spread=0.6, unit=False)
def test_errors_equal_sampling_property(seed, spread, unit):
    _check_against_sampling(random_faces(np.random.default_rng(seed), 24, spread, unit), m=40)


def test_hand_made_faces():
    """Two unit normals at angle theta: |N'| in [cos(theta/2), 1], the bound b = 1 - cos(theta/2)
    and each method's error its closed form at b. Parallel normals of lengths 0.9, 1, 1.2:
    |N'| covers [0.9, 1.2] exactly, so s = 0.1, x = 0.2."""
    for b in (1e-4, 5e-3, 0.05, 0.2):
        crit = meshtool.face_criteria(two_normals_at(b)[None], methods=DEFAULT_METHODS)
        assert crit.bound[0] == pytest.approx(b, rel=1e-12)
        assert crit.excess[0] <= 1e-15
        lo = {"none": b, "newton": b * b * (3 - b) / 2,
              "taylor": b ** 3 * (20 - 15 * b + 3 * b * b) / 8, "exact": 0.0}
        for name in DEFAULT_METHODS:
            assert crit.method_error[name][0] == pytest.approx(lo[name], rel=1e-9, abs=1e-18)
    z = np.array([0.0, 0.0, 1.0])
    cn = np.stack([0.9 * z, 1.0 * z, 1.2 * z])[None]
    crit = meshtool.face_criteria(cn, methods=DEFAULT_METHODS)
    assert crit.bound[0] == pytest.approx(0.2, rel=1e-12)
    assert crit.excess[0] == pytest.approx(0.2, rel=1e-12)
    for name in CHEAP:                               # worst at the long end here
        want = max(abs(METHODS[name].length(0.9) - 1), abs(METHODS[name].length(1.2) - 1))
        assert crit.method_error[name][0] == pytest.approx(want, rel=1e-12), name
    assert crit.method_error["newton"][0] == pytest.approx(0.04 * 3.2 / 2, rel=1e-12)
    _check_against_sampling(cn)


def test_specular_errors_equal_sampling():
    rng = np.random.default_rng(9)
    cn = np.concatenate([random_faces(rng, 200, s, u) for s in (1e-3, 0.05, 0.3)
                         for u in (True, False)])
    crit = meshtool.face_criteria(cn, methods=DEFAULT_METHODS)
    for n in (1.0, 8.0, 64.0):
        sampled, _ = sampled_errors(cn, 50, shininess=n)
        u = np.finfo(np.float64).eps / 2
        for name in DEFAULT_METHODS:
            e = tiers.specular_error(name, crit.bound, n, crit.excess)
            # len^n of the sampled lengths carries n times their rounding (relative)
            assert np.all(e >= sampled[name] - 64 * n * u * (1 + sampled[name])), (name, n)
            if name == "exact":
                assert np.all(e == 0) and np.all(sampled[name] < 1e-12)
                continue
            rel = (e - sampled[name]) / np.maximum(e, 1e-300)
            assert np.median(rel[e > 1e-12]) < 0.05, (name, n)      # the grid, not a slack


def test_specular_forms():
    b = np.array([1e-3])
    x = np.zeros(1)
    assert tiers.specular_error("none", b, 32, x)[0] == pytest.approx(1 - (1 - 1e-3) ** 32,
                                                                        rel=1e-12)
    # the paper's guard formula is the none method's for unit normals
    np.testing.assert_allclose(tiers.specular_error("none", b, 32, x), ref.face_specular(b, 32),
                               rtol=1e-15)
    # an excess: (1 + e)^n - 1 (larger than the shortfall form)
    assert tiers.specular_error("none", b, 32, b)[0] == pytest.approx((1 + 1e-3) ** 32 - 1,
                                                                        rel=1e-12)
    assert tiers.specular_error("none", b, 0, b)[0] == 0
    # newton's output never exceeds 1: both ends are shortfalls
    e = method_error("newton", b, b)[0]
    assert tiers.specular_error("newton", b, 32, b)[0] == pytest.approx(1 - (1 - e) ** 32,
                                                                          rel=1e-9)
    # a length <= 0 loses the highlight: error 1
    assert tiers.specular_error("newton", np.array([0.9]), 4, np.array([0.9]))[0] == 1.0


# ----------------------------------------------------------------------------- classes

def _boundary(name, budget, shininess=None):
    """The bound at which a unit-normal face's error under ``name`` reaches the budget."""
    if shininess is None:
        def g(b):
            return method_error(name, np.array([b]), np.zeros(1))[0] - budget
    else:
        def g(b):
            return tiers.specular_error(name, np.array([b]), shininess, np.zeros(1))[0] - budget
    return brentq(g, 1e-12, 0.999, xtol=1e-15, rtol=1e-15)


@pytest.mark.parametrize("budget", [0.005, 0.02])
def test_faces_at_each_class_boundary_get_the_exact_class(budget):
    """Hand-made faces just inside and just outside each method's boundary (a relative 1e-7
    from it, far above the bound's rounding) get that method and the next one."""
    bounds, want = [], []
    for k, name in enumerate(CHEAP):
        b_star = _boundary(name, budget)
        bounds += [b_star * (1 - 1e-7), b_star * (1 + 1e-7)]
        want += [k, k + 1]
    cn = np.stack([two_normals_at(b) for b in bounds])
    crit = meshtool.face_criteria(cn)
    np.testing.assert_allclose(crit.bound, bounds, rtol=1e-10)
    got = face_tier(crit.bound, budget=budget, excess=meshtool.face_criteria(
        cn, criteria=["excess"]).excess)
    assert got.tolist() == want
    # the issue's figures: none up to b = budget, newton up to 0.0583 at 0.005
    if budget == 0.005:
        assert _boundary("none", budget) == pytest.approx(0.005, rel=1e-12)
        assert 0.0583 < _boundary("newton", budget) < 0.0584
        assert 0.128 < _boundary("taylor", budget) < 0.131


def test_boundary_value_itself_fits():
    """A method fits where its error is <= the budget (as skip_allowed: the boundary skips)."""
    b = np.array([0.005, np.nextafter(0.005, 1)])
    assert face_tier(b, budget=0.005, methods=("none", "exact"), excess=np.zeros(2)).tolist() == [0, 1]


@given(bounds=st.lists(st.floats(0, 1.5, allow_nan=False), min_size=2, max_size=60),
       excess_frac=st.floats(0, 1), budget=st.sampled_from([1e-4, 0.005, 0.05]),
       n=st.sampled_from([1.0, 16.0, 128.0]), highlight=st.booleans())
def test_class_is_monotone_in_the_bound(bounds, excess_frac, budget, n, highlight):
    b = np.sort(np.asarray(bounds))
    kw = {"highlight": np.full(len(b), highlight), "shininess": n} if highlight else {}
    t = face_tier(b, budget=budget, excess=excess_frac * b, **kw)
    assert np.all(np.diff(t.astype(int)) >= 0)
    t_sym = face_tier(b, budget=budget, **kw)                 # excess unknown: conservative
    assert np.all(t_sym >= t)


def test_undefined_and_degenerate_faces_get_exact():
    b = np.array([0.0, np.inf, np.nan, 0.001, 0.001])
    degen = np.array([False, False, False, True, False])
    t = face_tier(b, budget=0.005, face_degenerate=degen)
    assert t.tolist() == [0, 3, 3, 3, 0] and t.dtype == np.int8
    assert face_tier(b, budget=0.005, methods=("newton", "exact")).tolist() == [0, 1, 1, 0, 0]


def test_highlight_faces_need_the_specular_budget_too():
    """b = 0.001, n = 32: skipping errs by 3.1 % in the highlight, one Newton step by 5e-5."""
    b = np.full(3, 1e-3)
    x = np.zeros(3)
    hl = np.array([False, True, True])
    t = face_tier(b, budget=0.005, excess=x, highlight=hl, shininess=32.0)
    assert t.tolist() == [0, 1, 1]
    t = face_tier(b, budget=0.005, excess=x, highlight=hl, shininess=np.array([32.0, 32.0, 1.0]))
    assert t.tolist() == [0, 1, 0]                           # n = 1: the diffuse error
    t = face_tier(b, budget=0.005, excess=x, highlight=hl, shininess=32.0, specular_budget=0.05)
    assert t.tolist() == [0, 0, 0]


def test_none_exact_tiers_are_the_binary_flag():
    """--tiers none,exact is the binary scheme on the bound: class 0 exactly where
    skip_allowed(bound, threshold), and with a highlight where 1 - (1 - b)^n also fits."""
    from meshtool.guard import skip_allowed
    rng = np.random.default_rng(5)
    cn = random_faces(rng, 2000, 0.05, True)
    crit = meshtool.face_criteria(cn, criteria=["bound", "excess"])
    for t in (0.0005, 0.005):
        tier = face_tier(crit.bound, budget=t, methods=("none", "exact"), excess=crit.excess)
        np.testing.assert_array_equal(tier == 0, skip_allowed(crit.bound, t))
        hl = rng.random(len(cn)) < 0.5
        tier = face_tier(crit.bound, budget=t, methods=("none", "exact"), excess=crit.excess,
                         highlight=hl, shininess=16.0, specular_budget=0.01)
        spec_ok = skip_allowed(ref.face_specular(crit.bound, 16.0), 0.01)
        np.testing.assert_array_equal(tier == 0, skip_allowed(crit.bound, t) & (~hl | spec_ok))


@pytest.mark.parametrize("kw, msg", [
    ({"methods": ("none", "fast", "exact")}, "unknown normalization methods"),
    ({"methods": ()}, "unknown normalization methods"),
    ({"methods": ("newton", "none", "exact")}, "cheapest first"),
    ({"methods": ("none", "none", "exact")}, "cheapest first"),
    ({"methods": ("none", "newton")}, "last method must be 'exact'"),
    ({"budget": -1.0}, "budget must be a finite number"),
    ({"budget": np.nan}, "budget must be a finite number"),
    ({"specular_budget": np.inf}, "specular_budget must be"),
    ({"highlight": np.ones(3, bool)}, "highlight needs a shininess"),
    ({"highlight": np.ones(3, bool), "shininess": -2.0}, "shininess must be"),
    ({"highlight": np.ones(2, bool), "shininess": 2.0}, r"highlight must have shape \(3,\)"),
    ({"excess": np.zeros(4)}, r"excess must have shape \(3,\)"),
])
def test_bad_parameters(kw, msg):
    args = {"budget": 0.005, **kw}
    with pytest.raises(BadParameterError, match=msg):
        face_tier(np.zeros(3), **args)


def test_face_criteria_methods():
    cn = random_faces(np.random.default_rng(3), 100, 0.05, False)
    crit = meshtool.face_criteria(cn, criteria=["eta"], methods=["newton", "none"])
    assert set(crit.method_error) == {"newton", "none"} and crit.bound is not None
    np.testing.assert_array_equal(crit.method_error["none"], crit.bound)
    np.testing.assert_array_equal(crit.method_error["newton"],
                                  method_error("newton", crit.bound, crit.excess))
    with pytest.raises(TypeError):
        crit.method_error["taylor"] = crit.bound               # read-only mapping
    assert meshtool.face_criteria(cn).method_error is None
    with pytest.raises(BadParameterError, match="unknown normalization methods"):
        meshtool.face_criteria(cn, methods=["newton", "halley"])


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("name", DEFAULT_METHODS)
def test_compiled_method_errors_equal_the_reference(name, dtype):
    rng = np.random.default_rng(8)
    cn = np.concatenate([random_faces(rng, 300, s, u) for s in (1e-4, 0.01, 0.3, 1.5)
                         for u in (True, False)]).astype(dtype)
    cn[:3, 1] = np.nan
    a, b = ref.face_method_error(cn, name), fast.face_method_error(cn, name)
    assert a.dtype == b.dtype == dtype
    np.testing.assert_array_equal(np.isinf(a), np.isinf(b))
    fin = np.isfinite(a)
    np.testing.assert_array_max_ulp(a[fin], b[fin], maxulp=2)
    assert np.isinf(b[:3]).all()
