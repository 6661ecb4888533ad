"""Per-face criteria: paper values, brute force, float32 accuracy, invariances, undefined faces.

The numpy reference (meshtool.kernels.criteria) and the compiled kernels
(meshtool.kernels.criteria_fast) are both checked; test_criteria_fast.py holds them equal.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, strategies as st

import meshtool
import rounding
from meshtool.errors import BadParameterError
from meshtool.kernels import criteria as ref

FIELDS = ("eta", "eta_naive", "eta_linear", "eta_quadratic", "bound")


def edge_term(d):
    """The paper's edge error as printed, in float64."""
    return 1 - np.sqrt((1 + d) / 2)


def rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def faces_at_angle(rng, n, phi):
    """(n, 3, 3) unit normals: corner 0 random, corners 1, 2 at angle phi from it (random azimuth)."""
    a = rng.normal(size=(n, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    out = [a]
    for _ in range(2):
        t = np.cross(a, rng.normal(size=(n, 3)))
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        out.append(np.cos(phi) * a + np.sin(phi) * t)
    return np.stack(out, axis=1)


def random_faces(rng, n, spread, unit=True):
    base = rng.normal(size=(n, 1, 3))
    base /= np.linalg.norm(base, axis=2, keepdims=True)
    cn = base + spread * rng.normal(size=(n, 3, 3))
    cn /= np.linalg.norm(cn, axis=2, keepdims=True)
    if not unit:
        cn *= rng.uniform(0.7, 1.3, size=(n, 3, 1))
    return cn


# ----------------------------------------------------------------------------- paper values

def test_edge_term_at_0_2_rad_is_paper_value():
    na = np.array([0.0, 0.0, 1.0])
    nb = np.array([0.0, np.sin(0.2), np.cos(0.2)])
    assert round(float(ref.edge_error(na, nb)), 6) == 0.004996
    assert ref.edge_error(na, nb) < 0.005                       # the paper's "< 0.5 %"
    assert ref.edge_error(na, nb) == pytest.approx(edge_term(np.cos(0.2)), rel=1e-12)
    # a face with two equal corners: two edges at 0.2 rad, one of length 0
    cn = np.stack([na, nb, na])[None]
    crit = meshtool.face_criteria(cn)
    assert crit.eta[0] == pytest.approx(2 * 0.0049958347219742905, rel=1e-12)
    # the worst point is the midpoint of an edge at 0.2 rad: bound = e(Na, Nb)
    assert crit.bound[0] == pytest.approx(0.0049958347219742905, rel=1e-12)


def test_chebyshev_interpolation_gives_paper_coefficients():
    # per edge: linear c0 + c1 d, quadratic c0 + c1 d + c2 d^2, over d = Na.Nb in [0, 1]
    # (the paper's constants are 3 x per-edge constant: 0.855 = 3 x 0.285, 0.876 = 3 x 0.292)
    paper = {1: [0.285, -0.291], 2: [0.292, -0.341, 0.049]}
    dense = np.linspace(0, 1, 200001)

    def rounded(c):
        return [round(float(x), 3) for x in c]

    for deg, coef in paper.items():
        k = np.arange(deg + 1)
        nodes = (np.cos((2 * k + 1) * np.pi / (2 * (deg + 1))) + 1) / 2
        cheb = np.polynomial.polynomial.polyfit(nodes, edge_term(nodes), deg)
        assert rounded(cheb) == coef
        # a uniform least-squares fit is a different polynomial: it does not round to the
        # paper's (0.2837 - 0.2912 d; 0.2919 - 0.3408 d + 0.0496 d^2)
        lsq = np.polynomial.polynomial.polyfit(dense, edge_term(dense), deg)
        assert rounded(lsq) != coef
        assert rounded(lsq) == {1: [0.284, -0.291], 2: [0.292, -0.341, 0.05]}[deg]
        # the least-squares fit in the Chebyshev weight 1 / sqrt(1 - x^2) (discretely: a fit
        # at 2,000 Chebyshev nodes; it is the truncated Chebyshev series) is the issue's
        # "0.286 / -0.292": not the paper's either
        many = (np.cos((2 * np.arange(2000) + 1) * np.pi / 4000) + 1) / 2
        wlsq = np.polynomial.Chebyshev.fit(many, edge_term(many), deg, domain=[0, 1])
        wlsq = wlsq.convert(kind=np.polynomial.Polynomial).coef
        assert rounded(wlsq) == {1: [0.286, -0.292], 2: [0.292, -0.342, 0.05]}[deg]
        series = np.polynomial.Chebyshev.interpolate(edge_term, 40, domain=[0, 1])
        trunc = series.truncate(deg + 1).convert(kind=np.polynomial.Polynomial).coef
        np.testing.assert_allclose(trunc, wlsq, atol=1e-12)
        assert rounded(wlsq) != coef
    # the paper's per-face constants
    assert round(3 * 0.285, 3) == 0.855 and round(3 * 0.292, 3) == 0.876


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_flat_face_values(dtype):
    cn = np.tile(np.array([0.6, 0.0, 0.8]), (1, 3, 1)).astype(dtype)
    crit = meshtool.face_criteria(cn)
    assert crit.eta_linear[0] == pytest.approx(-0.018, rel=1e-6)   # weakness 1: negative
    assert crit.eta[0] == 0 and crit.eta_quadratic[0] == 0
    assert crit.bound[0] <= 2 * np.finfo(dtype).eps                  # |N| rounded to dtype
    assert all(crit.get(f).dtype == dtype for f in FIELDS)


def test_e_forms_equal_the_printed_d_forms_for_unit_normals():
    rng = np.random.default_rng(1)
    cn = random_faces(rng, 2000, 0.5)
    d = np.stack([np.einsum("fk,fk->f", cn[:, i], cn[:, j]) for i, j in ref.EDGES], axis=1)
    lin_d = 0.855 - 0.291 * d.sum(axis=1)
    quad_d = 0.876 - 0.341 * d.sum(axis=1) + 0.049 * (d ** 2).sum(axis=1)
    crit = meshtool.face_criteria(cn)
    np.testing.assert_allclose(crit.eta_linear, lin_d, atol=1e-13)
    np.testing.assert_allclose(crit.eta_quadratic, quad_d, atol=1e-13)
    eta_d = edge_term(d).sum(axis=1)
    np.testing.assert_allclose(crit.eta, eta_d, rtol=1e-9)
    np.testing.assert_allclose(crit.eta_naive, eta_d, rtol=1e-12, atol=1e-15)


# ----------------------------------------------------------------------------- brute force

def barycentric_grid(m):
    i, j = np.meshgrid(np.arange(m + 1), np.arange(m + 1))
    ok = i + j <= m
    return np.stack([i[ok], j[ok], (m - i - j)[ok]], axis=1) / m


def brute_bound(cn, m=80):
    lam = barycentric_grid(m)
    out, pmin = [], []
    for chunk in np.array_split(cn, max(1, len(cn) // 400)):
        p = np.linalg.norm(np.einsum("sc,fck->fsk", lam, chunk), axis=2)
        out.append(np.maximum(1 - p.min(axis=1), p.max(axis=1) - 1))
        pmin.append(p.min(axis=1))
    return np.concatenate(out), np.concatenate(pmin)


@pytest.mark.parametrize("module, dtype", [("ref", np.float64), ("fast", np.float64),
                                           ("ref", np.float32), ("fast", np.float32)])
def test_bound_equals_dense_barycentric_sampling(module, dtype):
    """float32: the kernels on float32 normals against the float64 sampling of the same
    (float32) numbers, allowing a few float32 roundings on top of the grid resolution."""
    mod = ref if module == "ref" else pytest.importorskip("meshtool.kernels.criteria_fast")
    rng = np.random.default_rng(7)
    parts = []
    for spread in (1e-3, 0.05, 0.3, 1.0, 3.0):
        for unit in (True, False):
            cn = random_faces(rng, 300, spread, unit)
            cn[:30, 1] = cn[:30, 0]                  # two equal corners
            cn[30:40, 1:] = cn[30:40, :1]            # all three equal
            parts.append(cn)
    cn = np.concatenate(parts).astype(dtype)
    m = 80
    h = 1 / m
    bound = mod.face_bound(cn)
    assert bound.dtype == dtype
    cn = cn.astype(np.float64)
    sampled, pgrid = brute_bound(cn, m)
    d = np.stack([ref._pair_sq(cn, i, j) for i, j in ref.EDGES], axis=1)
    # never below the sampled error; above it at most by the grid resolution: the optimum
    # is within h of a sample in both barycentric directions, so (|p| 1-Lipschitz)
    # |p_grid| - |p*| <= 2 h max|N_i - N_j|, and (|p|^2 a quadratic of curvature
    # <= 2 sum D) |p_grid|^2 - |p*|^2 <= 2 h^2 sum D
    tol = np.minimum(2 * h * np.sqrt(d.max(axis=1)),
                     2 * h * h * d.sum(axis=1) / np.maximum(pgrid, 1e-300))
    # float32: below the exact value by at most a few float32 roundings (measured: 2.5e-7
    # relative at most)
    slack = 1e-13 if dtype == np.float64 else 4 * np.finfo(np.float32).eps * sampled + 1e-9
    assert np.all(bound >= sampled - slack)
    assert np.all(bound - sampled <= tol + slack)
    assert np.median((bound - sampled) / np.maximum(bound, 1e-300)) < 1e-3
    assert np.all(np.isfinite(bound))


def test_eta_is_at_least_bound_for_unit_normals():
    rng = np.random.default_rng(3)
    cn = np.concatenate([random_faces(rng, 2000, s) for s in (1e-4, 1e-2, 0.3, 2.0)]
                        + [faces_at_angle(rng, 500, phi) for phi in (1e-5, 0.2, 1.5, 3.1)])
    crit = meshtool.face_criteria(cn)
    assert np.all(crit.eta >= crit.bound * (1 - 1e-12))
    # and it is the conservative factor the paper's sum gives on small faces (about 2)
    small = random_faces(rng, 2000, 1e-2)
    c = meshtool.face_criteria(small)
    ratio = np.median(c.bound / c.eta)
    assert 0.4 < ratio < 0.7


def test_antiparallel_and_origin_inside_give_bound_one():
    cn = np.array([
        [[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]],                      # antiparallel pair
        [[1.0, 0, 0], [-0.5, np.sqrt(3) / 2, 0], [-0.5, -np.sqrt(3) / 2, 0]],  # origin inside
    ])
    for dtype in (np.float64, np.float32):
        crit = meshtool.face_criteria(cn.astype(dtype), shininess=16)
        np.testing.assert_allclose(crit.bound, 1.0, rtol=1e-6)
        np.testing.assert_allclose(crit.specular, 1.0, rtol=1e-6)
        assert np.all(crit.eta >= 1)


def test_long_normals_bound_is_overshoot():
    cn = np.tile(np.array([0.0, 0.0, 1.0]), (1, 3, 1)) * np.array([1.0, 1.5, 1.0])[None, :, None]
    assert ref.face_bound(cn)[0] == pytest.approx(0.5, rel=1e-15)


# ----------------------------------------------------------------------------- float32

ANGLES = np.concatenate([np.logspace(-6, 0, 13), [1.5, 2.5, 3.0, 3.14, np.pi - 1e-4]])


def _crit32_and_64(cn64, shininess=32.0):
    x32 = cn64.astype(np.float32)
    return (meshtool.face_criteria(x32, shininess=shininess),
            meshtool.face_criteria(x32.astype(np.float64), shininess=shininess))


def test_float32_eta_matches_float64_at_every_angle():
    rng = np.random.default_rng(11)
    for phi in ANGLES:
        c32, c64 = _crit32_and_64(faces_at_angle(rng, 300, phi))
        np.testing.assert_allclose(c32.eta, c64.eta, rtol=1e-4, err_msg=f"phi={phi}")
        np.testing.assert_allclose(c32.eta_quadratic, c64.eta_quadratic, rtol=1e-4,
                                   err_msg=f"phi={phi}")
        np.testing.assert_allclose(c32.eta_linear, c64.eta_linear, rtol=1e-4, atol=1e-9)
        for name in ("bound", "specular"):
            a, b = c32.get(name), c64.get(name)
            big = b > 1e-7
            np.testing.assert_allclose(a[big], b[big], rtol=1e-4, err_msg=f"{name} phi={phi}")
            # where tiny, it is still right in absolute terms (float32 rounding of |N|)
            np.testing.assert_allclose(a[~big], b[~big], atol=1e-8, err_msg=f"{name} phi={phi}")


def test_float32_eta_naive_is_measurably_wrong():
    rng = np.random.default_rng(12)
    cn = faces_at_angle(rng, 300, 1e-3)
    c32, c64 = _crit32_and_64(cn)
    rel = np.abs(c32.eta_naive / c64.eta - 1)
    assert np.median(rel) > 0.01           # PAPER.md: 5 % off at 1e-3 rad
    assert np.all(np.abs(c32.eta / c64.eta - 1) < 1e-5)
    tiny = faces_at_angle(rng, 300, 1e-4)
    c32, c64 = _crit32_and_64(tiny)
    assert np.mean(c32.eta_naive == 0) > 0.5    # the printed form says "flat" ...
    assert np.all(c64.eta > 2.4e-9)             # ... where eta is 2.5e-9 to 7.5e-9


def test_float32_bound_naive_form_would_cancel():
    # 1 - |p| evaluated directly in float32 (the textbook way) against our bound
    rng = np.random.default_rng(13)
    cn = faces_at_angle(rng, 300, 1e-3).astype(np.float32)
    b32 = meshtool.face_criteria(cn).bound
    b64 = ref.face_bound(cn.astype(np.float64))
    np.testing.assert_allclose(b32, b64, rtol=1e-4)
    centroid = cn.mean(axis=1)
    naive = np.float32(1) - np.sqrt((centroid * centroid).sum(axis=1))   # at the centroid
    centroid64 = np.linalg.norm(cn.astype(np.float64).mean(axis=1), axis=1)
    assert np.median(np.abs(naive / (1 - centroid64) - 1)) > 0.01


# ----------------------------------------------------------------------------- invariance

SHININESS = 32.0
CRITERIA_CHECKED = ("eta", "eta_quadratic", "eta_linear", "eta_naive", "bound", "specular")


def _assert_same_up_to_rounding(base, other, cn_base, cn_other, delta, dtype):
    """Each criterion of ``other`` (inputs within ``delta`` of ``cn_base``'s, in exact
    arithmetic) equals ``base``'s within what the rounding of the inputs and of both
    evaluations allows (tests/rounding.py), not within a bare rtol."""
    moved = rounding.perturbation_bounds(cn_base, delta, SHININESS)
    ev_b = rounding.evaluation_bounds(cn_base, {k: base.get(k) for k in CRITERIA_CHECKED},
                                      dtype, SHININESS)
    ev_o = rounding.evaluation_bounds(cn_other, {k: other.get(k) for k in CRITERIA_CHECKED},
                                      dtype, SHININESS)
    for name in CRITERIA_CHECKED:
        rounding.assert_close_by_conditioning(name, other.get(name), base.get(name),
                                              moved[name] + ev_b[name] + ev_o[name])


@given(seed=st.integers(0, 2 ** 32 - 1), spread=st.sampled_from([1e-3, 0.05, 0.5, 2.0]),
       perm=st.permutations([0, 1, 2]), unit=st.booleans(),
       dtype=st.sampled_from([np.float64, np.float32]))
@example(seed=1797094, spread=1e-3, perm=[0, 1, 2], unit=True, dtype=np.float64)   # issue 13
def test_invariant_under_rotation_and_corner_permutation(seed, spread, perm, unit, dtype):
    """Rotating every normal, permuting a face's corners or reversing its winding changes no
    criterion beyond rounding: the rotated input is itself rounded (within
    ``rounding.rotation_error`` of the exact rotation; hypothesis seed 1797094 at spread 1e-3
    moved the bound by 4e-8 relative, 5e-16 absolute, against the exact bound's own change of
    3.6e-8 relative), and each evaluation rounds. A permutation changes no input number."""
    rng = np.random.default_rng(seed)
    cn64 = random_faces(rng, 64, spread, unit)
    q = rotation(rng)
    cn = cn64.astype(dtype)
    rot = (cn.astype(np.float64) @ q.T).astype(dtype)          # rotated in float64, stored in dtype
    base = meshtool.face_criteria(cn, shininess=SHININESS)
    other = meshtool.face_criteria(rot, shininess=SHININESS)
    delta = rounding.rotation_error(cn, q, dtype)
    _assert_same_up_to_rounding(base, other, cn, rot, delta, dtype)
    zero = np.zeros((len(cn), 3))
    for order in (list(perm), [2, 1, 0]):                     # a permutation; reversed winding
        other = meshtool.face_criteria(cn[:, order], shininess=SHININESS)
        _assert_same_up_to_rounding(base, other, cn, cn[:, order], zero, dtype)
        # eta's three edge terms are the same numbers in another order (e(a, b) = e(b, a)
        # bit for bit): only the two additions differ, each within u of its sum
        g2 = 2 * rounding.gamma(2, rounding.unit_roundoff(dtype))
        rounding.assert_close_by_conditioning("eta (summation order)", other.eta, base.eta,
                                              g2 * np.abs(base.eta))


def test_conditioning_tolerance_catches_a_real_change():
    """The invariance test's tolerance is not vacuous: lengthening every normal by 64 times the
    rotation's rounding (in exact arithmetic the bound then drops by about that much) breaks
    it on every face, for the bound and for eta_naive, while the rotation itself passes."""
    rng = np.random.default_rng(4)
    cn = random_faces(rng, 64, 1e-3, True)
    q = rotation(rng)
    delta = rounding.rotation_error(cn, q)
    rot = cn @ q.T
    base = meshtool.face_criteria(cn, shininess=SHININESS)
    _assert_same_up_to_rounding(base, meshtool.face_criteria(rot, shininess=SHININESS), cn,
                                rot, delta, np.float64)
    longer = rot * (1 + 64 * delta.max())
    other = meshtool.face_criteria(longer, shininess=SHININESS)
    moved = rounding.perturbation_bounds(cn, delta, SHININESS)
    for name in ("bound", "eta_naive"):
        ev = rounding.evaluation_bounds(cn, {k: base.get(k) for k in CRITERIA_CHECKED},
                                        np.float64, SHININESS)[name]
        ev2 = rounding.evaluation_bounds(longer, {k: other.get(k) for k in CRITERIA_CHECKED},
                                         np.float64, SHININESS)[name]
        assert np.all(np.abs(other.get(name) - base.get(name)) > moved[name] + ev + ev2), name


# ----------------------------------------------------------------------------- undefined

@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_undefined_faces_are_inf_never_nan(dtype):
    good = np.array([[0, 0, 1.0], [0, 0.1, 0.99498744], [0.1, 0, 0.99498744]])
    bad = []
    for k in range(3):
        for value in (np.nan, np.inf, -np.inf):
            f = good.copy()
            f[k, 1] = value
            bad.append(f)
        f = good.copy()
        f[k] = 0.0
        bad.append(f)
    cn = np.stack([good] + bad).astype(dtype)
    crit = meshtool.face_criteria(cn, shininess=8.0)
    for name in FIELDS + ("specular",):
        v = crit.get(name)
        assert v.dtype == dtype
        assert np.isfinite(v[0])
        assert np.all(v[1:] == np.inf), name
    assert ref.undefined_faces(cn).tolist() == [False] + [True] * len(bad)


def test_no_nan_on_hard_but_defined_inputs():
    cn = np.array([
        [[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0]],
        [[0, 0, 1.0], [0, 0, -1.0], [0, 0, 1.0]],
        [[0, 0, 1e-200], [0, 0, 1.0], [0, 1.0, 0]],
        [[0, 0, 1e200], [0, 0, 1.0], [0, 1.0, 0]],
        [[0, 0, 1.0], [0, 0, 2.0], [0, 0, 3.0]],           # collinear, not unit
        [[1e-30, 0, 0], [0, 1e-30, 0], [0, 0, 1e-30]],
    ])
    for dtype in (np.float64, np.float32):
        with np.errstate(over="ignore"):            # 1e200 is inf in float32: undefined
            x = cn.astype(dtype)
        crit = meshtool.face_criteria(x, shininess=4)
        for name in FIELDS + ("specular",):
            assert not np.any(np.isnan(crit.get(name))), name
    np.testing.assert_allclose(ref.face_bound(cn[4:5]), 2.0)


def test_specular_formula():
    b = np.array([0.0, 1e-9, 0.004996, 0.5, 1.0, np.inf])
    s = ref.face_specular(b, 32)
    np.testing.assert_allclose(s[2:4], 1 - (1 - b[2:4]) ** 32, rtol=1e-12)
    assert s[0] == 0
    assert s[1] == pytest.approx(32e-9 - 496e-18, rel=1e-12)      # 1 - (1-b)^32, series
    assert s[4] == 1 and s[5] == np.inf
    # paper: at 0.2 rad n = 1 gives 0.5 %, n = 32 about 15 %
    assert ref.face_specular(np.array([0.004996]), 1)[0] == pytest.approx(0.004996)
    assert 0.14 < ref.face_specular(np.array([0.004996]), 32)[0] < 0.16


def test_bad_input_raises_bad_parameter():
    with pytest.raises(BadParameterError, match="shape"):
        meshtool.face_criteria(np.zeros((4, 3)))
    with pytest.raises(BadParameterError, match="shininess"):
        meshtool.face_criteria(np.zeros((1, 3, 3)), shininess=-1)
    with pytest.raises(BadParameterError, match="shininess"):
        meshtool.face_criteria(np.zeros((1, 3, 3)), shininess=np.nan)
    with pytest.raises(BadParameterError, match="shininess"):
        meshtool.face_criteria(np.zeros((1, 3, 3)), shininess="shiny")


def test_through_the_faces_equals_the_corner_normals():
    """vertex_normals + faces gives what the gathered corner normals give, bit for bit;
    ``criteria`` picks the fields (the others stay None) and ``dtype`` the compute type."""
    rng = np.random.default_rng(22)
    vn = rng.normal(size=(300, 3)).astype(np.float32)
    vn /= np.linalg.norm(vn, axis=1, keepdims=True)
    faces = rng.integers(0, 300, size=(1000, 3))
    full = meshtool.face_criteria(vn[faces], shininess=8)
    through = meshtool.face_criteria(vertex_normals=vn, faces=faces, shininess=8)
    for name in FIELDS + ("specular",):
        np.testing.assert_array_equal(through.get(name), full.get(name))
        assert through.get(name).dtype == np.float32
    some = meshtool.face_criteria(vertex_normals=vn, faces=faces.astype(np.int32),
                                  criteria=["eta-quadratic", "excess"], dtype=np.float64)
    assert some.eta is None and some.bound is None and some.eta_naive is None
    np.testing.assert_array_equal(some.eta_quadratic,
                                  ref.face_eta_quadratic(vn.astype(np.float64)[faces]))
    np.testing.assert_array_equal(some.excess, ref.face_excess(vn.astype(np.float64)[faces]))
    # the specular error needs the bound: asked for with a shininess, it comes too
    spec = meshtool.face_criteria(vn[faces], criteria=["eta"], shininess=4)
    assert spec.bound is not None and spec.specular is not None and spec.eta_linear is None


@pytest.mark.parametrize("kw, msg", [
    ({}, "give corner_normals, or vertex_normals"),
    ({"corner_normals": np.zeros((2, 3, 3)), "vertex_normals": np.zeros((3, 3))}, "not both"),
    ({"corner_normals": np.zeros((2, 3, 3)), "faces": [[0, 1, 2]]}, "faces go with"),
    ({"vertex_normals": np.zeros((3, 3))}, "vertex_normals need faces"),
    ({"vertex_normals": np.zeros((3, 2)), "faces": [[0, 1, 2]]}, r"shape \(V, 3\)"),
    ({"vertex_normals": np.zeros((3, 3)), "faces": [[0, 1]]}, r"\(F, 3\) integer"),
    ({"vertex_normals": np.zeros((3, 3)), "faces": [[0, 1.5, 2]]}, r"\(F, 3\) integer"),
    ({"vertex_normals": np.zeros((3, 3)), "faces": [[0, 1, 3]]}, r"in \[0, 3\), got 0\.\.3"),
    ({"vertex_normals": np.zeros((3, 3)), "faces": [[0, -1, 2]]}, r"in \[0, 3\), got -1\.\.2"),
    ({"corner_normals": np.zeros((2, 3, 3)), "criteria": ["eta", "angle"]}, "unknown criteria"),
    ({"corner_normals": np.zeros((2, 3, 3)), "dtype": np.float16}, "dtype must be"),
])
def test_bad_normals_input_raises_bad_parameter(kw, msg):
    with pytest.raises(BadParameterError, match=msg):
        meshtool.face_criteria(**kw)


def test_last_vertex_index_is_in_range():
    vn = np.tile([0.0, 0.0, 1.0], (3, 1))
    c = meshtool.face_criteria(vertex_normals=vn, faces=[[0, 1, 2]])
    assert c.eta[0] == 0 and c.bound[0] == 0


def test_empty_and_integer_input():
    crit = meshtool.face_criteria(np.zeros((0, 3, 3), np.float32), shininess=2)
    assert crit.eta.shape == (0,) and crit.eta.dtype == np.float32
    crit = meshtool.face_criteria(np.array([[[0, 0, 1], [0, 0, 1], [0, 1, 0]]]))
    assert crit.eta.dtype == np.float64
    assert crit.eta[0] == pytest.approx(2 * edge_term(0.0))


def test_per_face_shininess():
    rng = np.random.default_rng(21)
    cn = random_faces(rng, 50, 0.05)
    n = rng.uniform(0, 64, size=50)
    crit = meshtool.face_criteria(cn, shininess=n)
    np.testing.assert_allclose(crit.specular, 1 - (1 - crit.bound) ** n, rtol=1e-9, atol=1e-15)
    with pytest.raises(BadParameterError):
        meshtool.face_criteria(cn, shininess=n[:10])


def test_kernels_import_no_io_pipeline_or_cli():
    import ast
    from pathlib import Path
    root = Path(meshtool.__file__).parent / "kernels"
    for name in ("criteria.py", "criteria_fast.py", "normals.py"):
        tree = ast.parse((root / name).read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                mod = "." * node.level + (node.module or "")
            elif isinstance(node, ast.Import):
                mod = ",".join(a.name for a in node.names)
            else:
                continue
            for bad in ("io", "pipeline", "cli", "loading"):
                assert not mod.lstrip(".").startswith(bad), (name, mod)
                assert f"meshtool.{bad}" not in mod, (name, mod)
