"""Normals kernels: unit vectors, face / vertex / corner normals (arrays in, arrays out).

Positions are only used for directions, so every function here first centres and rescales the
vertices (:func:`normalized_positions`): a mesh at 1e-30 or 1e30, or translated by 1e6, gives
the same normals as the original (to rounding). Weighted vertex normals and crease-aware
corner normals come from libigl (``igl.per_vertex_normals``, ``igl.per_corner_normals``),
imported inside the functions; only valid faces (finite, non-zero area, no repeated index)
are passed to it.

Degenerate-face policy: a degenerate face contributes to no vertex normal; its corners get
the normals of their vertices. A vertex with no valid incident face (isolated, only
degenerate faces, a non-finite position, or incident face normals that cancel exactly) has a
NaN normal, so a face using it has NaN corners and undefined (+inf) criteria: it normalizes.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .threads import fill_rows
from .geometry import finite_rows, index_dtype

__all__ = [
    "WEIGHTINGS", "PreparedMesh", "prepare", "unit_rows", "normalized_positions",
    "face_normals", "vertex_normals", "corner_angle", "corner_angle_numpy",
    "triangle_angles_numpy",
    "corner_normals_from_vertices", "crease_corner_normals",
]

#: Vertex-normal weightings (libigl names).
WEIGHTINGS = ("area", "angle", "uniform")


def unit_rows(vectors) -> tuple[np.ndarray, np.ndarray]:
    """Rows made unit length without overflow or underflow.

    Parameters
    ----------
    vectors : (N, 3) float array

    Returns
    -------
    unit : (N, 3) float64
        ``v / |v|`` (scaled by ``max|v_k|`` first, so 1e-200 or 1e200 long rows are fine);
        NaN rows where the input row is zero or not finite.
    ok : (N,) bool
        Rows that could be made unit.
    """
    v = np.asarray(vectors, dtype=np.float64).reshape(-1, 3)
    with np.errstate(all="ignore"):
        m = np.abs(v).max(axis=1) if len(v) else np.zeros(0)
        ok = finite_rows(v) & (m > 0)
        w = v / np.where(ok, m, 1.0)[:, None]
        n = np.sqrt((w * w).sum(axis=1))
        unit = w / n[:, None]
    unit[~ok] = np.nan
    return unit, ok


def normalized_positions(vertices) -> np.ndarray:
    """Vertices centred on the bounding box of the finite ones and scaled to about unit size.

    The scale is a power of two (exact), so uniformly scaled copies give bit-identical
    results. Non-finite vertices are kept as they are (NaN / inf). The numpy reference of
    what :func:`prepare` computes in one compiled pass (its non-finite rows set to 0).

    Parameters
    ----------
    vertices : (V, 3) float array

    Returns
    -------
    (V, 3) float64
    """
    v = np.asarray(vertices, dtype=np.float64)
    if len(v) == 0:
        return v.copy()
    lo, hi = v.min(axis=0), v.max(axis=0)
    if np.isfinite(lo).all() and np.isfinite(hi).all():                                    # the usual case: no boolean copies
        finite = None
    else:
        finite = np.isfinite(v).all(axis=1)
        if not finite.any():
            return v.copy()
        lo = v[finite].min(axis=0)
        hi = v[finite].max(axis=0)
    center = lo * 0.5 + hi * 0.5                      # no overflow at 1e308
    out = v - center
    if finite is None:
        extent = float(np.maximum(hi - center, center - lo).max())
    else:
        extent = float(np.abs(out[finite]).max())
    if extent > 0 and np.isfinite(extent):
        out = np.ldexp(out, -int(np.frexp(extent)[1]))   # |out| < 1, exact power of two
    return out


class PreparedMesh(NamedTuple):
    """Positions and faces ready for libigl: see :func:`prepare`."""

    positions: np.ndarray    #: (V, 3) float64, normalized, non-finite rows set to 0
    faces: np.ndarray        #: (F, 3) int32 or int64 (:func:`~.geometry.index_dtype`)
    valid: np.ndarray        #: (F,) bool, faces passed to libigl


def prepare(vertices, faces) -> PreparedMesh:
    """Normalize positions and find the valid faces once (shared by the functions below).

    A face is valid when its three indices differ, its corners are finite and the cross
    product of its edges (after :func:`normalized_positions`) is not zero.
    """
    v, finite = _prepared_positions(vertices)
    f = np.asarray(faces)
    f = np.ascontiguousarray(f.astype(index_dtype(f), copy=False).reshape(-1, 3))
    if len(f) == 0:
        return PreparedMesh(v, f, np.zeros(0, dtype=bool))
    return PreparedMesh(v, f, _valid_faces(v, finite, f))


_BBOX_KERNEL = None


def _prepared_positions(vertices) -> tuple[np.ndarray, np.ndarray]:
    """``where(finite, normalized_positions(v), 0)`` and ``finite``, the bounding box of the
    finite rows found in one compiled pass (numpy's ``min(axis=0)`` on (V, 3) and the
    boolean copies took ~0.5 s at 2.5M vertices; this takes ~0.06 s). Same values as the
    reference (tested)."""
    global _BBOX_KERNEL
    if _BBOX_KERNEL is None:
        import numba as nb

        @nb.njit(cache=True, nogil=True)
        def kernel(v, finite, lo, hi):  # pragma: no cover - compiled
            n = 0
            for i in range(v.shape[0]):
                x, y, z = v[i, 0], v[i, 1], v[i, 2]
                ok = np.isfinite(x) and np.isfinite(y) and np.isfinite(z)
                finite[i] = ok
                if ok:
                    n += 1
                    lo[0] = min(lo[0], x)
                    lo[1] = min(lo[1], y)
                    lo[2] = min(lo[2], z)
                    hi[0] = max(hi[0], x)
                    hi[1] = max(hi[1], y)
                    hi[2] = max(hi[2], z)
            return n
        _BBOX_KERNEL = kernel
    v = np.ascontiguousarray(vertices, dtype=np.float64).reshape(-1, 3)
    finite = np.empty(len(v), dtype=np.bool_)
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    n_finite = (int(_jit().call(len(v), _BBOX_KERNEL, _bbox_numpy, v, finite, lo, hi))
                if len(v) else 0)
    if n_finite == 0:
        return np.zeros_like(v), finite
    center = lo * 0.5 + hi * 0.5                      # as normalized_positions
    extent = float(np.maximum(hi - center, center - lo).max())   # = max |out| of finite rows
    shift = -int(np.frexp(extent)[1]) if extent > 0 and np.isfinite(extent) else None
    out = np.empty_like(v)

    def work(lo_, hi_):                 # the new rows filled on the kernel threads
        with np.errstate(invalid="ignore", over="ignore"):
            np.subtract(v[lo_:hi_], center, out=out[lo_:hi_])
            if shift is not None:
                np.ldexp(out[lo_:hi_], shift, out=out[lo_:hi_])

    fill_rows(work, len(v))
    if n_finite < len(v):
        out[~finite] = 0.0
    return out, finite


def _jit():
    """:mod:`meshtool.kernels.jit` (imports numba: not at the CLI's start)."""
    from . import jit
    return jit


def _first_zero(col, value):
    """``value``, or where it is a zero, the first zero of ``col`` (its sign): numba's
    ``min``/``max`` keep the first of equal values, numpy's reductions do not say which."""
    if value != 0:
        return value
    return col[np.flatnonzero(col == 0)[0]]


def _bbox_numpy(v, finite, lo, hi) -> int:
    """Numpy stand-in of the bounding-box kernel of :func:`_prepared_positions`, same
    outputs bit for bit (the sign of a zero bound included)."""
    finite[:] = np.isfinite(v).all(axis=1)
    n = int(finite.sum())
    if n:
        w = v if n == len(v) else v[finite]
        for k in range(3):
            lo[k] = _first_zero(w[:, k], w[:, k].min())
            hi[k] = _first_zero(w[:, k], w[:, k].max())
    return n


def _valid_numpy(v, finite, f, out) -> None:
    """Numpy stand-in of the kernel of :func:`_valid_faces` (exact operations: same
    booleans)."""
    with np.errstate(invalid="ignore", over="ignore"):
        out[:] = _valid_faces_reference(v, finite, f)


def _valid_faces_reference(v, finite, f):
    i0, i1, i2 = f[:, 0], f[:, 1], f[:, 2]
    valid = (i0 != i1) & (i1 != i2) & (i0 != i2) & finite[i0] & finite[i1] & finite[i2]
    c = edge_cross(v, f)[2]
    return valid & ((c[:, 0] != 0) | (c[:, 1] != 0) | (c[:, 2] != 0))


_VALID_KERNEL = None


def _valid_faces(v, finite, f):
    """(F,) bool: distinct indices, finite corners, non-zero edge cross product (compiled)."""
    global _VALID_KERNEL
    if _VALID_KERNEL is None:
        import numba as nb

        @nb.njit(cache=True, nogil=True)
        def kernel(v, finite, f, out):  # pragma: no cover - compiled
            for i in range(f.shape[0]):
                a, b, c = f[i, 0], f[i, 1], f[i, 2]
                ok = a != b and b != c and a != c and finite[a] and finite[b] and finite[c]
                if ok:
                    e1x = v[b, 0] - v[a, 0]
                    e1y = v[b, 1] - v[a, 1]
                    e1z = v[b, 2] - v[a, 2]
                    e2x = v[c, 0] - v[a, 0]
                    e2y = v[c, 1] - v[a, 1]
                    e2z = v[c, 2] - v[a, 2]
                    cx = e1y * e2z - e1z * e2y
                    cy = e1z * e2x - e1x * e2z
                    cz = e1x * e2y - e1y * e2x
                    ok = cx != 0 or cy != 0 or cz != 0
                out[i] = ok
        _VALID_KERNEL = kernel
    out = np.empty(len(f), dtype=np.bool_)
    finite = np.ascontiguousarray(finite)
    kernel, jit = _VALID_KERNEL, _jit()
    jit.run_ranges(lambda lo, hi: jit.call(hi - lo, kernel, _valid_numpy, v, finite, f[lo:hi],
                                           out[lo:hi]), len(f))
    return out


def edge_cross(v, f):
    """Edges ``x = b - a``, ``y = c - a`` and ``n = x cross y`` of every face, as the
    compiled kernels evaluate them: (x, y, n) of (F, 3) float64."""
    a = v[f[:, 0]]
    x = v[f[:, 1]] - a
    y = v[f[:, 2]] - a
    n = np.empty_like(x)
    n[:, 0] = x[:, 1] * y[:, 2] - x[:, 2] * y[:, 1]
    n[:, 1] = x[:, 2] * y[:, 0] - x[:, 0] * y[:, 2]
    n[:, 2] = x[:, 0] * y[:, 1] - x[:, 1] * y[:, 0]
    return x, y, n


def face_normals(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals (right-hand rule over the corner order) and which faces are valid.

    Parameters
    ----------
    vertices : (V, 3) float array
    faces : (F, 3) int array

    Returns
    -------
    normals : (F, 3) float64
        NaN rows for invalid faces.
    valid : (F,) bool
        See :func:`prepare`: distinct indices, finite corners, non-zero cross product.
    """
    prep = prepare(vertices, faces)
    if len(prep.faces) == 0:
        return np.zeros((0, 3)), prep.valid
    n, ok = unit_rows(edge_cross(prep.positions, prep.faces)[2])
    valid = prep.valid & ok
    n[~valid] = np.nan
    return n, valid


def _igl_weighting(weighting):
    import igl
    return {"area": igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA,
            "angle": igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE,
            "uniform": igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_UNIFORM}[weighting]


def vertex_normals_igl(vertices, faces, weighting: str = "angle", *,
                       prep: PreparedMesh | None = None) -> np.ndarray:
    """Reference of :func:`vertex_normals` through libigl's ``per_vertex_normals``.

    Same contract as :func:`vertex_normals` (valid faces only, NaN for vertices without one);
    the tests hold the compiled kernel to it.
    """
    import igl
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
    v, f, valid = prep if prep is not None else prepare(vertices, faces)
    out = np.full(v.shape, np.nan)
    fv = np.ascontiguousarray(f[valid])
    if len(fv) == 0:
        return out
    with np.errstate(all="ignore"):
        n = igl.per_vertex_normals(v, fv, _igl_weighting(weighting))
    used = np.zeros(len(v), dtype=bool)
    used[fv.ravel()] = True
    unit, ok = unit_rows(n)
    keep = used & ok
    out[keep] = unit[keep]
    return out


_VN_KERNEL = None


def _vertex_normal_kernel():
    """numba kernel: weighted sums of unit face normals at the vertices, then unit length.

    Face normal: cross(b - a, c - a) made unit (libigl ``per_face_normals``). Weights: area =
    |cross| (libigl's double area), angle = the corner angle as atan2(|x cross y|, x . y) of
    the two edges at the corner (:func:`corner_angle`; libigl's ``internal_angles`` uses the
    law of cosines, which loses digits on sliver triangles), uniform = 1. Only faces with
    ``valid`` count; a vertex whose sum is zero or not finite gets NaN.
    """
    global _VN_KERNEL, _vn_angle
    if _VN_KERNEL is None:
        import numba as nb
        _vn_angle = _corner_angle_compiled()

        @nb.njit(cache=True, nogil=True)
        def kernel(v, f, valid, mode, lo, hi, out):  # pragma: no cover - compiled
            # the vertices [lo, hi) only: every face in file order, its corners in that range
            # accumulated (so each vertex sums its faces in face order, whatever the range),
            # in out[lo:hi] itself (no second (V, 3) array), then made unit there
            nv = hi - lo
            acc = out[lo:hi]
            acc[:] = 0.0
            used = np.zeros(nv, dtype=np.bool_)
            for i in range(f.shape[0]):
                ia, ib, ic = f[i, 0], f[i, 1], f[i, 2]
                ina = lo <= ia < hi
                inb = lo <= ib < hi
                inc = lo <= ic < hi
                if not (ina or inb or inc) or not valid[i]:
                    continue
                e1x = v[ib, 0] - v[ia, 0]
                e1y = v[ib, 1] - v[ia, 1]
                e1z = v[ib, 2] - v[ia, 2]
                e2x = v[ic, 0] - v[ia, 0]
                e2y = v[ic, 1] - v[ia, 1]
                e2z = v[ic, 2] - v[ia, 2]
                nx = e1y * e2z - e1z * e2y
                ny = e1z * e2x - e1x * e2z
                nz = e1x * e2y - e1y * e2x
                ln = np.sqrt(nx * nx + ny * ny + nz * nz)
                if not (ln > 0.0) or not np.isfinite(ln):
                    continue
                nx /= ln
                ny /= ln
                nz /= ln
                e3x = v[ic, 0] - v[ib, 0]
                e3y = v[ic, 1] - v[ib, 1]
                e3z = v[ic, 2] - v[ib, 2]
                if mode == 1:            # angle: atan2(|x cross y|, x . y), accurate for slivers
                    # every corner's |cross| is the face's 2 * area (ln); the largest angle
                    # (the smallest dot product) is pi minus the other two (triangle_angles)
                    d0 = e1x * e2x + e1y * e2y + e1z * e2z
                    d1 = -(e1x * e3x + e1y * e3y + e1z * e3z)
                    d2 = e2x * e3x + e2y * e3y + e2z * e3z
                    if d0 <= d1 and d0 <= d2:
                        w1 = _vn_angle(ln, d1)
                        w2 = _vn_angle(ln, d2)
                        w0 = (_PI - (w1 + w2)) + 2.0 * _MOREBITS
                    elif d1 <= d2:
                        w0 = _vn_angle(ln, d0)
                        w2 = _vn_angle(ln, d2)
                        w1 = (_PI - (w0 + w2)) + 2.0 * _MOREBITS
                    else:
                        w0 = _vn_angle(ln, d0)
                        w1 = _vn_angle(ln, d1)
                        w2 = (_PI - (w0 + w1)) + 2.0 * _MOREBITS
                for k in range(3):
                    if k == 0:
                        if not ina:
                            continue
                        t = ia - lo
                    elif k == 1:
                        if not inb:
                            continue
                        t = ib - lo
                    else:
                        if not inc:
                            continue
                        t = ic - lo
                    if mode == 0:        # area
                        w = ln
                    elif mode == 1:      # the corner's angle, from above
                        w = w0 if k == 0 else (w1 if k == 1 else w2)
                    else:                # uniform
                        w = 1.0
                    acc[t, 0] += w * nx
                    acc[t, 1] += w * ny
                    acc[t, 2] += w * nz
                    used[t] = True
            for t in range(nv):
                x, y, z = acc[t, 0], acc[t, 1], acc[t, 2]
                m = max(abs(x), abs(y), abs(z))
                if used[t] and m > 0.0 and np.isfinite(m):
                    x /= m
                    y /= m
                    z /= m
                    ln = np.sqrt(x * x + y * y + z * z)
                    acc[t, 0] = x / ln
                    acc[t, 1] = y / ln
                    acc[t, 2] = z / ln
                else:
                    acc[t, 0] = np.nan
                    acc[t, 1] = np.nan
                    acc[t, 2] = np.nan
        _VN_KERNEL = kernel
    return _VN_KERNEL


def vertex_normals(vertices, faces, weighting: str = "angle", *,
                   prep: PreparedMesh | None = None) -> np.ndarray:
    """Unit per-vertex normals, weighted over the valid incident faces.

    A compiled kernel (numba) that computes what libigl's ``per_vertex_normals`` computes
    (:func:`vertex_normals_igl`; the tests hold the two together, and both to a numpy
    reference, within rounding times the conditioning of each vertex's sum), with corner
    angles evaluated without the law of cosines' loss on slivers. About 4x faster than the
    libigl call plus its unit-length pass at 1.3M faces.

    Parameters
    ----------
    vertices : (V, 3) float array
    faces : (F, 3) int array
    weighting : {"area", "angle", "uniform"}
        ``area``: face normals weighted by area; ``angle``: by the corner angle at the vertex
        (Thuermer & Wuethrich); ``uniform``: unweighted.
    prep : PreparedMesh, optional
        :func:`prepare` of the same vertices and faces (saves recomputing it).

    Returns
    -------
    (V, 3) float64
        NaN for vertices with no valid incident face (see the module's degenerate policy).
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {WEIGHTINGS}, got {weighting!r}")
    v, f, valid = prep if prep is not None else prepare(vertices, faces)
    out = np.empty(v.shape)
    jit = _jit()
    kernel, mode = _vertex_normal_kernel(), WEIGHTINGS.index(weighting)
    if jit.cold(len(f), kernel, v, f, valid, mode, 0, len(v), out):
        _vertex_normals_numpy(v, f, valid, mode, out)
        return out
    # one vertex range per kernel thread: each reads every face and sums only its vertices'
    # corners, in face order, so any split gives the serial sums bit for bit (faces that
    # touch two ranges are evaluated by both)
    jit.run_ranges(lambda lo, hi: kernel(v, f, valid, mode, lo, hi, out), len(v),
                   jit.get_num_threads() if len(f) >= PARALLEL_FACES else 1)
    return out


#: From this many faces :func:`vertex_normals` splits the vertices over the kernel threads.
PARALLEL_FACES = 1 << 18


# Corner angles: atan2(s, c) for s = |x cross y| > 0 and c = x . y, as Cephes' ``atan``
# evaluates it (S. L. Moshier, atan.c: reduction to |u| <= 0.66, then a (4, 5) rational
# minimax in u^2). Within 1 ulp of the correctly rounded angle (tested on dense samples
# against the C library's ``atan2``), and about 2x cheaper than that call inside the kernels:
# its branches are on the ratio, not on special cases. A pure function of two floats, so the
# compiled kernels (:func:`_corner_angle_compiled`) and the numpy stand-ins
# (:func:`corner_angle_numpy`) give the same bits.
_P0, _P1, _P2, _P3, _P4 = (-8.750608600031904122785e-1, -1.615753718733365076637e1,
                            -7.500855792314704667340e1, -1.228866684490136173410e2,
                            -6.485021904942025371773e1)
_Q0, _Q1, _Q2, _Q3, _Q4 = (2.485846490142306297962e1, 1.650270098316988542046e2,
                           4.328810604912902668951e2, 4.853903996359136964868e2,
                           1.945506571482613964425e2)
_MOREBITS = 6.123233995736765886130e-17      # pi/2 - float(pi/2)
_T3P8 = 2.41421356237309504880               # tan(3 pi / 8)
_PIO2 = 1.57079632679489661923
_PIO4 = 7.85398163397448309616e-1
_PI = 3.14159265358979323846


def corner_angle(s, c):
    """The angle between two edges, ``atan2(s, c)``, for one pair of floats.

    Parameters
    ----------
    s : float
        ``|x cross y|`` of the edges, > 0 and finite.
    c : float
        ``x . y``, finite; ``|s|`` and ``|c|`` below 1e300 (the kernels pass normalized
        positions: both below 8).

    Returns
    -------
    float
        In (0, pi), within 1 ulp of the correctly rounded ``atan2(s, c)``. Compiled as
        :func:`_corner_angle_compiled`; :func:`corner_angle_numpy` is the array form.
    """
    a = abs(c)
    if s > _T3P8 * a:                 # angle near pi/2: atan(t) = pi/2 - atan(1/t)
        u = -a / s
        base = _PIO2
        extra = _MOREBITS
    elif s <= 0.66 * a:               # near 0 (or pi)
        u = s / a
        base = 0.0
        extra = 0.0
    else:                             # atan(t) = pi/4 + atan((t - 1) / (t + 1))
        u = (s - a) / (s + a)
        base = _PIO4
        extra = 0.5 * _MOREBITS
    z = u * u
    p = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
    q = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
    r = base + ((u * (z * p / q) + u) + extra)
    if c < 0.0:
        r = (_PI - r) + 2.0 * _MOREBITS
    return r


def corner_angle_numpy(s, c) -> np.ndarray:
    """:func:`corner_angle` of float64 arrays, elementwise, the compiled kernels' bits."""
    s = np.asarray(s, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64)
    a = np.abs(c)
    with np.errstate(all="ignore"):
        near_right = s > _T3P8 * a
        small = ~near_right & (s <= 0.66 * a)
        u = np.where(near_right, -a / s, np.where(small, s / a, (s - a) / (s + a)))
        base = np.where(near_right, _PIO2, np.where(small, 0.0, _PIO4))
        extra = np.where(near_right, _MOREBITS, np.where(small, 0.0, 0.5 * _MOREBITS))
        z = u * u
        p = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
        q = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
        r = base + ((u * (z * p / q) + u) + extra)
        return np.where(c < 0.0, (_PI - r) + 2.0 * _MOREBITS, r)


def triangle_angles_numpy(s, d0, d1, d2) -> np.ndarray:
    """(N, 3) corner angles of triangles as the vertex-normal kernel computes them: the two
    smaller ones by :func:`corner_angle` (``atan2(s, d_k)``, ``s`` the doubled area, ``d_k``
    the dot product of the corner's two edges), the largest (at the smallest ``d_k``, the
    first of equal ones) as pi minus their sum. The largest is at least about pi/3, so that
    difference loses nothing: within 4 ulp of the correctly rounded angle (tested), one
    ``atan`` fewer a face."""
    d = np.stack([np.asarray(d0, dtype=np.float64), np.asarray(d1, dtype=np.float64),
                  np.asarray(d2, dtype=np.float64)], axis=1)
    big = np.where((d[:, 0] <= d[:, 1]) & (d[:, 0] <= d[:, 2]), 0,
                   np.where(d[:, 1] <= d[:, 2], 1, 2))
    s = np.asarray(s, dtype=np.float64)
    out = np.empty_like(d)
    rows = np.arange(len(d))
    first, second = np.where(big == 0, 1, 0), np.where(big == 2, 1, 2)
    a = corner_angle_numpy(s, d[rows, first])
    b = corner_angle_numpy(s, d[rows, second])
    out[rows, first] = a
    out[rows, second] = b
    out[rows, big] = (_PI - (a + b)) + 2.0 * _MOREBITS
    return out


_ANGLE_COMPILED = None


def _corner_angle_compiled():
    """:func:`corner_angle` compiled (inlined into the kernels that call it).

    The kernels call it through a module global. numba's disk cache of a kernel in another
    file does not see a change of this function: the stand-in tests (compiled against numpy,
    bit for bit) fail on such a stale cache."""
    global _ANGLE_COMPILED
    if _ANGLE_COMPILED is None:
        import numba as nb
        _ANGLE_COMPILED = nb.njit(cache=True, nogil=True, inline="always")(corner_angle)
    return _ANGLE_COMPILED


def unit_sums(x, y, z, use) -> np.ndarray:
    """(N, 3): the rows (x, y, z) scaled by their largest component and made unit length,
    as the compiled kernels do it; NaN rows where ``use`` is False or that largest component
    is zero or not finite."""
    with np.errstate(all="ignore"):
        m = np.maximum(np.maximum(np.abs(x), np.abs(y)), np.abs(z))
        ok = use & (m > 0.0) & np.isfinite(m)
        m = np.where(ok, m, 1.0)
        x, y, z = x / m, y / m, z / m
        ln = np.sqrt((x * x + y * y) + z * z)
        out = np.stack([x / ln, y / ln, z / ln], axis=1)
    out[~ok] = np.nan
    return out


def _vertex_normals_numpy(v, f, valid, mode, out) -> None:
    """Numpy stand-in of :func:`_vertex_normal_kernel`, bit for bit: the same products and
    quotients, the weighted normals accumulated with ``np.add.at`` in the kernel's order
    (face by face, corners a, b, c), the angles from :func:`corner_angle_numpy`."""
    with np.errstate(all="ignore"):
        x, y, n = edge_cross(v, f)
        ln = np.sqrt((n[:, 0] * n[:, 0] + n[:, 1] * n[:, 1]) + n[:, 2] * n[:, 2])
        keep = valid & (ln > 0.0) & np.isfinite(ln)
        x, y, n, ln, fk = x[keep], y[keep], n[keep], ln[keep], f[keep]
        n = n / ln[:, None]
        if mode == 0:
            w = np.repeat(ln[:, None], 3, axis=1)
        elif mode == 1:
            z = v[fk[:, 2]] - v[fk[:, 1]]
            w = triangle_angles_numpy(
                ln, (x[:, 0] * y[:, 0] + x[:, 1] * y[:, 1]) + x[:, 2] * y[:, 2],
                -((x[:, 0] * z[:, 0] + x[:, 1] * z[:, 1]) + x[:, 2] * z[:, 2]),
                (y[:, 0] * z[:, 0] + y[:, 1] * z[:, 1]) + y[:, 2] * z[:, 2])
        else:
            w = np.ones((len(fk), 3))
        acc = np.zeros((len(v), 3))
        np.add.at(acc, fk.reshape(-1), (w[:, :, None] * n[:, None, :]).reshape(-1, 3))
    used = np.zeros(len(v), dtype=bool)
    used[fk.reshape(-1)] = True
    out[:] = unit_sums(acc[:, 0], acc[:, 1], acc[:, 2], used)


def corner_normals_from_vertices(vertex_normals, faces) -> np.ndarray:
    """Corner normals gathered from vertex normals: ``vertex_normals[faces]``, (F, 3, 3)."""
    f = np.asarray(faces, dtype=np.int64)
    # np.take over the flat index list is ~3x faster than fancy indexing with (F, 3)
    return np.take(np.asarray(vertex_normals, dtype=np.float64), f.ravel(), axis=0).reshape(
        f.shape[0], 3, 3)


def crease_corner_normals(vertices, faces, crease_angle_deg: float,
                          fallback_vertex_normals=None, *,
                          prep: PreparedMesh | None = None) -> np.ndarray:
    """Crease-aware corner normals (libigl ``per_corner_normals``).

    At corner ``k`` of face ``f`` the normal is the area-weighted average of the normals of
    the faces around that vertex whose normal is within ``crease_angle_deg`` of face ``f``'s
    normal, so normals split at edges sharper than the crease angle.

    Parameters
    ----------
    vertices : (V, 3) float array
    faces : (F, 3) int array
    crease_angle_deg : float in (0, 180]
    fallback_vertex_normals : (V, 3) float array, optional
        Normals for the corners of degenerate faces (else NaN).
    prep : PreparedMesh, optional
        :func:`prepare` of the same vertices and faces.

    Returns
    -------
    (F, 3, 3) float64
        ``[face, corner, xyz]`` unit normals (libigl's ``CN.row(3 f + k)``).
    """
    import igl
    v, f, valid = prep if prep is not None else prepare(vertices, faces)
    out = np.full((len(f), 3, 3), np.nan)
    if fallback_vertex_normals is not None and len(f):
        out[~valid] = corner_normals_from_vertices(fallback_vertex_normals, f[~valid])
    fv = np.ascontiguousarray(f[valid])
    if len(fv) == 0:
        return out
    with np.errstate(all="ignore"):
        cn = igl.per_corner_normals(v, fv, float(crease_angle_deg))
    unit, _ = unit_rows(cn)
    out[valid] = unit.reshape(-1, 3, 3)
    return out
