"""Per-face criteria of the paper, plain numpy reference (arrays in, arrays out).

Every function takes corner normals of shape (F, 3, 3) (``[face, corner, xyz]``) in float32 or
float64 and returns (F,) arrays in the same dtype. A face whose corner normals are not finite
or have zero length gets ``+inf`` in every criterion, so that any threshold forces
normalize = 1 (an undefined case is never allowed to skip).

The compiled hot path lives in :mod:`meshtool.kernels.criteria_fast`; these functions are the
reference the tests hold it to.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "edge_error", "face_eta", "face_eta_naive", "face_eta_linear", "face_eta_quadratic",
    "face_bound", "face_specular", "undefined_faces", "EDGES",
]

#: Corner pairs (a, b), (a, c), (b, c) of a face, in that order.
EDGES = ((0, 1), (0, 2), (1, 2))

# The paper's Chebyshev coefficients, per edge, rewritten in e = 1 - d (PAPER.md).
LINEAR_C0, LINEAR_C1 = -0.006, 0.291          # eta_lin  = 0.855 - 0.291 * sum(d)
QUAD_C1, QUAD_C2 = 0.243, 0.049               # eta_quad = 0.876 - 0.341 sum(d) + 0.049 sum(d^2)


def _as_corners(corner_normals):
    cn = np.asarray(corner_normals)
    if cn.ndim != 3 or cn.shape[1:] != (3, 3):
        raise ValueError(f"corner normals must have shape (F, 3, 3), got {cn.shape}")
    if cn.dtype not in (np.float32, np.float64):
        cn = cn.astype(np.float64)
    return cn


def undefined_faces(corner_normals) -> np.ndarray:
    """Faces whose criteria are undefined: a non-finite or zero-length corner normal.

    Returns
    -------
    (F,) bool
    """
    cn = _as_corners(corner_normals)
    finite = np.isfinite(cn).all(axis=(1, 2))
    with np.errstate(invalid="ignore"):
        zero = (np.abs(cn).max(axis=2) == 0).any(axis=1)
    return ~finite | zero


def _undefined_to_inf(value, corner_normals):
    bad = undefined_faces(corner_normals)
    if bad.any():
        value = value.copy()
        value[bad] = np.inf
    return value


def _pair_sq(cn, i, j, sign=-1.0):
    d = cn[:, i] + sign * cn[:, j]
    return np.einsum("fk,fk->f", d, d)


def edge_error(na, nb) -> np.ndarray:
    """Edge error e(Na, Nb) = 1 - sqrt((1 + Na.Nb) / 2), cancellation-free (PAPER.md weakness 2).

    Parameters
    ----------
    na, nb : (..., 3) float arrays of unit normals

    Returns
    -------
    (...,) float array
        ``(|Na - Nb|^2 / 4) / (1 + |Na + Nb| / 2)``; exact to rounding at every angle.
    """
    na = np.asarray(na)
    nb = np.asarray(nb)
    diff = na - nb
    summ = na + nb
    dsq = np.sum(diff * diff, axis=-1)
    ssum = np.sqrt(np.sum(summ * summ, axis=-1))
    one = np.asarray(1, dtype=dsq.dtype)
    return (dsq / 4) / (one + ssum / 2)


def face_eta(corner_normals) -> np.ndarray:
    """The paper's criterion, eq. (1): eta = e(Na,Nb) + e(Na,Nc) + e(Nb,Nc), without cancellation.

    Parameters
    ----------
    corner_normals : (F, 3, 3) float32 or float64

    Returns
    -------
    (F,) same dtype; +inf for undefined faces.
    """
    cn = _as_corners(corner_normals)
    with np.errstate(all="ignore"):
        eta = sum(edge_error(cn[:, i], cn[:, j]) for i, j in EDGES)
    return _undefined_to_inf(eta.astype(cn.dtype, copy=False), cn)


def face_eta_naive(corner_normals) -> np.ndarray:
    """Eq. (1) as printed, 1 - sqrt((1 + d) / 2) per edge: cancels for small angles (kept to show it).

    Returns
    -------
    (F,) same dtype; +inf for undefined faces.
    """
    cn = _as_corners(corner_normals)
    one = cn.dtype.type(1)
    half = cn.dtype.type(0.5)
    with np.errstate(all="ignore"):
        eta = sum(one - np.sqrt(np.maximum((one + np.einsum("fk,fk->f", cn[:, i], cn[:, j])) * half, 0))
                  for i, j in EDGES)
    return _undefined_to_inf(eta.astype(cn.dtype, copy=False), cn)


def _edge_e(cn):
    """Per-edge e = |Na - Nb|^2 / 2 (= 1 - Na.Nb for unit normals), shape (F, 3)."""
    return np.stack([_pair_sq(cn, i, j) for i, j in EDGES], axis=1) / 2


def face_eta_linear(corner_normals) -> np.ndarray:
    """Linear Chebyshev form, 0.855 - 0.291 * sum(d), evaluated as sum(-0.006 + 0.291 e).

    Negative (-0.018) on a flat face: the paper's weakness 1, exposed, not hidden.

    Returns
    -------
    (F,) same dtype; +inf for undefined faces.
    """
    cn = _as_corners(corner_normals)
    dt = cn.dtype.type
    with np.errstate(all="ignore"):
        e = _edge_e(cn)
        val = (dt(LINEAR_C0) + dt(LINEAR_C1) * e).sum(axis=1)
    return _undefined_to_inf(val.astype(cn.dtype, copy=False), cn)


def face_eta_quadratic(corner_normals) -> np.ndarray:
    """Quadratic Chebyshev form, 0.876 - 0.341 sum(d) + 0.049 sum(d^2), as sum(0.243 e + 0.049 e^2).

    Returns
    -------
    (F,) same dtype; +inf for undefined faces.
    """
    cn = _as_corners(corner_normals)
    dt = cn.dtype.type
    with np.errstate(all="ignore"):
        e = _edge_e(cn)
        val = (e * (dt(QUAD_C1) + dt(QUAD_C2) * e)).sum(axis=1)
    return _undefined_to_inf(val.astype(cn.dtype, copy=False), cn)


def _f_edge(dij, ui, uj):
    """max over w in [0, 1] of (1-w) w D + (1-w) ui + w uj (concave in w)."""
    with np.errstate(all="ignore"):
        w = (dij + uj - ui) / (2 * dij)
    w = np.where(dij > 0, np.clip(w, 0, 1), np.where(uj > ui, 1, 0)).astype(dij.dtype)
    return (1 - w) * w * dij + (1 - w) * ui + w * uj


def face_bound(corner_normals) -> np.ndarray:
    """Exact worst relative diffuse error of skipping normalization: max |1 - |N'|| over the face.

    Parameters
    ----------
    corner_normals : (F, 3, 3) float32 or float64
        Corner normals, unit or not.

    Returns
    -------
    (F,) same dtype
        ``max(1 - min|p|, max_i |N_i| - 1)`` with ``p`` over the triangle (Na, Nb, Nc); +inf for
        undefined faces; 1 when the triangle contains the origin (antiparallel normals).

    Notes
    -----
    PAPER.md weakness 3. ``1 - |p|^2`` is maximised over the barycentric simplex in the
    cancellation-free form ``sum_{i<j} l_i l_j |N_i - N_j|^2 + sum_i l_i (1 - |N_i|^2)`` (a
    concave quadratic): the interior stationary point when it lies inside, otherwise the best
    point of the three edges. The maximum over all candidates is taken, so equal or collinear
    normals (where the textbook closest-point routine divides by zero) are safe.
    """
    cn = _as_corners(corner_normals)
    dt = cn.dtype
    with np.errstate(all="ignore"):
        D = np.stack([_pair_sq(cn, i, j) for i, j in EDGES], axis=1)  # ab, ac, bc
        nsq = np.einsum("fck,fck->fc", cn, cn)
        u = (1 - nsq).astype(dt)
        dab, dac, dbc = D[:, 0], D[:, 1], D[:, 2]
        ua, ub, uc = u[:, 0], u[:, 1], u[:, 2]
        cands = [_f_edge(dab, ua, ub), _f_edge(dac, ua, uc), _f_edge(dbc, ub, uc)]
        # interior: p = A + s (B - A) + t (C - A); normal equations in D and u only
        g11, g22 = dab, dac
        g12 = (dab + dac - dbc) / 2
        r1 = (ua - ub - dab) / 2          # A . (B - A)
        r2 = (ua - uc - dac) / 2          # A . (C - A)
        det = g11 * g22 - g12 * g12
        s = (-r1 * g22 + r2 * g12) / det
        t = (-r2 * g11 + r1 * g12) / det
        la = 1 - s - t
        inside = (det > 0) & (s >= 0) & (t >= 0) & (la >= 0) & np.isfinite(s) & np.isfinite(t)
        f_in = la * s * dab + la * t * dac + s * t * dbc + la * ua + s * ub + t * uc
        cands.append(np.where(inside, f_in, -np.inf).astype(dt))
        f = np.max(np.stack(cands, axis=1), axis=1)       # 1 - min |p|^2
        f = np.minimum(f, 1)
        pmin = np.sqrt(np.maximum(1 - f, 0))
        under = f / (1 + pmin)                             # 1 - min |p|, no cancellation
        over = np.sqrt(nsq).max(axis=1) - 1
        bound = np.maximum(under, over).astype(dt, copy=False)
    return _undefined_to_inf(bound, cn)


def face_specular(bound, shininess) -> np.ndarray:
    """Worst relative specular error for Blinn-Phong exponent n: 1 - (1 - bound)^n.

    Parameters
    ----------
    bound : (F,) float array from :func:`face_bound`
    shininess : float or (F,) float array, n >= 0

    Returns
    -------
    (F,) same dtype as ``bound``; computed as ``-expm1(n * log1p(-bound))`` (no cancellation at
    small bounds); 1 where bound >= 1; +inf stays +inf.
    """
    b = np.asarray(bound)
    n = np.asarray(shininess, dtype=b.dtype)
    with np.errstate(all="ignore"):
        val = -np.expm1(n * np.log1p(-np.minimum(b, 1)))
        val = np.where(b >= 1, 1, val)
        val = np.where(np.isinf(b) | np.isnan(b), np.inf, val)
    return val.astype(b.dtype, copy=False)
