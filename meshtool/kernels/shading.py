"""Per-fragment normalization methods, plain numpy reference (arrays in, arrays out).

Every method takes interpolated normals ``N`` of shape (..., 3) in float32 or float64 and
returns (..., 3) in the same dtype, evaluated in that dtype (constants are rounded to it
once), with the same operation order as the compiled renderer
(:mod:`meshtool.render.shade`), so the two agree bit for bit.

=========  ==========================================  =============================
method     formula                                     relative length error, x = N.N
=========  ==========================================  =============================
exact      N / sqrt(N.N)                               0
rsqrt      N * (1 / sqrt(N.N))                         0 (one rounding more)
taylor     N (1 - (x-1)/2 + 3/8 (x-1)^2)  (Lyon 1993)   sqrt(x)(1 - d/2 + 3d^2/8) - 1, O(d^3)
newton     N (3 - x) / 2  (one Newton step from 1)     sqrt(x)(3 - x)/2 - 1, O(d^2)
none       N                                           sqrt(x) - 1
slerp      iterated spherical interpolation of the     0 (unit by construction)
           unit corner normals (see :func:`slerp3`)
=========  ==========================================  =============================

(d = x - 1.) Two more names select a method per face, for the renderer: ``adaptive`` (exact
where the face's normalize flag is 1, none elsewhere) and ``tiered`` (each face's class,
one of the scale methods, issue 16: :mod:`meshtool.kernels.tiers` picks it).
The paper prints the Newton step with "/3"; that is a misprint (PAPER.md).
"""

from __future__ import annotations

import numpy as np

__all__ = ["METHODS", "SCALE_METHODS", "normalize", "method_scale", "analytic_length_error",
           "slerp3", "interpolate"]

#: Every per-fragment method the renderer and the benchmark know, in a fixed order
#: (the index is the method code of the compiled kernels). ``adaptive`` is exact on faces with
#: normalize = 1 and none elsewhere; ``tiered`` shades each face with its class's method.
METHODS = ("exact", "rsqrt", "taylor", "newton", "slerp", "none", "adaptive", "tiered")

#: Methods that scale the interpolated normal by a scalar s(N.N) (direction unchanged).
SCALE_METHODS = ("exact", "rsqrt", "taylor", "newton", "none")


def _dtype(n):
    n = np.asarray(n)
    if n.dtype not in (np.float32, np.float64):
        n = n.astype(np.float64)
    return n


def method_scale(x, method: str):
    """Scalar factor s(x) a scale method multiplies N by, x = N.N (dtype of x).

    Parameters
    ----------
    x : (...,) float32 or float64
        Squared lengths of the interpolated normals.
    method : {"exact", "rsqrt", "taylor", "newton", "none"}

    Returns
    -------
    (...,) array of the dtype of ``x``. For ``exact`` this is ``1 / sqrt(x)`` (the exact
    method divides instead; see :func:`normalize`).
    """
    x = _dtype(x)
    t = x.dtype.type
    if method in ("exact", "rsqrt"):
        with np.errstate(divide="ignore"):
            return t(1) / np.sqrt(x)
    if method == "taylor":
        d = x - t(1)
        return t(1) - d * t(0.5) + t(0.375) * (d * d)
    if method == "newton":
        return (t(3) - x) * t(0.5)
    if method == "none":
        return np.ones_like(x)
    raise ValueError(f"not a scale method: {method!r}")


def normalize(n, method: str):
    """Apply a scale method to interpolated normals.

    Parameters
    ----------
    n : (..., 3) float32 or float64
        Interpolated (not unit) normals.
    method : {"exact", "rsqrt", "taylor", "newton", "none"}

    Returns
    -------
    (..., 3) array of the input dtype.

    Notes
    -----
    ``exact`` divides each component by ``sqrt(N.N)`` (three divisions, as a shader that
    calls ``normalize`` without rsqrt); ``rsqrt`` multiplies by one reciprocal. A zero
    normal stays zero for ``exact`` (division guarded) as in the renderer.
    """
    n = _dtype(n)
    x = np.einsum("...k,...k->...", n, n)
    if method == "exact":
        s = np.sqrt(x)
        s = np.where(s > 0, s, n.dtype.type(1))
        return n / s[..., None]
    return n * method_scale(x, method)[..., None]


def analytic_length_error(x, method: str):
    """Exact (float64) relative length error |s(x)| sqrt(x) - 1 of a scale method.

    Parameters
    ----------
    x : (...,) float
        N.N of the interpolated normal (computed in float64).
    method : str

    Returns
    -------
    (...,) float64; the relative diffuse intensity error of the method is this value, and
    the relative specular error with shininess n is ``(1 + e)^n - 1``.
    """
    x = np.asarray(x, dtype=np.float64)
    r = np.sqrt(x)
    if method in ("exact", "rsqrt", "slerp"):
        return np.zeros_like(x)
    if method == "taylor":
        d = x - 1.0
        return r * (1.0 - d / 2 + 0.375 * d * d) - 1.0
    if method == "newton":
        return r * (3.0 - x) / 2 - 1.0
    if method == "none":
        return r - 1.0
    raise ValueError(f"unknown method: {method!r}")


def interpolate(corner_normals, bary):
    """Interpolated normals l0 N0 + l1 N1 + l2 N2 (operation order of the renderer).

    Parameters
    ----------
    corner_normals : (n, 3, 3) float
        Corner normals per fragment ``[fragment, corner, xyz]``.
    bary : (n, 3) float
        Perspective-correct barycentric weights per fragment.

    Returns
    -------
    (n, 3) array of the dtype of ``corner_normals``.
    """
    c = _dtype(corner_normals)
    b = np.asarray(bary, dtype=c.dtype)
    return b[:, 0:1] * c[:, 0] + b[:, 1:2] * c[:, 1] + b[:, 2:3] * c[:, 2]


def _slerp(a, b, t):
    tt = a.dtype.type
    dm = a - b
    dp = a + b
    lm = np.sqrt(np.einsum("...k,...k->...", dm, dm))
    lp = np.sqrt(np.einsum("...k,...k->...", dp, dp))
    theta = tt(2) * np.arctan2(lm, lp)
    s = np.sin(theta)
    small = s < tt(1e-6)
    with np.errstate(divide="ignore", invalid="ignore"):
        wa = np.where(small, tt(1) - t, np.sin((tt(1) - t) * theta) / s)
        wb = np.where(small, t, np.sin(t * theta) / s)
    return wa[..., None] * a + wb[..., None] * b


def slerp3(corner_normals, bary):
    """Spherical barycentric interpolation of unit corner normals by iterated slerp.

    Parameters
    ----------
    corner_normals : (n, 3, 3) float, unit corner normals
    bary : (n, 3) float, barycentric weights summing to 1

    Returns
    -------
    (n, 3) unit normals (dtype of ``corner_normals``).

    Notes
    -----
    ``A = slerp(N0, N1, l1 / (l0 + l1))``, then ``slerp(A, N2, l2)``, with
    ``slerp(a, b, t) = (sin((1-t) th) a + sin(t th) b) / sin(th)`` and the angle computed
    without cancellation as ``th = 2 atan2(|a - b|, |a + b|)``. Where ``sin(th) < 1e-6`` the
    weights fall back to ``1 - t, t`` (length error below th^2 / 8 < 1e-12). Where
    ``l0 + l1 = 0`` the result is N2. Not symmetric in the corner order (Farin & Hansford's
    formulation is an alternative); the result is unit length up to rounding, so the method
    has no length error, but its direction differs from the normalized linear interpolant
    by O(th^2).
    """
    c = _dtype(corner_normals)
    tt = c.dtype.type
    b = np.asarray(bary, dtype=c.dtype)
    s01 = b[:, 0] + b[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = np.where(s01 > 0, b[:, 1] / s01, tt(0))
    a = _slerp(c[:, 0], c[:, 1], t1)
    out = _slerp(a, c[:, 2], b[:, 2])
    out[s01 <= 0] = c[s01 <= 0, 2]
    return out
