"""Compiled (numba) per-face criteria: every requested criterion from ONE pass over the normals.

Same contract and same results as the numpy reference :mod:`meshtool.kernels.criteria`: (F,)
arrays, ``+inf`` for undefined faces (see :func:`meshtool.kernels.criteria.undefined_faces`).
The normals are read either as corner normals (F, 3, 3) or through the faces, as vertex normals
(V, 3) indexed by (F, 3) faces (no (F, 3, 3) gather), in float32 or float64, and evaluated in
a compute dtype (the input's, or float64 for float32 input: the bake's "stored float32,
evaluated in float64"). Every kernel does the reference's operations in the same order and in
the compute dtype (constants rounded to it once), so the two agree to the last bit in practice
(the tests allow 2 ulps).

One pass computes, per face, eta, eta_naive, eta_linear, eta_quadratic, the bound, the
excess ``max|N_i| - 1`` and the worst length error of the Newton and Taylor normalizations
(:mod:`meshtool.kernels.tiers`) (:func:`_face`, inlined into each kernel); :func:`fused` writes
the requested ones. Two kernels per input layout share that body: ``_all_*`` writes every value,
``_eta_bound_*`` only eta and the bound (the bake's pass; LLVM drops the rest). The kernels are
serial, ``nogil`` and branch-free (every candidate computed, the result selected) with IEEE
division (``error_model="numpy"``) and unsigned indices (no negative-index wraparound), so that
LLVM vectorizes the per-face loop; :func:`fused` splits a large input into one contiguous range
per thread (:func:`meshtool.kernels.jit.get_num_threads`) and runs them on a thread pool. Being
serial they are safe to call from several threads at once (a Dask worker's task threads), and
they compile in about a third of the time of a ``parallel=True`` loop. Compiled once per
signature on first use and cached on disk (``cache=True``; docs/numerics.md, cold start).

numba is imported only here; :mod:`meshtool.criteria` imports this module lazily.
"""

from __future__ import annotations

import os

import numpy as np
from meshtool.kernels.geometry import indices_within
from meshtool.kernels import jit as _jit
from numba import njit, types
from numba.extending import overload

from .criteria import (LINEAR_C0, LINEAR_C1, NSQ_MAX, NSQ_MIN, QUAD_C1, QUAD_C2, _as_corners,
                       face_outputs)

__all__ = [
    "OUTPUTS", "fused", "face_eta", "face_eta_naive", "face_eta_linear", "face_eta_quadratic",
    "face_bound", "face_excess", "face_method_error", "face_all", "face_read_ceiling",
    "SERIAL_FACES",
]

#: What one pass can write, in the order of :func:`_face`'s result (``error_*``: the worst
#: length error of that normalization method over the face, :mod:`meshtool.kernels.tiers`).
OUTPUTS = ("eta", "eta_naive", "eta_linear", "eta_quadratic", "bound", "excess",
           "error_newton", "error_taylor")

#: Below this many faces the pass runs on the calling thread: a thread pool costs more than it
#: gains (a glTF file of 123 primitives of ~8,500 faces baked 1.4x faster on one thread).
SERIAL_FACES = 1 << 16

#: Faces per kernel call inside one thread's range (the size of the scratch buffers that take
#: the values nobody asked for).
CHUNK_FACES = 1 << 15

_NSQ_MIN = NSQ_MIN
_NSQ_MAX = NSQ_MAX
_JIT = dict(cache=True, error_model="numpy")


def _cast_like(x, like):  # pragma: no cover - replaced by the overload inside kernels
    """``x`` rounded to the floating type of ``like`` (compiled only)."""
    return np.asarray(x, dtype=np.asarray(like).dtype)[()]


@overload(_cast_like, inline="always")
def _cast_like_impl(x, like):
    if isinstance(like, types.Float) and like.bitwidth == 32:
        return lambda x, like: np.float32(x)
    return lambda x, like: np.float64(x)


@njit(inline="always", **_JIT)
def _sq(x, y, z):
    return (x * x + y * y) + z * z


@njit(inline="always", **_JIT)
def _nsq64(x, y, z):
    return _sq(np.float64(x), np.float64(y), np.float64(z))


@njit(inline="always", **_JIT)
def _f_edge(d, ui, uj, one, zero, two):
    """(max over w in [0, 1] of (1-w) w d + (1-w) ui + w uj, the maximizing w)."""
    w = ((d + uj) - ui) / (two * d)
    w = w if w > zero else zero
    w = w if w < one else one
    w0 = one if uj > ui else zero
    w = w if d > zero else w0
    return ((one - w) * w) * d + (one - w) * ui + w * uj, w


@njit(inline="always", **_JIT)
def _face(ax, ay, az, bx, by, bz, cx, cy, cz):
    """Every criterion of one face from its corner normals (already in the compute type):
    ``(eta, eta_naive, eta_linear, eta_quadratic, bound, excess, error_newton, error_taylor)``,
    ``+inf`` where undefined.

    The operations and their order are those of :mod:`meshtool.kernels.criteria`."""
    t = ax
    zero = _cast_like(0.0, t)
    quarter = _cast_like(0.25, t)
    half = _cast_like(0.5, t)
    one = _cast_like(1.0, t)
    two = _cast_like(2.0, t)
    inf = _cast_like(np.inf, t)
    # |N_i|^2 in float64 (exact for float32 numbers), the undefined test on them
    na, nb, nc = _nsq64(ax, ay, az), _nsq64(bx, by, bz), _nsq64(cx, cy, cz)
    ok = ((na >= _NSQ_MIN) & (na <= _NSQ_MAX) & (nb >= _NSQ_MIN) & (nb <= _NSQ_MAX)
          & (nc >= _NSQ_MIN) & (nc <= _NSQ_MAX))
    # edge vectors AB = B - A, AC = C - A, BC = C - B and D = |edge|^2 (shared by every form)
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    bcx, bcy, bcz = cx - bx, cy - by, cz - bz
    dab = _sq(abx, aby, abz)
    dac = _sq(acx, acy, acz)
    dbc = _sq(bcx, bcy, bcz)
    # eta, eq. (1): (D / 4) / (1 + |Na + Nb| / 2) per edge
    eta = (((dab * quarter) / (one + np.sqrt(_sq(ax + bx, ay + by, az + bz)) * half)
            + (dac * quarter) / (one + np.sqrt(_sq(ax + cx, ay + cy, az + cz)) * half))
           + (dbc * quarter) / (one + np.sqrt(_sq(bx + cx, by + cy, bz + cz)) * half))
    # eq. (1) as printed: 1 - sqrt((1 + d) / 2)
    h1 = (one + ((ax * bx + ay * by) + az * bz)) * half
    h2 = (one + ((ax * cx + ay * cy) + az * cz)) * half
    h3 = (one + ((bx * cx + by * cy) + bz * cz)) * half
    h1 = h1 if h1 > zero else zero
    h2 = h2 if h2 > zero else zero
    h3 = h3 if h3 > zero else zero
    naive = ((one - np.sqrt(h1)) + (one - np.sqrt(h2))) + (one - np.sqrt(h3))
    # the Chebyshev forms in e = D / 2
    c0 = _cast_like(LINEAR_C0, t)
    c1 = _cast_like(LINEAR_C1, t)
    q1 = _cast_like(QUAD_C1, t)
    q2 = _cast_like(QUAD_C2, t)
    eab, eac, ebc = dab * half, dac * half, dbc * half
    lin = ((c0 + c1 * eab) + (c0 + c1 * eac)) + (c0 + c1 * ebc)
    quad = ((eab * (q1 + q2 * eab)) + (eac * (q1 + q2 * eac))) + ebc * (q1 + q2 * ebc)
    # the bound: f = 1 - |p|^2 = sum l_i l_j D_ij + sum l_i u_i, u_i = 1 - |N_i|^2, maximized
    ua = _cast_like(1.0 - na, t)
    ub = _cast_like(1.0 - nb, t)
    uc = _cast_like(1.0 - nc, t)
    # max |N_i| - 1 = -u / (1 + sqrt(1 - u)) of the smallest u (no cancellation near 1)
    umin = ua if ua <= ub else ub
    umin = umin if umin <= uc else uc
    excess = (-umin) / (one + np.sqrt(one - umin))
    # best point of each edge
    f, w = _f_edge(dab, ua, ub, one, zero, two)
    la, lb, lc = one - w, w, zero
    f2, w = _f_edge(dac, ua, uc, one, zero, two)
    b2 = f2 > f
    f = f2 if b2 else f
    la = (one - w) if b2 else la
    lb = zero if b2 else lb
    lc = w if b2 else lc
    f3, w = _f_edge(dbc, ub, uc, one, zero, two)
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
    inv = one / det
    s = (-r1 * dxz + r2 * g12) * inv
    tt = (-r2 * dxy + r1 * g12) * inv
    l0 = (one - s) - tt
    f_in = ((((l0 * s) * dxy + (l0 * tt) * dxz) + (s * tt) * dyz) + l0 * ux) + s * uy + tt * uz
    inside = ((det > zero) & (s >= zero) & (tt >= zero) & (l0 >= zero)
              & (np.abs(s) < inf) & (np.abs(tt) < inf) & (f_in > f))
    f = f_in if inside else f
    # barycentrics (a, b, c) of the interior point: X gets l0, Y gets s, Z gets t
    ia = s if (mc | mb) else l0
    ib = tt if mc else (l0 if mb else s)
    ic = l0 if mc else tt
    la = ia if inside else la
    lb = ib if inside else lb
    lc = ic if inside else lc
    f = one if f > one else f
    # 1 - min|p| = f / (1 + sqrt(1 - f)); near the origin (|p| < 1/2) from p itself: one root
    near = f > _cast_like(0.75, t)
    px = (la * ax + lb * bx) + lc * cx
    py = (la * ay + lb * by) + lc * cy
    pz = (la * az + lb * bz) + lc * cz
    q = one - f
    q = q if q > zero else zero
    root = np.sqrt(_sq(px, py, pz) if near else q)
    under = (one - root) if near else f / (one + root)
    bound = under if under >= excess else excess
    # worst length error of one Newton step and of Lyon's Taylor form over the face
    # (meshtool.kernels.tiers): at r = 1 - b (b clipped to [0, 1]) and r = 1 + x (x to [0, b])
    bp = bound if bound > zero else zero
    blo = bp if bp < one else one
    xc = excess if excess > zero else zero
    xc = xc if xc < bp else bp
    three = _cast_like(3.0, t)
    newton = ((blo * blo) * (three - blo)) * half
    newton_hi = ((xc * xc) * (three + xc)) * half
    newton = newton if newton >= newton_hi else newton_hi
    c20 = _cast_like(20.0, t)
    c15 = _cast_like(15.0, t)
    eighth = _cast_like(0.125, t)
    taylor = ((blo * blo) * blo) * (((c20 - c15 * blo) + three * (blo * blo)) * eighth)
    taylor_hi = ((xc * xc) * xc) * (((c20 + c15 * xc) + three * (xc * xc)) * eighth)
    taylor = taylor if taylor >= taylor_hi else taylor_hi
    return ((eta if ok else inf), (naive if ok else inf), (lin if ok else inf),
            (quad if ok else inf), (bound if ok else inf), (excess if ok else inf),
            (newton if ok else inf), (taylor if ok else inf))


# Indices are uint64 (lo, hi and the face indices, range-checked before): numba then emits no
# negative-index wraparound, which would keep LLVM from vectorizing ("cannot identify array
# bounds"). Outputs are indexed from lo (a thread's chunk, or a scratch buffer).

# ----------------------------------------------------------------------------- kernels
# One explicit loop per kernel: a kernel factory (one closure per layout) would say it once,
# but numba caches closures under one index name, so every process would compile them again
# (checked with numba 0.6x: no cache hits). ``t`` is a zero of the compute type.
#
# Through the faces, the loads are indirect (vn[faces[i, 0], 0]): LLVM cannot bound them for
# its runtime alias checks against the outputs and would not vectorize the loop ("cannot
# identify array bounds"). So each block of BLOCK faces is first gathered into a small
# (9, BLOCK) buffer in the compute type (a plain copy loop), and the criteria are computed from
# that buffer, whose nine rows are contiguous: a vectorized loop with plain vector loads.

#: Faces per gathered block (9 x 256 numbers: 9 KiB in float32, inside L1). 256 against 512,
#: ``bench kernels --sizes 1000000 --repeats 7``, two runs each, % of the same run's ceiling:
#: all_five_gather 77-82 % against 68-70 %, eta_bound 79 % against 70 %, the bake's pass 72 %
#: both (float32, two threads).
BLOCK = 256
_ROWS_ALL = 17          # 9 inputs, then the 8 OUTPUTS
_ROWS_EB = 11           # 9 inputs, then eta, bound
_ROWS_FIVE = 14         # 9 inputs, then the five diffuse criteria


@njit(inline="always", **_JIT)
def _face_at(buf, j):
    """:func:`_face` of face ``j`` of the block: its nine inputs in rows 0..8 of ``buf``."""
    return _face(buf[j], buf[BLOCK + j], buf[2 * BLOCK + j], buf[3 * BLOCK + j],
                 buf[4 * BLOCK + j], buf[5 * BLOCK + j], buf[6 * BLOCK + j],
                 buf[7 * BLOCK + j], buf[8 * BLOCK + j])


@njit(inline="always", **_JIT)
def _compute_block(buf, m):
    """The eight values of faces 0..m-1 of the block into rows 9..16 of ``buf``. One flat
    buffer with rows a compile-time BLOCK apart: LLVM proves the rows apart itself (separate
    output arrays need runtime alias checks, which failed and sent the loop down its scalar
    path: 10x slower)."""
    for j in range(m):
        v = _face_at(buf, j)
        buf[9 * BLOCK + j] = v[0]
        buf[10 * BLOCK + j] = v[1]
        buf[11 * BLOCK + j] = v[2]
        buf[12 * BLOCK + j] = v[3]
        buf[13 * BLOCK + j] = v[4]
        buf[14 * BLOCK + j] = v[5]
        buf[15 * BLOCK + j] = v[6]
        buf[16 * BLOCK + j] = v[7]


@njit(inline="always", **_JIT)
def _compute_block_eb(buf, m):
    """eta and the bound of faces 0..m-1 of the block into rows 9 and 10 of ``buf``."""
    for j in range(m):
        v = _face_at(buf, j)
        buf[9 * BLOCK + j] = v[0]
        buf[10 * BLOCK + j] = v[4]


@njit(inline="always", **_JIT)
def _compute_block_five(buf, m):
    """The five diffuse criteria of faces 0..m-1 into rows 9..13 of ``buf`` (LLVM drops the
    excess and the method errors nobody stores)."""
    for j in range(m):
        v = _face_at(buf, j)
        buf[9 * BLOCK + j] = v[0]
        buf[10 * BLOCK + j] = v[1]
        buf[11 * BLOCK + j] = v[2]
        buf[12 * BLOCK + j] = v[3]
        buf[13 * BLOCK + j] = v[4]


@njit(inline="always", **_JIT)
def _store(buf, row, m, o, out):
    for j in range(m):
        out[o + j] = buf[row * BLOCK + j]


@njit(inline="always", **_JIT)
def _gather_vertex(vn, faces, s, e, buf, t):
    for i in range(s, e):
        j = i - s
        a, b, c = np.uint64(faces[i, 0]), np.uint64(faces[i, 1]), np.uint64(faces[i, 2])
        buf[j] = _cast_like(vn[a, 0], t)
        buf[BLOCK + j] = _cast_like(vn[a, 1], t)
        buf[2 * BLOCK + j] = _cast_like(vn[a, 2], t)
        buf[3 * BLOCK + j] = _cast_like(vn[b, 0], t)
        buf[4 * BLOCK + j] = _cast_like(vn[b, 1], t)
        buf[5 * BLOCK + j] = _cast_like(vn[b, 2], t)
        buf[6 * BLOCK + j] = _cast_like(vn[c, 0], t)
        buf[7 * BLOCK + j] = _cast_like(vn[c, 1], t)
        buf[8 * BLOCK + j] = _cast_like(vn[c, 2], t)


@njit(inline="always", **_JIT)
def _gather_corner(cn, s, e, buf, t):
    for i in range(s, e):
        j = i - s
        buf[j] = _cast_like(cn[i, 0, 0], t)
        buf[BLOCK + j] = _cast_like(cn[i, 0, 1], t)
        buf[2 * BLOCK + j] = _cast_like(cn[i, 0, 2], t)
        buf[3 * BLOCK + j] = _cast_like(cn[i, 1, 0], t)
        buf[4 * BLOCK + j] = _cast_like(cn[i, 1, 1], t)
        buf[5 * BLOCK + j] = _cast_like(cn[i, 1, 2], t)
        buf[6 * BLOCK + j] = _cast_like(cn[i, 2, 0], t)
        buf[7 * BLOCK + j] = _cast_like(cn[i, 2, 1], t)
        buf[8 * BLOCK + j] = _cast_like(cn[i, 2, 2], t)


@njit(inline="always", **_JIT)
def _store_all(buf, m, o, eta, naive, lin, quad, bound, excess, newton, taylor):
    _store(buf, 9, m, o, eta)
    _store(buf, 10, m, o, naive)
    _store(buf, 11, m, o, lin)
    _store(buf, 12, m, o, quad)
    _store(buf, 13, m, o, bound)
    _store(buf, 14, m, o, excess)
    _store(buf, 15, m, o, newton)
    _store(buf, 16, m, o, taylor)


@njit(nogil=True, **_JIT)
def _all_corner(cn, lo, hi, eta, naive, lin, quad, bound, excess, newton, taylor, t):
    buf = np.empty(_ROWS_ALL * BLOCK, dtype=type(t))
    for s in range(lo, hi, BLOCK):
        e = min(hi, s + BLOCK)
        _gather_corner(cn, s, e, buf, t)
        _compute_block(buf, e - s)
        _store_all(buf, e - s, s - lo, eta, naive, lin, quad, bound, excess, newton, taylor)


@njit(nogil=True, **_JIT)
def _all_vertex(vn, faces, lo, hi, eta, naive, lin, quad, bound, excess, newton, taylor, t):
    buf = np.empty(_ROWS_ALL * BLOCK, dtype=type(t))
    for s in range(lo, hi, BLOCK):
        e = min(hi, s + BLOCK)
        _gather_vertex(vn, faces, s, e, buf, t)
        _compute_block(buf, e - s)
        _store_all(buf, e - s, s - lo, eta, naive, lin, quad, bound, excess, newton, taylor)


@njit(inline="always", **_JIT)
def _store_five(buf, m, o, eta, naive, lin, quad, bound):
    _store(buf, 9, m, o, eta)
    _store(buf, 10, m, o, naive)
    _store(buf, 11, m, o, lin)
    _store(buf, 12, m, o, quad)
    _store(buf, 13, m, o, bound)


@njit(nogil=True, **_JIT)
def _five_corner(cn, lo, hi, eta, naive, lin, quad, bound, t):
    buf = np.empty(_ROWS_FIVE * BLOCK, dtype=type(t))
    for s in range(lo, hi, BLOCK):
        e = min(hi, s + BLOCK)
        _gather_corner(cn, s, e, buf, t)
        _compute_block_five(buf, e - s)
        _store_five(buf, e - s, s - lo, eta, naive, lin, quad, bound)


@njit(nogil=True, **_JIT)
def _five_vertex(vn, faces, lo, hi, eta, naive, lin, quad, bound, t):
    buf = np.empty(_ROWS_FIVE * BLOCK, dtype=type(t))
    for s in range(lo, hi, BLOCK):
        e = min(hi, s + BLOCK)
        _gather_vertex(vn, faces, s, e, buf, t)
        _compute_block_five(buf, e - s)
        _store_five(buf, e - s, s - lo, eta, naive, lin, quad, bound)


@njit(nogil=True, **_JIT)
def _eta_bound_corner(cn, lo, hi, eta, bound, t):
    buf = np.empty(_ROWS_EB * BLOCK, dtype=type(t))
    for s in range(lo, hi, BLOCK):
        e = min(hi, s + BLOCK)
        _gather_corner(cn, s, e, buf, t)
        _compute_block_eb(buf, e - s)
        _store(buf, 9, e - s, s - lo, eta)
        _store(buf, 10, e - s, s - lo, bound)


@njit(nogil=True, **_JIT)
def _eta_bound_vertex(vn, faces, lo, hi, eta, bound, t):
    buf = np.empty(_ROWS_EB * BLOCK, dtype=type(t))
    for s in range(lo, hi, BLOCK):
        e = min(hi, s + BLOCK)
        _gather_vertex(vn, faces, s, e, buf, t)
        _compute_block_eb(buf, e - s)
        _store(buf, 9, e - s, s - lo, eta)
        _store(buf, 10, e - s, s - lo, bound)


@njit(nogil=True, **_JIT)
def _ceiling_corner(cn, lo, hi, out):
    for i in range(lo, hi):
        out[i - lo] = (((cn[i, 0, 0] + cn[i, 0, 1]) + (cn[i, 0, 2] + cn[i, 1, 0]))
                       + ((cn[i, 1, 1] + cn[i, 1, 2]) + (cn[i, 2, 0] + cn[i, 2, 1]))) + cn[i, 2, 2]


@njit(nogil=True, **_JIT)
def _ceiling_vertex(vn, faces, lo, hi, out):
    for i in range(lo, hi):
        a, b, c = np.uint64(faces[i, 0]), np.uint64(faces[i, 1]), np.uint64(faces[i, 2])
        out[i - lo] = (((vn[a, 0] + vn[a, 1]) + (vn[a, 2] + vn[b, 0]))
                       + ((vn[b, 1] + vn[b, 2]) + (vn[c, 0] + vn[c, 1]))) + vn[c, 2]


#: (layout, outputs) -> kernel, and the outputs each kernel writes: "eta_bound" (the bake's
#: pass), "five" (the five diffuse criteria, what face_criteria's defaults ask), "all"
_KERNELS = {("corner", "all"): _all_corner, ("vertex", "all"): _all_vertex,
            ("corner", "five"): _five_corner, ("vertex", "five"): _five_vertex,
            ("corner", "eta_bound"): _eta_bound_corner, ("vertex", "eta_bound"): _eta_bound_vertex}
_WRITES = {"all": OUTPUTS, "five": OUTPUTS[:5], "eta_bound": ("eta", "bound")}


def _pass_for(want) -> str:
    """The narrowest pass that writes every name of ``want``."""
    return next(k for k in ("eta_bound", "five", "all") if set(want) <= set(_WRITES[k]))


# ----------------------------------------------------------------------------- threads

_ranges = _jit.ranges      # contiguous thread ranges, shared with the other kernels


def _run(kernel, inputs, n, outs, writes, dtype):
    """Call ``kernel(*inputs, lo, hi, *arrays, t)`` over [0, n) in chunks of CHUNK_FACES, on
    one thread per range; ``outs`` (name -> (n,) array) get their slices, the outputs in
    ``writes`` that nobody asked for get a per-range scratch buffer."""
    t = dtype.type(0)

    def work(lo, hi):
        scratch = {name: np.empty(min(CHUNK_FACES, hi - lo), dtype=dtype)
                   for name in writes if name not in outs}
        for s in range(lo, hi, CHUNK_FACES):
            e = min(hi, s + CHUNK_FACES)
            arrays = [outs[name][s:e] if name in outs else scratch[name] for name in writes]
            kernel(*inputs, np.uint64(s), np.uint64(e), *arrays, t)

    _jit.run_ranges(work, n, _jit.get_num_threads() if n >= SERIAL_FACES else 1)


# ----------------------------------------------------------------------------- public

def _readonly(a, dtype=None):
    """C-contiguous, read-only view: one compiled signature whether or not the caller's array
    is writable (``Mesh`` arrays are read-only; numba types them apart)."""
    a = np.ascontiguousarray(a, dtype=dtype).view()
    a.setflags(write=False)
    return a


def _inputs(corner_normals, vertex_normals, faces, check_faces=True):
    """(layout, input arrays, F, input dtype) of either form; faces range-checked."""
    if vertex_normals is None:
        cn = _readonly(_as_corners(corner_normals))
        return "corner", (cn,), cn.shape[0], cn.dtype
    vn = np.asarray(vertex_normals)
    if vn.dtype not in (np.float32, np.float64):
        vn = vn.astype(np.float64)
    vn = _readonly(vn.reshape(-1, 3))
    f0 = np.asarray(faces)
    f = _readonly(f0 if f0.dtype in (np.int32, np.int64) else f0.astype(np.int64)).reshape(-1, 3)
    if check_faces and not indices_within(f0, len(vn)):
        # the kernels do not check
        raise IndexError(f"face vertex indices out of range [0, {len(vn)})")
    return "vertex", (vn, f), f.shape[0], vn.dtype


def fused(corner_normals=None, *, vertex_normals=None, faces=None, want=OUTPUTS[:5],
          dtype=None, check_faces: bool = True) -> dict:
    """The requested criteria of every face in one compiled pass over the normals.

    Parameters
    ----------
    corner_normals : (F, 3, 3) float array, optional
        ``[face, corner, xyz]``; or else:
    vertex_normals : (V, 3) float array, optional
        Read through ``faces`` (no (F, 3, 3) array is built).
    faces : (F, 3) int32 or int64 array, with ``vertex_normals``; indices in [0, V)
    want : sequence of names from :data:`OUTPUTS`
    dtype : float32 or float64, optional
        Compute and output dtype; default the input's (float64 for other dtypes).
    check_faces : bool
        False: the caller has checked that every face index is in [0, V) (reading outside is
        undefined behaviour: the kernels do not check).

    Returns
    -------
    dict
        name -> (F,) array of ``dtype`` for each name in ``want``; +inf where undefined.

    Raises
    ------
    IndexError
        A face index outside [0, V).
    """
    layout, inputs, n, in_dtype = _inputs(corner_normals, vertex_normals, faces, check_faces)
    dt = np.dtype(dtype if dtype is not None else in_dtype)
    unknown = set(want) - set(OUTPUTS)
    if unknown:
        raise ValueError(f"unknown outputs {sorted(unknown)}; choose from {OUTPUTS}")
    which = _pass_for(want)
    kernel = _KERNELS[layout, which]
    if 0 < n < _jit.COLD_FACES and not _ready(kernel, inputs, dt):
        cn = inputs[0] if layout == "corner" else inputs[0][inputs[1]]
        return face_outputs(cn.astype(dt, copy=False), want)
    outs = {name: np.empty(n, dtype=dt) for name in dict.fromkeys(want)}
    if n:
        _run(kernel, inputs, n, outs, _WRITES[which], dt)
    return outs


def _ready(kernel, inputs, dtype) -> bool:
    """Whether ``kernel`` runs on these inputs without compiling (:func:`jit.is_ready`, with
    the argument types :func:`_run` passes)."""
    out = np.empty(1, dtype=dtype)
    n_out = len(_WRITES[next(w for (_, w), k in _KERNELS.items() if k is kernel)])
    return _jit.is_ready(kernel, *inputs, np.uint64(0), np.uint64(1), *([out] * n_out),
                         dtype.type(0))


def face_all(corner_normals):
    """All five diffuse criteria in one pass.

    Returns
    -------
    tuple of (F,) arrays
        ``(eta, eta_naive, eta_linear, eta_quadratic, bound)`` in the input dtype.
    """
    out = fused(corner_normals, want=OUTPUTS[:5])
    return tuple(out[name] for name in OUTPUTS[:5])


def face_eta(corner_normals) -> np.ndarray:
    """Paper eq. (1), cancellation-free; (F, 3, 3) -> (F,), +inf for undefined faces."""
    return fused(corner_normals, want=("eta",))["eta"]


def face_eta_naive(corner_normals) -> np.ndarray:
    """Eq. (1) as printed (cancels in float32); (F, 3, 3) -> (F,)."""
    return fused(corner_normals, want=("eta_naive",))["eta_naive"]


def face_eta_linear(corner_normals) -> np.ndarray:
    """Linear Chebyshev form as sum(-0.006 + 0.291 e), e = |Na - Nb|^2 / 2; (F,)."""
    return fused(corner_normals, want=("eta_linear",))["eta_linear"]


def face_eta_quadratic(corner_normals) -> np.ndarray:
    """Quadratic Chebyshev form as sum(0.243 e + 0.049 e^2); (F,)."""
    return fused(corner_normals, want=("eta_quadratic",))["eta_quadratic"]


def face_bound(corner_normals) -> np.ndarray:
    """Exact worst relative diffuse error (PAPER.md weakness 3); (F, 3, 3) -> (F,)."""
    return fused(corner_normals, want=("bound",))["bound"]


def face_excess(corner_normals) -> np.ndarray:
    """``max_i |N_i| - 1`` per face (how much an interpolated normal can exceed unit length)."""
    return fused(corner_normals, want=("excess",))["excess"]


def face_method_error(corner_normals, method: str) -> np.ndarray:
    """Worst relative length error of a normalization method over each face (F,):
    ``none`` is the bound, ``exact`` 0 (+inf where undefined)."""
    if method in ("newton", "taylor"):
        return fused(corner_normals, want=("error_" + method,))["error_" + method]
    b = face_bound(corner_normals)
    if method == "none":
        return b
    if method == "exact":
        return np.where(np.isfinite(b), 0, np.inf).astype(b.dtype)
    raise ValueError(f"unknown normalization method {method!r}")


def face_read_ceiling(corner_normals=None, *, vertex_normals=None, faces=None) -> np.ndarray:
    """The memory ceiling of any criterion: read the 9 numbers of every face (as corner
    normals, or through the faces), write their sum; same threads and chunks as :func:`fused`.

    Used by the kernels benchmark as the throughput no per-face criterion can beat.
    """
    layout, inputs, n, in_dtype = _inputs(corner_normals, vertex_normals, faces)
    out = np.empty(n, dtype=in_dtype)
    kernel = _ceiling_corner if layout == "corner" else _ceiling_vertex

    def call(*args):            # the ceiling kernels take no compute-type witness
        kernel(*args[:-1])

    if n:
        _run(call, inputs, n, {"sum": out}, ("sum",), in_dtype)
    return out
