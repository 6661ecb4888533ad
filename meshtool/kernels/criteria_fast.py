"""Compiled (numba) per-face criteria, the hot path of :func:`meshtool.face_criteria`.

Same contract and same results as the numpy reference :mod:`meshtool.kernels.criteria`:
corner normals (F, 3, 3) float32 or float64 in, (F,) arrays of the same dtype out, ``+inf`` for
undefined faces (see :func:`meshtool.kernels.criteria.undefined_faces`). Every kernel does
the reference's operations in the same order and in the input dtype (constants are passed in
that dtype, so float32 stays float32), so the two agree to the last bit in practice (the
tests allow 2 ulps).

The kernels are written branch-free (every candidate is computed and the result selected),
with IEEE division (``error_model="numpy"``), so that LLVM can vectorize the per-face loop;
they are ``njit(cache=True, parallel=True)`` with ``prange`` over faces, and compile once
per dtype on first use (cached on disk afterwards; inputs are passed as read-only views so
that writable and read-only arrays share one signature).

With numba's default ``workqueue`` threading layer these kernels must not be called from
several Python threads at once (numba aborts the process); use processes, as
:func:`meshtool.bake_files` does, or ``NUMBA_THREADING_LAYER=omp``.

numba is imported only here; :mod:`meshtool.criteria` imports this module lazily.
"""

from __future__ import annotations

import numpy as np
from meshtool.kernels import jit as _jit_config  # noqa: F401  (threading layer)
from numba import njit, prange, types
from numba.extending import overload

from .criteria import LINEAR_C0, LINEAR_C1, NSQ_MAX, NSQ_MIN, QUAD_C1, QUAD_C2, _as_corners

__all__ = [
    "face_eta", "face_eta_naive", "face_eta_linear", "face_eta_quadratic", "face_bound",
    "face_all", "face_read_ceiling",
]

_NSQ_MIN = NSQ_MIN
_NSQ_MAX = NSQ_MAX

# the constant vector passed to every kernel, in the dtype of the input
_K = (0.25, 0.5, 1.0, 2.0, LINEAR_C0, LINEAR_C1, QUAD_C1, QUAD_C2, 0.0, np.inf, 0.75)
# indices:  0     1    2    3      4         5        6       7     8     9     10

_JIT = dict(cache=True, error_model="numpy")


def _consts(dtype):
    return np.array(_K, dtype=dtype)


def _cast_like(x, like):  # pragma: no cover - replaced by the overload inside kernels
    """``x`` rounded to the floating type of ``like`` (compiled only)."""
    return np.asarray(x, dtype=np.asarray(like).dtype)[()]


@overload(_cast_like, inline="always")
def _cast_like_impl(x, like):
    if isinstance(like, types.Float) and like.bitwidth == 32:
        return lambda x, like: np.float32(x)
    return lambda x, like: np.float64(x)


@njit(inline="always", **_JIT)
def _nsq64(x, y, z):
    x = np.float64(x)
    y = np.float64(y)
    z = np.float64(z)
    return (x * x + y * y) + z * z


@njit(inline="always", **_JIT)
def _ok(na, nb, nc):
    return ((na >= _NSQ_MIN) & (na <= _NSQ_MAX) & (nb >= _NSQ_MIN) & (nb <= _NSQ_MAX)
            & (nc >= _NSQ_MIN) & (nc <= _NSQ_MAX))


@njit(inline="always", **_JIT)
def _sq(x, y, z):
    return (x * x + y * y) + z * z


@njit(inline="always", **_JIT)
def _edge(ax, ay, az, bx, by, bz, k):
    # (|Na - Nb|^2 / 4) / (1 + |Na + Nb| / 2)
    return (_sq(ax - bx, ay - by, az - bz) * k[0]) / (k[2] + np.sqrt(_sq(ax + bx, ay + by, az + bz)) * k[1])


@njit(inline="always", **_JIT)
def _naive_edge(ax, ay, az, bx, by, bz, k):
    h = (k[2] + ((ax * bx + ay * by) + az * bz)) * k[1]
    h = h if h > k[8] else k[8]
    return k[2] - np.sqrt(h)


@njit(inline="always", **_JIT)
def _lin_edge(ax, ay, az, bx, by, bz, k):
    e = _sq(ax - bx, ay - by, az - bz) * k[1]
    return k[4] + k[5] * e


@njit(inline="always", **_JIT)
def _quad_edge(ax, ay, az, bx, by, bz, k):
    e = _sq(ax - bx, ay - by, az - bz) * k[1]
    return e * (k[6] + k[7] * e)


@njit(inline="always", **_JIT)
def _f_edge(d, ui, uj, k):
    """(max over w of (1-w) w d + (1-w) ui + w uj, the maximizing w)."""
    one = k[2]
    zero = k[8]
    w = ((d + uj) - ui) / (k[3] * d)
    w = w if w > zero else zero
    w = w if w < one else one
    w0 = one if uj > ui else zero
    w = w if d > zero else w0
    return ((one - w) * w) * d + (one - w) * ui + w * uj, w


@njit(inline="always", **_JIT)
def _bound(ax, ay, az, bx, by, bz, cx, cy, cz, na, nb, nc, k):
    one = k[2]
    zero = k[8]
    half = k[1]
    ua = _cast_like(1.0 - na, ax)
    ub = _cast_like(1.0 - nb, ax)
    uc = _cast_like(1.0 - nc, ax)
    oa = (na - 1.0) / (1.0 + np.sqrt(na))
    ob = (nb - 1.0) / (1.0 + np.sqrt(nb))
    oc = (nc - 1.0) / (1.0 + np.sqrt(nc))
    o = oa if oa >= ob else ob
    o = o if o >= oc else oc
    over = _cast_like(o, ax)
    # edge vectors AB = B - A, AC = C - A, BC = C - B
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    bcx, bcy, bcz = cx - bx, cy - by, cz - bz
    dab = _sq(abx, aby, abz)
    dac = _sq(acx, acy, acz)
    dbc = _sq(bcx, bcy, bcz)
    # best point of each edge
    f, w = _f_edge(dab, ua, ub, k)
    la, lb, lc = one - w, w, zero
    f2, w = _f_edge(dac, ua, uc, k)
    b2 = f2 > f
    f = f2 if b2 else f
    la = (one - w) if b2 else la
    lb = zero if b2 else lb
    lc = w if b2 else lc
    f3, w = _f_edge(dbc, ub, uc, k)
    b3 = f3 > f
    f = f3 if b3 else f
    la = zero if b3 else la
    lb = (one - w) if b3 else lb
    lc = w if b3 else lc
    # interior, in the frame of the corner X opposite the longest edge:
    # X = C (AB longest): E1 = A - C, E2 = B - C; X = B (AC longest): E1 = A - B, E2 = C - B;
    # X = A: E1 = B - A, E2 = C - A
    mc = (dab >= dac) & (dab >= dbc)
    mb = (~mc) & (dac >= dbc)
    e1x = -acx if mc else (-abx if mb else abx)
    e1y = -acy if mc else (-aby if mb else aby)
    e1z = -acz if mc else (-abz if mb else abz)
    e2x = -bcx if mc else (bcx if mb else acx)
    e2y = -bcy if mc else (bcy if mb else acy)
    e2z = -bcz if mc else (bcz if mb else acz)
    dxy = dac if mc else dab
    dxz = dbc if mc else (dbc if mb else dac)
    dyz = dab if mc else (dac if mb else dbc)
    ux = uc if mc else (ub if mb else ua)
    uy = ua if (mc | mb) else ub
    uz = ub if mc else uc
    g12 = (e1x * e2x + e1y * e2y) + e1z * e2z
    qx = e1y * e2z - e1z * e2y
    qy = e1z * e2x - e1x * e2z
    qz = e1x * e2y - e1y * e2x
    det = (qx * qx + qy * qy) + qz * qz
    r1 = ((ux - uy) - dxy) * half
    r2 = ((ux - uz) - dxz) * half
    s = (-r1 * dxz + r2 * g12) / det
    t = (-r2 * dxy + r1 * g12) / det
    l0 = (one - s) - t
    f_in = ((((l0 * s) * dxy + (l0 * t) * dxz) + (s * t) * dyz) + l0 * ux) + s * uy + t * uz
    inside = ((det > zero) & (s >= zero) & (t >= zero) & (l0 >= zero)
              & (np.abs(s) < k[9]) & (np.abs(t) < k[9]) & (f_in > f))
    f = f_in if inside else f
    # barycentrics (a, b, c) of the interior point: X gets l0, Y gets s, Z gets t
    ia = s if (mc | mb) else l0
    ib = t if mc else (l0 if mb else s)
    ic = l0 if mc else t
    la = ia if inside else la
    lb = ib if inside else lb
    lc = ic if inside else lc
    f = one if f > one else f
    q = one - f
    q = q if q > zero else zero
    under_f = f / (one + np.sqrt(q))
    px = (la * ax + lb * bx) + lc * cx
    py = (la * ay + lb * by) + lc * cy
    pz = (la * az + lb * bz) + lc * cz
    under_p = one - np.sqrt(_sq(px, py, pz))
    under = under_p if f > k[10] else under_f
    return under if under >= over else over


@njit(inline="always", **_JIT)
def _corners(cn, i):
    """The nine numbers of face ``i``: Na, Nb, Nc."""
    return (cn[i, 0, 0], cn[i, 0, 1], cn[i, 0, 2], cn[i, 1, 0], cn[i, 1, 1], cn[i, 1, 2],
            cn[i, 2, 0], cn[i, 2, 1], cn[i, 2, 2])


@njit(inline="always", **_JIT)
def _ok_face(cn, i):
    ax, ay, az, bx, by, bz, cx, cy, cz = _corners(cn, i)
    return _ok(_nsq64(ax, ay, az), _nsq64(bx, by, bz), _nsq64(cx, cy, cz))


# per face: the edge term summed over the three edges (ab + ac) + bc, as the reference does
# (inlined: the loads of one face's numbers are shared by every form in _four_kernel)

@njit(inline="always", **_JIT)
def _eta_face(cn, i, k):
    ax, ay, az, bx, by, bz, cx, cy, cz = _corners(cn, i)
    return ((_edge(ax, ay, az, bx, by, bz, k) + _edge(ax, ay, az, cx, cy, cz, k))
            + _edge(bx, by, bz, cx, cy, cz, k))


@njit(inline="always", **_JIT)
def _naive_face(cn, i, k):
    ax, ay, az, bx, by, bz, cx, cy, cz = _corners(cn, i)
    return ((_naive_edge(ax, ay, az, bx, by, bz, k) + _naive_edge(ax, ay, az, cx, cy, cz, k))
            + _naive_edge(bx, by, bz, cx, cy, cz, k))


@njit(inline="always", **_JIT)
def _lin_face(cn, i, k):
    ax, ay, az, bx, by, bz, cx, cy, cz = _corners(cn, i)
    return ((_lin_edge(ax, ay, az, bx, by, bz, k) + _lin_edge(ax, ay, az, cx, cy, cz, k))
            + _lin_edge(bx, by, bz, cx, cy, cz, k))


@njit(inline="always", **_JIT)
def _quad_face(cn, i, k):
    ax, ay, az, bx, by, bz, cx, cy, cz = _corners(cn, i)
    return ((_quad_edge(ax, ay, az, bx, by, bz, k) + _quad_edge(ax, ay, az, cx, cy, cz, k))
            + _quad_edge(bx, by, bz, cx, cy, cz, k))


# ----------------------------------------------------------------------------- kernels
# One explicit loop per criterion: a kernel factory (one closure per edge function) would
# say it once, but numba caches closures under one index name, so every process would
# compile them again (checked with numba 0.6x: no cache hits).

@njit(parallel=True, **_JIT)
def _eta_kernel(cn, out, k):
    for i in prange(cn.shape[0]):
        out[i] = _eta_face(cn, i, k) if _ok_face(cn, i) else k[9]


@njit(parallel=True, **_JIT)
def _naive_kernel(cn, out, k):
    for i in prange(cn.shape[0]):
        out[i] = _naive_face(cn, i, k) if _ok_face(cn, i) else k[9]


@njit(parallel=True, **_JIT)
def _linear_kernel(cn, out, k):
    for i in prange(cn.shape[0]):
        out[i] = _lin_face(cn, i, k) if _ok_face(cn, i) else k[9]


@njit(parallel=True, **_JIT)
def _quadratic_kernel(cn, out, k):
    for i in prange(cn.shape[0]):
        out[i] = _quad_face(cn, i, k) if _ok_face(cn, i) else k[9]


@njit(parallel=True, **_JIT)
def _bound_kernel(cn, out, k):
    for i in prange(cn.shape[0]):
        ax, ay, az, bx, by, bz, cx, cy, cz = _corners(cn, i)
        na, nb, nc = _nsq64(ax, ay, az), _nsq64(bx, by, bz), _nsq64(cx, cy, cz)
        v = _bound(ax, ay, az, bx, by, bz, cx, cy, cz, na, nb, nc, k)
        out[i] = v if _ok(na, nb, nc) else k[9]


@njit(parallel=True, **_JIT)
def _four_kernel(cn, eta, naive, lin, quad, k):
    """eta, eta_naive, eta_linear, eta_quadratic in one pass (the bound has its own kernel:
    inlining it here too would double its compile time for no gain in throughput)."""
    for i in prange(cn.shape[0]):
        ok = _ok_face(cn, i)
        eta[i] = _eta_face(cn, i, k) if ok else k[9]
        naive[i] = _naive_face(cn, i, k) if ok else k[9]
        lin[i] = _lin_face(cn, i, k) if ok else k[9]
        quad[i] = _quad_face(cn, i, k) if ok else k[9]


def _all_kernel(cn, eta, naive, lin, quad, bound, k):
    """All five criteria: two passes (:func:`_four_kernel`, then :func:`_bound_kernel`)."""
    _four_kernel(cn, eta, naive, lin, quad, k)
    _bound_kernel(cn, bound, k)


@njit(parallel=True, **_JIT)
def _ceiling_kernel(cn, out):
    for i in prange(cn.shape[0]):
        out[i] = (((cn[i, 0, 0] + cn[i, 0, 1]) + (cn[i, 0, 2] + cn[i, 1, 0]))
                  + ((cn[i, 1, 1] + cn[i, 1, 2]) + (cn[i, 2, 0] + cn[i, 2, 1]))) + cn[i, 2, 2]


# ----------------------------------------------------------------------------- public

def _readonly(corner_normals):
    """C-contiguous, read-only view: one compiled signature per dtype whether or not the
    caller's array is writable (``Mesh`` arrays are read-only; numba types them apart)."""
    cn = np.ascontiguousarray(_as_corners(corner_normals)).view()
    cn.setflags(write=False)
    return cn


def _prepare(corner_normals):
    cn = _readonly(corner_normals)
    k = _consts(cn.dtype)
    k.setflags(write=False)
    return cn, np.empty(cn.shape[0], dtype=cn.dtype), k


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
    """All five diffuse criteria (two passes over the corner normals).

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
    cn = _readonly(corner_normals)
    out = np.empty(cn.shape[0], dtype=cn.dtype)
    _ceiling_kernel(cn, out)
    return out


# ----------------------------------------------------------------------------- the bake's pass
# eta and the bound straight from the float32 normals as stored, widened to float64 per face
# (meshtool.kernels.bake_stats.face_eta_bound_stored). They live here, beside the helpers they
# inline, because numba's cache is invalidated only by changes to the kernel's own file.

@njit(inline="always", **_JIT)
def _eta_bound9(ax, ay, az, bx, by, bz, cx, cy, cz, k):
    na, nb, nc = _nsq64(ax, ay, az), _nsq64(bx, by, bz), _nsq64(cx, cy, cz)
    ok = _ok(na, nb, nc)
    eta = ((_edge(ax, ay, az, bx, by, bz, k) + _edge(ax, ay, az, cx, cy, cz, k))
           + _edge(bx, by, bz, cx, cy, cz, k))
    bound = _bound(ax, ay, az, bx, by, bz, cx, cy, cz, na, nb, nc, k)
    return (eta if ok else k[9]), (bound if ok else k[9])


@njit(parallel=True, **_JIT)
def _stored_vertex_kernel(vn, faces, eta, bound, k):
    """(V, 3) float32 normals read through (F, 3) int64 faces; float64 out."""
    for i in prange(faces.shape[0]):
        a, b, c = faces[i, 0], faces[i, 1], faces[i, 2]
        eta[i], bound[i] = _eta_bound9(
            np.float64(vn[a, 0]), np.float64(vn[a, 1]), np.float64(vn[a, 2]),
            np.float64(vn[b, 0]), np.float64(vn[b, 1]), np.float64(vn[b, 2]),
            np.float64(vn[c, 0]), np.float64(vn[c, 1]), np.float64(vn[c, 2]), k)


@njit(parallel=True, **_JIT)
def _stored_corner_kernel(cn, eta, bound, k):
    """(F, 3, 3) float32 corner normals; float64 out."""
    for i in prange(cn.shape[0]):
        eta[i], bound[i] = _eta_bound9(
            np.float64(cn[i, 0, 0]), np.float64(cn[i, 0, 1]), np.float64(cn[i, 0, 2]),
            np.float64(cn[i, 1, 0]), np.float64(cn[i, 1, 1]), np.float64(cn[i, 1, 2]),
            np.float64(cn[i, 2, 0]), np.float64(cn[i, 2, 1]), np.float64(cn[i, 2, 2]), k)
