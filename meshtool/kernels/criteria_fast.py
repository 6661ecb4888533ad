"""Compiled (numba) per-face criteria, the hot path of :func:`meshtool.face_criteria`.

Same contract and same results as the numpy reference :mod:`meshtool.kernels.criteria`:
corner normals (F, 3, 3) float32 or float64 in, (F,) arrays of the same dtype out, ``+inf`` for
undefined faces (a non-finite or zero-length corner normal). Every kernel does the reference's
operations in the same order and in the input dtype (constants are passed in that dtype, so
float32 stays float32), so the two agree to an ulp or two. Kernels are ``njit(cache=True,
parallel=True)`` and loop with ``prange`` over faces; they compile once per dtype on first use
(cached on disk afterwards).

numba is imported only here; :mod:`meshtool.criteria` imports this module lazily.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .criteria import LINEAR_C0, LINEAR_C1, NSQ_MAX, NSQ_MIN, QUAD_C1, QUAD_C2, _as_corners

_NSQ_MIN = NSQ_MIN
_NSQ_MAX = NSQ_MAX

__all__ = [
    "face_eta", "face_eta_naive", "face_eta_linear", "face_eta_quadratic", "face_bound",
    "face_all", "face_read_ceiling",
]

# indices into the constant vector passed to every kernel (in the dtype of the input)
_K = (0.25, 0.5, 1.0, 2.0, LINEAR_C0, LINEAR_C1, QUAD_C1, QUAD_C2, 0.0, np.inf, 0.75)


def _consts(dtype):
    return np.array(_K, dtype=dtype)


@njit(cache=True, inline="always")
def _nsq64(cn, i, c):
    x = np.float64(cn[i, c, 0])
    y = np.float64(cn[i, c, 1])
    z = np.float64(cn[i, c, 2])
    return (x * x + y * y) + z * z


@njit(cache=True, inline="always")
def _defined(cn, i):
    for c in range(3):
        nsq = _nsq64(cn, i, c)
        if not (nsq >= _NSQ_MIN and nsq <= _NSQ_MAX):     # False for NaN
            return False
    return True


@njit(cache=True, inline="always")
def _sq_diff(cn, i, a, b):
    dx = cn[i, a, 0] - cn[i, b, 0]
    dy = cn[i, a, 1] - cn[i, b, 1]
    dz = cn[i, a, 2] - cn[i, b, 2]
    return (dx * dx + dy * dy) + dz * dz


@njit(cache=True, inline="always")
def _sq_sum(cn, i, a, b):
    dx = cn[i, a, 0] + cn[i, b, 0]
    dy = cn[i, a, 1] + cn[i, b, 1]
    dz = cn[i, a, 2] + cn[i, b, 2]
    return (dx * dx + dy * dy) + dz * dz


@njit(cache=True, inline="always")
def _dot(cn, i, a, b):
    return (cn[i, a, 0] * cn[i, b, 0] + cn[i, a, 1] * cn[i, b, 1]) + cn[i, a, 2] * cn[i, b, 2]


@njit(cache=True, inline="always")
def _edge(cn, i, a, b, k):
    # (|Na - Nb|^2 / 4) / (1 + |Na + Nb| / 2)
    return (_sq_diff(cn, i, a, b) * k[0]) / (k[2] + np.sqrt(_sq_sum(cn, i, a, b)) * k[1])


@njit(cache=True, inline="always")
def _eta1(cn, i, k):
    return (_edge(cn, i, 0, 1, k) + _edge(cn, i, 0, 2, k)) + _edge(cn, i, 1, 2, k)


@njit(cache=True, inline="always")
def _naive_edge(cn, i, a, b, k):
    h = (k[2] + _dot(cn, i, a, b)) * k[1]
    if h < k[8]:
        h = k[8]
    return k[2] - np.sqrt(h)


@njit(cache=True, inline="always")
def _lin_edge(cn, i, a, b, k):
    e = _sq_diff(cn, i, a, b) * k[1]
    return k[4] + k[5] * e


@njit(cache=True, inline="always")
def _quad_edge(cn, i, a, b, k):
    e = _sq_diff(cn, i, a, b) * k[1]
    return e * (k[6] + k[7] * e)


@njit(cache=True, inline="always")
def _f_edge(d, ui, uj, k):
    one = k[2]
    zero = k[8]
    if d > zero:
        w = ((d + uj) - ui) / (k[3] * d)
        if w < zero:
            w = zero
        elif w > one:
            w = one
    elif uj > ui:
        w = one
    else:
        w = zero
    return ((one - w) * w) * d + (one - w) * ui + w * uj, w


@njit(cache=True, inline="always")
def _bound1(cn, i, k, out):
    """Bound of face i; ``out[i]`` is used to round float64 values to the input dtype."""
    one = k[2]
    zero = k[8]
    half = k[1]
    dab = _sq_diff(cn, i, 0, 1)
    dac = _sq_diff(cn, i, 0, 2)
    dbc = _sq_diff(cn, i, 1, 2)
    # |N|^2 in float64 (exact products for float32 input), u = 1 - |N|^2 rounded once
    na = _nsq64(cn, i, 0)
    nb = _nsq64(cn, i, 1)
    nc = _nsq64(cn, i, 2)
    out[i] = 1.0 - na
    ua = out[i]
    out[i] = 1.0 - nb
    ub = out[i]
    out[i] = 1.0 - nc
    uc = out[i]
    over64 = (na - 1.0) / (1.0 + np.sqrt(na))
    o = (nb - 1.0) / (1.0 + np.sqrt(nb))
    if o > over64:
        over64 = o
    o = (nc - 1.0) / (1.0 + np.sqrt(nc))
    if o > over64:
        over64 = o
    out[i] = over64
    over = out[i]
    f, w = _f_edge(dab, ua, ub, k)
    la = one - w
    lb = w
    lc = zero
    f2, w = _f_edge(dac, ua, uc, k)
    if f2 > f:
        f = f2
        la = one - w
        lb = zero
        lc = w
    f3, w = _f_edge(dbc, ub, uc, k)
    if f3 > f:
        f = f3
        la = zero
        lb = one - w
        lc = w
    # interior, in the frame of the corner X opposite the longest edge (see the reference)
    if dab >= dac and dab >= dbc:
        xi, yi, zi = 2, 0, 1
        dxy, dxz, dyz = dac, dbc, dab
        uX, uY, uZ = uc, ua, ub
    elif dac >= dbc:
        xi, yi, zi = 1, 0, 2
        dxy, dxz, dyz = dab, dbc, dac
        uX, uY, uZ = ub, ua, uc
    else:
        xi, yi, zi = 0, 1, 2
        dxy, dxz, dyz = dab, dac, dbc
        uX, uY, uZ = ua, ub, uc
    e1x = cn[i, yi, 0] - cn[i, xi, 0]
    e1y = cn[i, yi, 1] - cn[i, xi, 1]
    e1z = cn[i, yi, 2] - cn[i, xi, 2]
    e2x = cn[i, zi, 0] - cn[i, xi, 0]
    e2y = cn[i, zi, 1] - cn[i, xi, 1]
    e2z = cn[i, zi, 2] - cn[i, xi, 2]
    g12 = (e1x * e2x + e1y * e2y) + e1z * e2z
    cx = e1y * e2z - e1z * e2y
    cy = e1z * e2x - e1x * e2z
    cz = e1x * e2y - e1y * e2x
    det = (cx * cx + cy * cy) + cz * cz
    r1 = ((uX - uY) - dxy) * half
    r2 = ((uX - uZ) - dxz) * half
    if det > zero:
        s = (-r1 * dxz + r2 * g12) / det
        t = (-r2 * dxy + r1 * g12) / det
        l0 = (one - s) - t
        if (s >= zero and t >= zero and l0 >= zero and np.isfinite(s) and np.isfinite(t)):
            f_in = ((((l0 * s) * dxy + (l0 * t) * dxz) + (s * t) * dyz)
                    + l0 * uX) + s * uY + t * uZ
            if f_in > f:
                f = f_in
                if xi == 0:
                    la, lb, lc = l0, s, t
                elif xi == 1:
                    la, lb, lc = s, l0, t
                else:
                    la, lb, lc = s, t, l0
    if f > one:
        f = one
    if f > k[10]:
        # |p| < 1/2: the closest point directly (sqrt(1 - f) would lose half the digits)
        px = (la * cn[i, 0, 0] + lb * cn[i, 1, 0]) + lc * cn[i, 2, 0]
        py = (la * cn[i, 0, 1] + lb * cn[i, 1, 1]) + lc * cn[i, 2, 1]
        pz = (la * cn[i, 0, 2] + lb * cn[i, 1, 2]) + lc * cn[i, 2, 2]
        under = one - np.sqrt((px * px + py * py) + pz * pz)
    else:
        q = one - f
        if q < zero:
            q = zero
        under = f / (one + np.sqrt(q))
    return under if under > over else over


@njit(cache=True, parallel=True)
def _eta_kernel(cn, out, k):
    for i in prange(cn.shape[0]):
        out[i] = _eta1(cn, i, k) if _defined(cn, i) else k[9]


@njit(cache=True, parallel=True)
def _naive_kernel(cn, out, k):
    for i in prange(cn.shape[0]):
        if _defined(cn, i):
            out[i] = ((_naive_edge(cn, i, 0, 1, k) + _naive_edge(cn, i, 0, 2, k))
                      + _naive_edge(cn, i, 1, 2, k))
        else:
            out[i] = k[9]


@njit(cache=True, parallel=True)
def _linear_kernel(cn, out, k):
    for i in prange(cn.shape[0]):
        if _defined(cn, i):
            out[i] = (_lin_edge(cn, i, 0, 1, k) + _lin_edge(cn, i, 0, 2, k)) + _lin_edge(cn, i, 1, 2, k)
        else:
            out[i] = k[9]


@njit(cache=True, parallel=True)
def _quadratic_kernel(cn, out, k):
    for i in prange(cn.shape[0]):
        if _defined(cn, i):
            out[i] = ((_quad_edge(cn, i, 0, 1, k) + _quad_edge(cn, i, 0, 2, k))
                      + _quad_edge(cn, i, 1, 2, k))
        else:
            out[i] = k[9]


@njit(cache=True, parallel=True)
def _bound_kernel(cn, out, k):
    for i in prange(cn.shape[0]):
        if _defined(cn, i):
            out[i] = _bound1(cn, i, k, out)
        else:
            out[i] = k[9]


@njit(cache=True, parallel=True)
def _all_kernel(cn, eta, naive, lin, quad, bound, k):
    for i in prange(cn.shape[0]):
        if _defined(cn, i):
            eta[i] = _eta1(cn, i, k)
            naive[i] = ((_naive_edge(cn, i, 0, 1, k) + _naive_edge(cn, i, 0, 2, k))
                        + _naive_edge(cn, i, 1, 2, k))
            lin[i] = (_lin_edge(cn, i, 0, 1, k) + _lin_edge(cn, i, 0, 2, k)) + _lin_edge(cn, i, 1, 2, k)
            quad[i] = ((_quad_edge(cn, i, 0, 1, k) + _quad_edge(cn, i, 0, 2, k))
                       + _quad_edge(cn, i, 1, 2, k))
            bound[i] = _bound1(cn, i, k, bound)
        else:
            eta[i] = k[9]
            naive[i] = k[9]
            lin[i] = k[9]
            quad[i] = k[9]
            bound[i] = k[9]


@njit(cache=True, parallel=True)
def _ceiling_kernel(cn, out):
    for i in prange(cn.shape[0]):
        out[i] = (((cn[i, 0, 0] + cn[i, 0, 1]) + (cn[i, 0, 2] + cn[i, 1, 0]))
                  + ((cn[i, 1, 1] + cn[i, 1, 2]) + (cn[i, 2, 0] + cn[i, 2, 1]))) + cn[i, 2, 2]


def _prepare(corner_normals):
    cn = np.ascontiguousarray(_as_corners(corner_normals))
    return cn, np.empty(cn.shape[0], dtype=cn.dtype), _consts(cn.dtype)


def _run(kernel, corner_normals):
    cn, out, k = _prepare(corner_normals)
    kernel(cn, out, k)
    return out


def face_eta(corner_normals) -> np.ndarray:
    """Paper eq. (1), cancellation-free; (F, 3, 3) -> (F,), +inf for undefined faces."""
    return _run(_eta_kernel, corner_normals)


def face_eta_naive(corner_normals) -> np.ndarray:
    """Eq. (1) as printed (cancels in float32); (F, 3, 3) -> (F,)."""
    return _run(_naive_kernel, corner_normals)


def face_eta_linear(corner_normals) -> np.ndarray:
    """Linear Chebyshev form as sum(-0.006 + 0.291 e), e = |Na - Nb|^2 / 2; (F,)."""
    return _run(_linear_kernel, corner_normals)


def face_eta_quadratic(corner_normals) -> np.ndarray:
    """Quadratic Chebyshev form as sum(0.243 e + 0.049 e^2); (F,)."""
    return _run(_quadratic_kernel, corner_normals)


def face_bound(corner_normals) -> np.ndarray:
    """Exact worst relative diffuse error (PAPER.md weakness 3); (F, 3, 3) -> (F,)."""
    return _run(_bound_kernel, corner_normals)


def face_all(corner_normals):
    """All five diffuse criteria in one pass over the corner normals.

    Returns
    -------
    tuple of (F,) arrays
        ``(eta, eta_naive, eta_linear, eta_quadratic, bound)`` in the input dtype.
    """
    cn, _, k = _prepare(corner_normals)
    outs = tuple(np.empty(cn.shape[0], dtype=cn.dtype) for _ in range(5))
    _all_kernel(cn, *outs, k)
    return outs


def face_read_ceiling(corner_normals) -> np.ndarray:
    """The memory ceiling of any criterion: read the 9 numbers of every face, write their sum.

    Used by the kernels benchmark as the throughput no per-face criterion can beat.
    """
    cn = np.ascontiguousarray(_as_corners(corner_normals))
    out = np.empty(cn.shape[0], dtype=cn.dtype)
    _ceiling_kernel(cn, out)
    return out
