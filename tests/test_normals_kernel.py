"""The compiled vertex-normal kernel equals a numpy reference and libigl's per_vertex_normals
(angle weighting against libigl on well-shaped meshes: tests/test_normals.py, fandisk)."""

import zlib

import numpy as np
import pytest

from conftest import shared_mesh_files
from meshtool.kernels import normals as kn

SMALL_FILES = [p for p in shared_mesh_files()
               if p.suffix.lower() in (".obj", ".off", ".stl", ".ply") and p.stat().st_size < 600_000]


def _reference(v, f, valid, weighting):
    """numpy reference: unit vertex normals and, per vertex, the conditioning of its sum:
    sum of weight x kappa / |weighted sum of unit face normals|, kappa = max over corners of |x||y| / |x cross y|
    (1 / sine of the face's sharpest angle), the conditioning of a face normal (large on slivers, whose normal is rounding noise).
    Large where the face normals around a vertex nearly cancel or are slivers; inf where they
    cancel exactly. Two correct evaluations may differ by rounding times this factor."""
    fv = f[valid]
    a, b, c = v[fv[:, 0]], v[fv[:, 1]], v[fv[:, 2]]
    n = np.cross(b - a, c - a)
    ln = np.linalg.norm(n, axis=1)
    un = n / ln[:, None]
    lab, lac, lbc = (np.linalg.norm(q - p, axis=1) for p, q in ((a, b), (a, c), (b, c)))
    kappa = np.maximum(1.0, np.maximum(np.maximum(lab * lac, lab * lbc), lac * lbc) / ln)
    if weighting == "area":
        w = np.repeat(ln[:, None], 3, axis=1)
    elif weighting == "uniform":
        w = np.ones((len(fv), 3))
    else:
        def ang(p, q, r):
            x, y = q - p, r - p
            return np.arctan2(np.linalg.norm(np.cross(x, y), axis=1), np.einsum("ij,ij->i", x, y))
        w = np.stack([ang(a, b, c), ang(b, c, a), ang(c, a, b)], axis=1)
    acc = np.zeros_like(v)
    tot = np.zeros(len(v))
    for k in range(3):
        np.add.at(acc, fv[:, k], w[:, k, None] * un)
        np.add.at(tot, fv[:, k], w[:, k] * kappa)
    length = np.linalg.norm(acc, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return acc / length[:, None], tot / length


def _agree(got, want, cond, what):
    tol = 1e-13 * np.where(np.isfinite(cond), np.maximum(cond, 1.0), np.inf)
    nan_got, nan_want = np.isnan(got).any(axis=1), np.isnan(want).any(axis=1)
    # NaN (no valid face, or exactly cancelling normals) must agree, except where one
    # evaluation cancels exactly and the other leaves rounding noise
    differ = nan_got != nan_want
    assert (tol[differ] > 1e-3).all(), (what, np.flatnonzero(differ)[:5])
    both = ~nan_got & ~nan_want
    err = np.abs(got[both] - want[both]).max(axis=1)
    assert (err <= tol[both]).all(), (what, float(err.max()))


def _check(vertices, faces):
    prep = kn.prepare(vertices, faces)
    for w in kn.WEIGHTINGS:
        got = kn.vertex_normals(vertices, faces, w, prep=prep)
        ref, cond = _reference(prep.positions, prep.faces, prep.valid, w)
        _agree(got, ref, cond, w + " vs numpy")
        if w != "angle":     # libigl's angles (law of cosines) are inexact on slivers
            _agree(got, kn.vertex_normals_igl(vertices, faces, w, prep=prep), cond, w + " vs igl")
        ok = ~np.isnan(got).any(axis=1)
        assert np.allclose(np.linalg.norm(got[ok], axis=1), 1.0, atol=1e-14)


@pytest.mark.skipif(not SMALL_FILES, reason="shared mesh set not found")
@pytest.mark.parametrize("path", SMALL_FILES, ids=lambda p: p.name)
def test_kernel_equals_libigl_on_shared_files(path):
    from meshtool.io import read_mesh
    raw = read_mesh(path)
    _check(raw.vertices, raw.faces)


def test_kernel_equals_libigl_on_random_meshes_with_degenerate_faces():
    rng = np.random.default_rng(7)
    v = rng.normal(size=(300, 3))
    f = rng.integers(0, 300, size=(900, 3))
    f[:30, 2] = f[:30, 0]                  # repeated index: invalid, ignored
    v[3] = np.nan                          # faces on a NaN vertex: invalid
    v[10:13] = v[13]                       # zero area
    f[40] = (10, 11, 12)
    _check(v, f)
    # an isolated vertex and one touched only by invalid faces get NaN
    got = kn.vertex_normals(v, f, "angle")
    assert np.isnan(got[3]).all()


def _prepared_reference(v):
    out = kn.normalized_positions(v)
    finite = np.isfinite(v).all(axis=1)
    return np.where(finite[:, None], out, 0.0), finite


@pytest.mark.parametrize("case", ["plain", "translated", "huge", "tiny", "subnormal",
                                  "some nonfinite", "all nonfinite", "one vertex", "empty",
                                  "flat"])
@pytest.mark.parametrize("split", [False, True], ids=["one thread", "rows split"])
def test_prepared_positions_equal_the_numpy_reference(case, split, monkeypatch):
    """prepare()'s compiled bounding box gives the positions of normalized_positions (the
    numpy reference) with non-finite rows set to 0, value for value, and the same rows
    marked finite; also with the new rows filled on two kernel threads."""
    from meshtool.kernels import threads
    from meshtool.kernels import jit
    if split:
        monkeypatch.setattr(threads, "PARALLEL_ROWS", 1)
        monkeypatch.setattr(jit, "get_num_threads", lambda: 2)
    rng = np.random.default_rng(zlib.crc32(case.encode()))
    v = rng.normal(size=(5000, 3))
    if case == "translated":
        v = v + np.array([1e6, -3e7, 12.5])
    elif case == "huge":
        v = v * 1e300
    elif case == "tiny":
        v = v * 1e-300
    elif case == "subnormal":
        v = v * 1e-310
    elif case == "some nonfinite":
        v[rng.choice(len(v), 300, replace=False), rng.integers(0, 3, 300)] = np.nan
        v[7] = [np.inf, 0, 0]
        v[8] = [0, -np.inf, 1]
    elif case == "all nonfinite":
        v[:] = np.nan
        v[::2, 0] = np.inf
    elif case == "one vertex":
        v = v[:1]
    elif case == "empty":
        v = v[:0]
    elif case == "flat":
        v[:, 2] = 4.0
    got, finite = kn._prepared_positions(v)
    want, want_finite = _prepared_reference(v)
    assert got.dtype == np.float64 and got.shape == v.shape
    np.testing.assert_array_equal(finite, want_finite)
    np.testing.assert_array_equal(got, want)      # == (a signed zero may differ)
    assert np.isfinite(got).all()
