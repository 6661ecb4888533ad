"""Numerical stability (issue 7): float32 vs float64 at every angle, whole-mesh flags invariant
under translation and scale, and the threshold boundary rule."""

from __future__ import annotations

import numpy as np
import pytest

from meshtool.criteria import face_criteria
from meshtool.guard import decide_normalize, skip_allowed
from meshtool.kernels.criteria import face_specular

import hardcases as hc

# ----------------------------------------------------------------------------- criteria sweep

ANGLES = np.concatenate([np.logspace(-6, np.log10(np.pi), 200), np.pi - np.logspace(-6, -1, 40)])


def _rot(axis, ang):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(ang) * k + (1 - np.cos(ang)) * k @ k


def _corner_sets():
    """Faces whose corner normals are spread by each angle, in three shapes:
    (a) two equal, one tilted; (b) a symmetric fan; (c) one tilted each way (the widest pair is
    2 * angle, capped at pi). All unit float64, built from an arbitrary base direction."""
    base = np.array([0.36, -0.48, 0.8])
    t1 = np.cross(base, [1.0, 0, 0])
    t2 = np.cross(base, t1)
    out = []
    for a in ANGLES:
        r1, r2 = _rot(t1, a), _rot(t2, a)
        out.append([base, base, r1 @ base])
        out.append([base, r1 @ base, r2 @ base])
        out.append([base, _rot(t1, min(a, np.pi / 2)) @ base, _rot(t1, -min(a, np.pi / 2)) @ base])
    cn = np.asarray(out)
    return cn / np.linalg.norm(cn, axis=2, keepdims=True)


def _rel_ok(v32, v64, floor=1e-7, rtol=1e-4):
    v32 = v32.astype(np.float64)
    big = np.abs(v64) > floor
    rel = np.abs(v32[big] - v64[big]) / np.abs(v64[big])
    small_ok = np.abs(v32[~big] - v64[~big]) <= rtol * floor + 4e-7 * np.abs(v64[~big]) + 1e-7
    return rel, small_ok


@pytest.mark.parametrize("name", ["eta", "eta_quadratic", "bound"])
def test_float32_matches_float64_at_every_angle(name):
    cn64 = _corner_sets()
    # float32 inputs are the float64 normals rounded; compare against float64 of those same
    # rounded normals so only the arithmetic differs, not the input
    cn32 = cn64.astype(np.float32)
    v64 = getattr(face_criteria(cn32.astype(np.float64)), name)
    v32 = getattr(face_criteria(cn32), name)
    assert v32.dtype == np.float32 and v64.dtype == np.float64
    assert np.isfinite(v32).all() and np.isfinite(v64).all()
    rel, small_ok = _rel_ok(v32, v64)
    assert rel.max() < 1e-4, (name, rel.max())
    assert small_ok.all()


def test_eta_linear_float32_matches_float64():
    cn = _corner_sets().astype(np.float32)
    v64 = face_criteria(cn.astype(np.float64)).eta_linear
    v32 = face_criteria(cn).eta_linear
    # linear form has a constant -0.018 on a flat face: compare in absolute terms too
    assert np.abs(v32 - v64).max() < 1e-4 * np.abs(v64).max()
    big = np.abs(v64) > 1e-7
    assert (np.abs(v32[big] - v64[big]) / np.abs(v64[big])).max() < 1e-4


@pytest.mark.parametrize("n", [1.0, 8.0, 64.0, 1000.0])
def test_specular_float32_matches_float64(n):
    # the specular formula alone: the same bounds, rounded to float32, in both precisions
    b32 = face_criteria(_corner_sets()).bound.astype(np.float32)
    s64 = face_specular(b32.astype(np.float64), n)
    s32 = face_specular(b32, n)
    assert s32.dtype == np.float32 and np.isfinite(s32).all()
    big = s64 > 1e-7
    assert (np.abs(s32[big] - s64[big]) / s64[big]).max() < 1e-4 + 1e-6 * n


def test_eta_naive_shows_the_cancellation_in_float32():
    """The one exception: eq. (1) as printed loses everything in float32 at small angles."""
    cn = _corner_sets().astype(np.float32)
    small = np.repeat(ANGLES, 3) < 1e-4
    ref = face_criteria(cn.astype(np.float64)).eta
    naive32 = face_criteria(cn).eta_naive
    rel = np.abs(naive32[small].astype(np.float64) - ref[small]) / ref[small]
    assert rel.max() > 0.5            # measurably wrong (often 0 or a few ulps of 1)
    eta32 = face_criteria(cn).eta
    assert (np.abs(eta32[small] - ref[small]) / ref[small]).max() < 1e-4


def test_near_antiparallel_criteria_are_finite_and_force_normalize():
    base = np.array([0.0, 0.6, 0.8])
    out = []
    for eps in (0.0, 1e-12, 1e-9, 1e-6, 1e-3):
        r = _rot([1.0, 0, 0], np.pi - eps) @ base
        out.append([base, r, base])
        out.append([base, r, -base])
    for dt in (np.float32, np.float64):
        cn = np.asarray(out, dtype=dt)
        crit = face_criteria(cn)
        for name in ("eta", "eta_linear", "eta_quadratic", "bound"):
            v = getattr(crit, name)
            assert np.isfinite(v).all(), (dt, name)
            assert (v > 0.5).all(), (dt, name, v)
        assert decide_normalize(crit, criterion="bound", threshold=0.5).normalize.all()
        assert decide_normalize(crit, criterion="eta", threshold=0.5).normalize.all()


# ----------------------------------------------------------------------------- boundary rule

@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_threshold_exactly_at_the_value_skips_every_time(dtype):
    cn = _corner_sets().astype(dtype)
    crit = face_criteria(cn)
    for name in ("eta", "bound", "eta_quadratic"):
        values = getattr(crit, name)
        for v in values[::37]:
            t = float(v)                       # the value itself, as a Python float
            first = skip_allowed(values, t)
            assert first[values == v].all()    # equal -> may skip (<=)
            assert not first[values > v].any()
            for _ in range(3):                 # same decision every time
                assert np.array_equal(skip_allowed(values, t), first)
            d = decide_normalize(crit, criterion=name.replace("_", "-"), threshold=t)
            assert np.array_equal(d.normalize, ~first)


def test_threshold_between_float32_neighbours_rounds_once():
    v = np.array([np.float32(0.005)], dtype=np.float32)
    # a float64 threshold that rounds to the same float32 skips; the next float32 up does too;
    # the next float32 down does not
    assert skip_allowed(v, 0.005)[0]
    assert not skip_allowed(v, float(np.nextafter(np.float32(0.005), np.float32(0))))[0]
    assert skip_allowed(v, float(np.nextafter(np.float32(0.005), np.float32(1))))[0]


def test_nan_and_inf_never_skip_even_with_an_infinite_threshold():
    v = np.array([np.nan, np.inf, 0.0])
    assert skip_allowed(v, np.inf).tolist() == [False, False, True]
    assert skip_allowed(v, 0.0).tolist() == [False, False, True]


# ----------------------------------------------------------------------------- whole-mesh flags

@pytest.fixture(scope="module")
def compute_normals():
    from meshtool.normals import compute_normals
    return compute_normals


def _raw(vertices, faces, normals=None):
    from meshtool.io.base import RawMesh
    return RawMesh(vertices=np.asarray(vertices, dtype=np.float64), faces=np.asarray(faces),
                   normals=normals, format="ply", path="mem.ply")


def _flags(compute_normals, vertices, faces, weighting, threshold, criterion="eta"):
    mesh = compute_normals(_raw(vertices, faces), normals=weighting)
    crit = face_criteria(mesh.corner_normals)
    d = decide_normalize(crit, criterion=criterion, threshold=threshold,
                         face_degenerate=mesh.face_degenerate)
    return d.normalize, crit.get(criterion)


def _bumpy(n=14):
    v, f, _ = hc.base_mesh(n, curvature=0.4)
    rng = np.random.default_rng(7)
    v = v + rng.normal(scale=0.02, size=v.shape) * [1, 1, 3]
    return v, f


def _safe_threshold(values):
    """A threshold in the widest gap of the middle half of the values (a margin for rounding)."""
    s = np.sort(values[np.isfinite(values)])
    lo, hi = len(s) // 4, 3 * len(s) // 4
    gaps = np.diff(s[lo:hi])
    k = int(np.argmax(gaps)) + lo
    return 0.5 * (s[k] + s[k + 1]), s[k + 1] - s[k]


@pytest.mark.parametrize("weighting", ["angle", "area", "uniform"])
@pytest.mark.parametrize("transform", ["translate 1e6", "scale 1e-6", "scale 1e6",
                                       "scale 1e-30", "scale 1e30", "scale 1e-150", "scale 1e150",
                                       "translate 1e6 scale 1e-6"])
def test_flags_invariant_under_translation_and_scale(compute_normals, weighting, transform):
    v, f = _bumpy()
    ref_flags, ref_eta = _flags(compute_normals, v, f, weighting, 1.0)
    t, gap = _safe_threshold(ref_eta)
    assert gap > 1e-6
    ref_flags, _ = _flags(compute_normals, v, f, weighting, t)
    assert 0 < ref_flags.sum() < len(f)          # a real mixture of flags
    w = v.copy()
    for op, val in zip(transform.split()[::2], transform.split()[1::2]):
        w = w + float(val) if op == "translate" else w * float(val)
    flags, eta = _flags(compute_normals, w, f, weighting, t)
    assert np.array_equal(flags, ref_flags)
    rel = np.abs(eta - ref_eta) / np.maximum(ref_eta, 1e-12)
    assert rel.max() < (1e-4 if "translate" in transform else 1e-9)


def test_flags_of_degenerate_faces_are_normalize_under_scale(compute_normals):
    v, f = _bumpy(6)
    v = np.vstack([v, v[:1], v[:1] * 0.5 + v[1:2] * 0.5])
    f = np.vstack([f, [[0, len(v) - 2, 1], [0, 1, len(v) - 1]]])   # zero-area faces
    for s in (1.0, 1e-30, 1e30):
        flags, _ = _flags(compute_normals, v * s, f, "angle", 0.005)
        assert flags[-2:].all()


def test_bake_at_a_threshold_equal_to_a_face_value_skips_that_face_every_time(compute_normals):
    from meshtool.pipeline import bake
    v, f = _bumpy(8)
    mesh = compute_normals(_raw(v, f), normals="angle")
    first = bake(mesh, threshold=1.0)
    for criterion in ("eta", "bound", "eta-quadratic"):
        values = bake(mesh, criterion=criterion, threshold=1.0).value
        finite = np.sort(values[np.isfinite(values)])
        for t in finite[:: max(1, len(finite) // 7)]:
            runs = [bake(mesh, criterion=criterion, threshold=float(t)).normalize for _ in range(3)]
            assert all(np.array_equal(r, runs[0]) for r in runs[1:])
            assert not runs[0][values == t].any()          # equal: may skip
            assert runs[0][values > t].all()               # above: must normalize
    assert first.normalize.dtype == bool
