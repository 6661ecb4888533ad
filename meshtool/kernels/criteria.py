"""Per-face criteria of the paper, plain numpy reference (arrays in, arrays out).

Every function takes corner normals of shape (F, 3, 3) (``[face, corner, xyz]``) in float32 or
float64 and returns (F,) arrays in the same dtype. A face with an undefined corner normal
(a NaN or infinite component, zero length, or a length outside ``[2**-60, 2**60]``, where the
squares would underflow or overflow) gets ``+inf`` in every criterion, so that any threshold
forces normalize = 1 (an undefined case is never allowed to skip, and no criterion is NaN).

The compiled hot path lives in :mod:`meshtool.kernels.criteria_fast`; these functions are the
reference the tests hold it to.
"""

from __future__ import annotations

import numpy as np

from ..errors import BadParameterError

__all__ = [
    "edge_error", "face_eta", "face_eta_naive", "face_eta_linear", "face_eta_quadratic",
    "face_bound", "face_excess", "face_method_error", "face_specular", "undefined_faces",
    "face_outputs", "EDGES",
]

#: Corner pairs (a, b), (a, c), (b, c) of a face, in that order.
EDGES = ((0, 1), (0, 2), (1, 2))

# The paper's Chebyshev coefficients, per edge, rewritten in e = 1 - d (PAPER.md).
LINEAR_C0, LINEAR_C1 = -0.006, 0.291          # eta_lin  = 0.855 - 0.291 * sum(d)
QUAD_C1, QUAD_C2 = 0.243, 0.049               # eta_quad = 0.876 - 0.341 sum(d) + 0.049 sum(d^2)


def _as_corners(corner_normals):
    cn = np.asarray(corner_normals)
    if cn.ndim != 3 or cn.shape[1:] != (3, 3):
        raise BadParameterError(f"corner normals must have shape (F, 3, 3), got {cn.shape}")
    if cn.dtype not in (np.float32, np.float64):
        cn = cn.astype(np.float64)
    return cn


#: Squared corner-normal lengths (float64) outside this range make a face undefined.
NSQ_MIN, NSQ_MAX = 2.0 ** -120, 2.0 ** 120


def undefined_faces(corner_normals) -> np.ndarray:
    """Faces whose criteria are undefined: a corner normal that is NaN, infinite, zero, or
    of a length outside ``[2**-60, 2**60]`` (``|N|^2`` taken in float64).

    Returns
    -------
    (F,) bool
    """
    cn = _as_corners(corner_normals)
    with np.errstate(all="ignore"):
        nsq = _corner_sq64(cn)
        ok = (nsq >= NSQ_MIN) & (nsq <= NSQ_MAX)       # False for NaN
    return ~ok.all(axis=1)


def _undefined_to_inf(value, corner_normals):
    bad = undefined_faces(corner_normals)
    if bad.any():
        value = value.copy()
        value[bad] = np.inf
    return value


def _pick(keep, a, b):
    """``a`` where ``keep`` else ``b``: the compiled kernels' ``a if keep else b``, which
    fixes the sign of an equal zero (``np.maximum(0.0, -0.0)`` does not say which it gives;
    the numpy stand-in of a cold kernel must give the same bits, docs/numerics.md)."""
    return np.where(keep, a, b)


def _sq3(d):
    """Squared length of (..., 3) vectors as ``(x*x + y*y) + z*z`` (the compiled kernels' order)."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return (x * x + y * y) + z * z


def _pair_sq(cn, i, j, sign=-1.0):
    d = cn[:, i] - cn[:, j] if sign < 0 else cn[:, i] + cn[:, j]
    return _sq3(d)


def _corner_sq64(cn):
    """(F, 3) float64 squared lengths of the corner normals.

    Products of float32 numbers are exact in float64, so ``1 - |N|^2`` computed from these is
    correctly rounded for float32 inputs (in float32 it would carry an absolute error of about
    6e-8, larger than the bound of a face at angles under 1e-3 rad).
    """
    return _sq3(cn.astype(np.float64, copy=False))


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
    dsq = _sq3(na - nb)
    ssum = np.sqrt(_sq3(na + nb))
    return (dsq * 0.25) / (1 + ssum * 0.5)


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
        e01, e02, e12 = (edge_error(cn[:, i], cn[:, j]) for i, j in EDGES)
        eta = (e01 + e02) + e12
    return _undefined_to_inf(eta.astype(cn.dtype, copy=False), cn)


def face_eta_naive(corner_normals) -> np.ndarray:
    """Eq. (1) as printed, 1 - sqrt((1 + d) / 2) per edge: cancels for small angles (kept to show it).

    Returns
    -------
    (F,) same dtype; +inf for undefined faces.
    """
    cn = _as_corners(corner_normals)
    with np.errstate(all="ignore"):
        h = ((1 + _dot3(cn[:, i], cn[:, j])) * 0.5 for i, j in EDGES)
        e01, e02, e12 = (1 - np.sqrt(_pick(x > 0, x, 0)) for x in h)
        eta = (e01 + e02) + e12
    return _undefined_to_inf(eta.astype(cn.dtype, copy=False), cn)


def _dot3(a, b):
    return (a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]) + a[..., 2] * b[..., 2]


def _edge_e(cn):
    """Per-edge e = |Na - Nb|^2 / 2 (= 1 - Na.Nb for unit normals), shape (F, 3)."""
    return np.stack([_pair_sq(cn, i, j) for i, j in EDGES], axis=1) * 0.5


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
        t = dt(LINEAR_C0) + dt(LINEAR_C1) * e
        val = (t[:, 0] + t[:, 1]) + t[:, 2]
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
        t = e * (dt(QUAD_C1) + dt(QUAD_C2) * e)
        val = (t[:, 0] + t[:, 1]) + t[:, 2]
    return _undefined_to_inf(val.astype(cn.dtype, copy=False), cn)


def _f_edge(dij, ui, uj):
    """max over w in [0, 1] of (1-w) w D + (1-w) ui + w uj (concave in w): (value, w), (F,)."""
    with np.errstate(all="ignore"):
        w = ((dij + uj) - ui) / (2 * dij)
    w = _pick(w > 0, w, 0)
    w = _pick(w < 1, w, 1)
    w = np.where(dij > 0, w, np.where(uj > ui, 1, 0)).astype(dij.dtype)
    return ((1 - w) * w) * dij + (1 - w) * ui + w * uj, w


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
    PAPER.md weakness 3. ``f = 1 - |p|^2`` is maximised over the barycentric simplex in the
    cancellation-free form ``sum_{i<j} l_i l_j |N_i - N_j|^2 + sum_i l_i u_i`` with
    ``u_i = 1 - |N_i|^2`` (a concave quadratic): the interior stationary point when it lies
    inside, and the best point of each of the three edges. The maximum over all candidates is
    taken, so equal or collinear normals (where the textbook closest-point routine divides by
    zero) are safe: every candidate is a point of the simplex, none can overestimate.
    Then ``1 - min|p| = f / (1 + sqrt(1 - f))`` while ``|p|^2 > 1/4``; closer to the origin
    (``sqrt(1 - f)`` would lose half the digits) ``|p|`` is taken directly from the closest
    point's barycentric coordinates. ``|N_i|^2`` is accumulated in float64 (exact for float32
    inputs) and ``u_i`` rounded once to the input dtype; the rest runs in the input dtype, in
    the operation order of :mod:`meshtool.kernels.criteria_fast`.
    """
    cn = _as_corners(corner_normals)
    dt = cn.dtype
    with np.errstate(all="ignore"):
        dab, dac, dbc = (_pair_sq(cn, i, j) for i, j in EDGES)
        nsq = _corner_sq64(cn)                              # (F, 3) float64
        u = (1 - nsq).astype(dt)
        ua, ub, uc = u[:, 0], u[:, 1], u[:, 2]
        zero = np.zeros_like(dab)
        f, w = _f_edge(dab, ua, ub)
        la, lb, lc = 1 - w, w, zero
        for fe, we, pair in (_f_edge(dac, ua, uc) + ("ac",), _f_edge(dbc, ub, uc) + ("bc",)):
            better = fe > f
            f = np.where(better, fe, f)
            if pair == "ac":
                la, lb, lc = (np.where(better, 1 - we, la), np.where(better, zero, lb),
                              np.where(better, we, lc))
            else:
                la, lb, lc = (np.where(better, zero, la), np.where(better, 1 - we, lb),
                              np.where(better, we, lc))
        # interior: p = X + s (Y - X) + t (Z - X), X the corner opposite the longest edge
        # (so E1 = Y - X, E2 = Z - X are the two shortest edges and their cross product,
        # taken directly, does not cancel); normal equations in D, u and E1 . E2
        d3 = np.stack([dab, dac, dbc], axis=1)
        m = np.argmax(d3, axis=1)
        order = np.array([[2, 0, 1], [1, 0, 2], [0, 1, 2]])[m]           # X, Y, Z per face
        dsel = np.array([[1, 2, 0], [0, 2, 1], [0, 1, 2]])[m]            # DXY, DXZ, DYZ
        rows = np.arange(len(cn))
        X, Y, Z = (cn[rows, order[:, k]] for k in range(3))
        uX, uY, uZ = (u[rows, order[:, k]] for k in range(3))
        dxy, dxz, dyz = (d3[rows, dsel[:, k]] for k in range(3))
        e1, e2 = Y - X, Z - X
        g12 = (e1[:, 0] * e2[:, 0] + e1[:, 1] * e2[:, 1]) + e1[:, 2] * e2[:, 2]
        cx = e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]
        cy = e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2]
        cz = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        det = (cx * cx + cy * cy) + cz * cz                 # = dxy dxz - g12^2
        r1 = ((uX - uY) - dxy) * 0.5                        # X . (Y - X)
        r2 = ((uX - uZ) - dxz) * 0.5                        # X . (Z - X)
        inv = 1 / det
        s = (-r1 * dxz + r2 * g12) * inv
        t = (-r2 * dxy + r1 * g12) * inv
        l0 = (1 - s) - t
        inside = (det > 0) & (s >= 0) & (t >= 0) & (l0 >= 0) & np.isfinite(s) & np.isfinite(t)
        f_in = ((((l0 * s) * dxy + (l0 * t) * dxz) + (s * t) * dyz)
                + l0 * uX) + s * uY + t * uZ
        better = inside & (f_in > f)
        f = np.where(better, f_in, f)                       # f = 1 - min |p|^2
        lam = np.stack([la, lb, lc], axis=1)
        lam_in = np.empty_like(lam)
        lam_in[rows, order[:, 0]] = l0
        lam_in[rows, order[:, 1]] = s
        lam_in[rows, order[:, 2]] = t
        lam = np.where(better[:, None], lam_in, lam)
        la, lb, lc = lam[:, 0], lam[:, 1], lam[:, 2]
        f = _pick(f > 1, 1, f)
        q = 1 - f
        pmin = np.sqrt(_pick(q > 0, q, 0))
        under = f / (1 + pmin)                              # 1 - min |p|, no cancellation
        near = f > 0.75                                     # |p| < 1/2: take p directly
        if near.any():
            p = (la[:, None] * cn[:, 0] + lb[:, None] * cn[:, 1]) + lc[:, None] * cn[:, 2]
            under = np.where(near, 1 - np.sqrt(_sq3(p)), under)
        over = _excess(u)                                   # max |N_i| - 1
        bound = _pick(under >= over, under, over).astype(dt, copy=False)
    return _undefined_to_inf(bound, cn)


def _excess(u):
    """``max_i |N_i| - 1`` from the (F, 3) ``u_i = 1 - |N_i|^2`` (in the compute dtype), as
    ``-u / (1 + sqrt(1 - u))`` of the smallest ``u`` (no cancellation near 1)."""
    m = _pick(u[:, 0] <= u[:, 1], u[:, 0], u[:, 1])
    m = _pick(m <= u[:, 2], m, u[:, 2])
    return (-m) / (1 + np.sqrt(1 - m))


def face_excess(corner_normals) -> np.ndarray:
    """How far an interpolated normal can exceed unit length: ``max_i |N_i| - 1`` per face.

    ``|N'|`` is convex in the barycentric coordinates, so its maximum over the triangle is at
    a corner. Negative when every corner normal is shorter than 1; about the float32 rounding
    of a unit normal (6e-8) for stored float32 normals.

    Parameters
    ----------
    corner_normals : (F, 3, 3) float32 or float64

    Returns
    -------
    (F,) same dtype; +inf for undefined faces.
    """
    cn = _as_corners(corner_normals)
    with np.errstate(all="ignore"):
        out = _excess((1 - _corner_sq64(cn)).astype(cn.dtype))
    return _undefined_to_inf(out, cn)


def face_method_error(corner_normals, method: str) -> np.ndarray:
    """Worst relative length error of a normalization method over each face.

    The error functions of :mod:`meshtool.kernels.tiers` (proofs: docs/numerics.md) of the
    face's bound ``b`` and excess ``x``, evaluated in the input dtype in the compiled kernel's
    operation order: ``none`` the bound, ``newton`` ``max(b^2 (3 - b) / 2, x^2 (3 + x) / 2)``,
    ``taylor`` ``max(b^3 (20 - 15 b + 3 b^2) / 8, x^3 (20 + 15 x + 3 x^2) / 8)``, ``exact`` 0,
    with ``b`` clipped to [0, 1] and ``x`` to [0, b].

    Parameters
    ----------
    corner_normals : (F, 3, 3) float32 or float64
    method : {"none", "newton", "taylor", "exact"}

    Returns
    -------
    (F,) same dtype; +inf for undefined faces.
    """
    cn = _as_corners(corner_normals)
    dt = cn.dtype.type
    bound = face_bound(cn)
    if method == "none":
        return bound
    if method == "exact":
        return np.where(np.isfinite(bound), dt(0), dt(np.inf))
    if method not in ("newton", "taylor"):
        raise BadParameterError(f"unknown normalization method {method!r}")
    with np.errstate(all="ignore"):
        bp = _pick(bound > 0, bound, dt(0))
        b = _pick(bp < 1, bp, dt(1))
        x = face_excess(cn)
        x = _pick(x > 0, x, dt(0))
        x = _pick(x < bp, x, bp)
        if method == "newton":
            lo = ((b * b) * (dt(3) - b)) * dt(0.5)
            hi = ((x * x) * (dt(3) + x)) * dt(0.5)
        else:
            lo = ((b * b) * b) * (((dt(20) - dt(15) * b) + dt(3) * (b * b)) * dt(0.125))
            hi = ((x * x) * x) * (((dt(20) + dt(15) * x) + dt(3) * (x * x)) * dt(0.125))
        err = _pick(lo >= hi, lo, hi)
    return _undefined_to_inf(err.astype(cn.dtype, copy=False), cn)


def face_outputs(corner_normals, want) -> dict:
    """The numpy reference of the fused pass (:func:`meshtool.kernels.criteria_fast.fused`):
    name -> (F,) array for each name of ``want`` (``eta`` ... ``excess``, ``error_newton``,
    ``error_taylor``), in the dtype of ``corner_normals``."""
    cn = _as_corners(corner_normals)
    return {name: (face_method_error(cn, name[6:]) if name.startswith("error_")
                   else globals()["face_" + name](cn)) for name in dict.fromkeys(want)}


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

    Notes
    -----
    PAPER.md, specular error: skipping normalization scales ``(H . N)^n`` by ``|N'|^n``. This
    is the worst case for interpolated normals shorter than 1 (unit corner normals, which is
    what :class:`~meshtool.mesh.Mesh` holds). Where ``bound`` comes from a corner normal
    longer than 1 the specular error would be ``(1 + bound)^n - 1``, which is larger.
    """
    b = np.asarray(bound)
    n = np.asarray(shininess, dtype=b.dtype)
    with np.errstate(all="ignore"):
        val = -np.expm1(n * np.log1p(-np.minimum(b, 1)))
        val = np.where(b >= 1, 1, val)
        val = np.where(np.isinf(b) | np.isnan(b), np.inf, val)
    return val.astype(b.dtype, copy=False)
