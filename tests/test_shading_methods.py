"""Each normalization method's error on a set of normals matches its analytic error."""

from __future__ import annotations

import numpy as np
import pytest

from meshtool.kernels import shading as ks
from meshtool.render.fragments import fragment_normals


def _normals(x, seed=0):
    """Random directions scaled to squared length x (float64)."""
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((len(x), 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * np.sqrt(x)[:, None]


X = np.concatenate([1 - np.geomspace(1e-1, 1e-7, 40), 1 + np.geomspace(1e-7, 1e-1, 40)])


@pytest.mark.parametrize("method", ["exact", "rsqrt", "taylor", "newton", "none"])
def test_float64_length_error_is_analytic(method):
    n = _normals(X)
    got = np.linalg.norm(ks.normalize(n, method), axis=1) - 1
    np.testing.assert_allclose(got, ks.analytic_length_error(X, method), atol=4e-16, rtol=0)


def test_closed_forms():
    d = X - 1
    e = ks.analytic_length_error
    np.testing.assert_allclose(e(X, "none"), np.sqrt(X) - 1, rtol=1e-15)
    np.testing.assert_allclose(e(X, "newton"), (3 - X) / 2 * np.sqrt(X) - 1, rtol=1e-13,
                               atol=1e-17)
    # Newton: error -3/8 d^2 + O(d^3), always <= 0 (one Newton step from 1 undershoots)
    small = np.abs(d) < 1e-3
    mid = small & (np.abs(d) > 1e-5)    # below that, float64 rounding of e swamps d^2
    np.testing.assert_allclose(e(X, "newton")[mid] / d[mid] ** 2, -3 / 8, rtol=2e-3)
    assert (e(X, "newton") <= 1e-16).all()
    # Taylor (Lyon): error 5/16 d^3 + O(d^4), i.e. O((N.N - 1)^3)
    big = np.abs(d) > 1e-4          # below that, float64 rounding of e swamps d^3
    np.testing.assert_allclose(e(X, "taylor")[big & small] / d[big & small] ** 3, 5 / 16,
                               rtol=2e-3)
    assert (np.abs(e(X, "taylor")) <= 0.35 * np.abs(d) ** 3 + 4e-16).all()   # |d| <= 0.1


def test_paper_misprint_divide_by_three_is_wrong():
    n = np.array([[0.0, 0.0, 1.0]])
    assert np.allclose(n * (3 - 1.0) / 2, n)          # the corrected step keeps a unit normal
    assert not np.allclose(n * (3 - 1.0) / 3, n)      # "/3" would give 2/3


@pytest.mark.parametrize("method", ["exact", "rsqrt", "taylor", "newton", "none"])
def test_float32_compiled_matches_numpy_bitwise_and_analytic(method):
    rng = np.random.default_rng(1)
    cn = rng.standard_normal((500, 3, 3))
    cn /= np.linalg.norm(cn, axis=2, keepdims=True)
    cn = cn * 0.2 + np.array([0, 0, 1.0])          # clustered, like a smooth mesh
    cn /= np.linalg.norm(cn, axis=2, keepdims=True)
    b = rng.random((500, 3))
    b /= b.sum(axis=1, keepdims=True)
    cn32 = cn.astype(np.float32)
    b32 = b.astype(np.float32)
    got = fragment_normals(method, cn32, b32, np.ones(500, bool))
    ref = ks.normalize(ks.interpolate(cn32, b32), method)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, ref)
    # the float32 result has the analytic length error to float32 rounding
    lin = ks.interpolate(cn32, b32).astype(np.float64)
    x = (lin * lin).sum(axis=1)
    assert x.min() < 0.99
    err = np.linalg.norm(got.astype(np.float64), axis=1) - 1
    np.testing.assert_allclose(err, ks.analytic_length_error(x, method), atol=6e-7, rtol=0)


def test_slerp_unit_and_reproduces_corners_and_edges():
    rng = np.random.default_rng(2)
    cn = rng.standard_normal((300, 3, 3))
    cn /= np.linalg.norm(cn, axis=2, keepdims=True)
    cn = cn * 0.5 + np.array([0, 0, 1.0])
    cn /= np.linalg.norm(cn, axis=2, keepdims=True)
    b = rng.random((300, 3))
    b /= b.sum(axis=1, keepdims=True)
    s = ks.slerp3(cn, b)
    np.testing.assert_allclose(np.linalg.norm(s, axis=1), 1, atol=1e-14)
    # at a corner: that corner's normal
    for k in range(3):
        e = np.zeros((300, 3))
        e[:, k] = 1
        np.testing.assert_allclose(ks.slerp3(cn, e), cn[:, k], atol=1e-14)
    # on edge 0-1 at t: the great-circle point at angle t * theta from N0
    t = b[:, 1] / (b[:, 0] + b[:, 1])
    e01 = np.stack([1 - t, t, np.zeros(300)], 1)
    s01 = ks.slerp3(cn, e01)
    theta = np.arccos(np.clip((cn[:, 0] * cn[:, 1]).sum(1), -1, 1))
    ang0 = np.arccos(np.clip((s01 * cn[:, 0]).sum(1), -1, 1))
    np.testing.assert_allclose(ang0, t * theta, atol=1e-7)
    # compiled (float64) matches numpy to rounding
    got = fragment_normals("slerp", cn, b, np.ones(300, bool))
    np.testing.assert_allclose(got, s, atol=1e-14)
    got32 = fragment_normals("slerp", cn.astype(np.float32), b.astype(np.float32),
                             np.ones(300, bool))
    np.testing.assert_allclose(got32, s, atol=2e-6)
