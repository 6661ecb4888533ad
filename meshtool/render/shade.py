"""Compiled per-pixel shading of a rasterized coverage with one normalization method.

Blinn-Phong as in :mod:`meshtool.scene`::

    I = ambient kd + sum_lights intensity (kd max(N.L, 0) + ks max(N.H, 0)^n)

evaluated in the dtype of the corner normals (float32 like a GPU, or float64). Only the
terms the scene has are evaluated: without a specular material no half vector and no power
is computed; without point lights (and without specular under a perspective camera) the
fragment's world position is never interpolated and the light vectors are the constant
``L = -direction``. Method codes follow :data:`meshtool.kernels.shading.METHODS`.

``tiered`` reads each face's method from a per-face code array (:func:`tier_codes`: a scale
method's code per face) and shades the face with exactly the arithmetic of that method, so
a tiered image equals, face by face, the image of each class's method.

Cold start (docs/numerics.md): while :func:`_shade` or :func:`_diffuse_pair` is not compiled
(neither in memory nor in numba's disk cache) and fewer than ``jit.COLD_FACES`` pixels are
covered, :func:`_shade_numpy` / :func:`_diffuse_pair_numpy` give the same numbers bit for bit
instead of compiling (the specular power from the C library, :func:`libm_pow`, as the
compiled code calls it; ``slerp`` has no stand-in: it compiles).
"""

from __future__ import annotations

import numpy as np
from meshtool.kernels import jit
from numba import njit, prange

from .raster import readonly as _ro

__all__ = ["shade", "diffuse_pair", "METHOD_CODE", "tier_codes", "TIER_CODE_METHODS",
           "libm_pow"]

EXACT, RSQRT, TAYLOR, NEWTON, SLERP, NONE, ADAPTIVE, TIERED = range(8)
METHOD_CODE = {"exact": EXACT, "rsqrt": RSQRT, "taylor": TAYLOR, "newton": NEWTON,
               "slerp": SLERP, "none": NONE, "adaptive": ADAPTIVE, "tiered": TIERED}
#: Methods a face of ``tiered`` may be shaded with (those that scale N; their code per face).
TIER_CODE_METHODS = ("exact", "rsqrt", "taylor", "newton", "none")
_NO_CODES = np.zeros(1, np.int8)


@njit(cache=True, inline="always")
def _slerp(ax, ay, az, bx, by, bz, t, one, tiny, two):
    dx = ax - bx
    dy = ay - by
    dz = az - bz
    sx = ax + bx
    sy = ay + by
    sz = az + bz
    lm = np.sqrt(dx * dx + dy * dy + dz * dz)
    lp = np.sqrt(sx * sx + sy * sy + sz * sz)
    theta = two * np.arctan2(lm, lp)
    s = np.sin(theta)
    if s < tiny:
        wa = one - t
        wb = t
    else:
        wa = np.sin((one - t) * theta) / s
        wb = np.sin(t * theta) / s
    return wa * ax + wb * bx, wa * ay + wb * by, wa * az + wb * bz


@njit(cache=True, inline="always")
def normal_at(method, cn, f, l0, l1, l2, flag, k):
    """Shading normal of a fragment: interpolate corner normals of face f, apply the method.

    ``k`` holds constants in the working dtype: [0.5, 0.375, 1, 3, 1e-6, 2, 0].
    """
    if method == SLERP:
        s01 = l0 + l1
        if s01 <= k[6]:
            return cn[f, 2, 0], cn[f, 2, 1], cn[f, 2, 2]
        t = l1 / s01
        ax, ay, az = _slerp(cn[f, 0, 0], cn[f, 0, 1], cn[f, 0, 2],
                            cn[f, 1, 0], cn[f, 1, 1], cn[f, 1, 2], t, k[2], k[4], k[5])
        return _slerp(ax, ay, az, cn[f, 2, 0], cn[f, 2, 1], cn[f, 2, 2], l2, k[2], k[4], k[5])
    nx = l0 * cn[f, 0, 0] + l1 * cn[f, 1, 0] + l2 * cn[f, 2, 0]
    ny = l0 * cn[f, 0, 1] + l1 * cn[f, 1, 1] + l2 * cn[f, 2, 1]
    nz = l0 * cn[f, 0, 2] + l1 * cn[f, 1, 2] + l2 * cn[f, 2, 2]
    if method == NONE or (method == ADAPTIVE and not flag):
        return nx, ny, nz
    x = nx * nx + ny * ny + nz * nz
    if method == EXACT or method == ADAPTIVE:
        s = np.sqrt(x)
        if s > k[6]:
            return nx / s, ny / s, nz / s
        return nx, ny, nz
    if method == RSQRT:
        r = k[2] / np.sqrt(x)
    elif method == TAYLOR:
        d = x - k[2]
        r = k[2] - d * k[0] + k[1] * (d * d)
    else:  # NEWTON
        r = (k[3] - x) * k[0]
    return nx * r, ny * r, nz * r


@njit(cache=True, inline="always")
def _position(vertices, faces, f, l0, l1, l2):
    """Interpolated position of a fragment of face f (barycentrics l0, l1, l2)."""
    a = faces[f, 0]
    b = faces[f, 1]
    e = faces[f, 2]
    return (l0 * vertices[a, 0] + l1 * vertices[b, 0] + l2 * vertices[e, 0],
            l0 * vertices[a, 1] + l1 * vertices[b, 1] + l2 * vertices[e, 1],
            l0 * vertices[a, 2] + l1 * vertices[b, 2] + l2 * vertices[e, 2])


@njit(cache=True, inline="always")
def _light(j, dir_l, dir_i, pt_pos, pt_i, px, py, pz):
    """Unit vector toward light j and its intensity: directional lights first, then point
    lights (toward their position from the fragment at px, py, pz)."""
    n_dir = dir_l.shape[0]
    if j < n_dir:
        return dir_l[j, 0], dir_l[j, 1], dir_l[j, 2], dir_i[j]
    q = j - n_dir
    lx = pt_pos[q, 0] - px
    ly = pt_pos[q, 1] - py
    lz = pt_pos[q, 2] - pz
    ll = np.sqrt(lx * lx + ly * ly + lz * lz)
    return lx / ll, ly / ll, lz / ll, pt_i[q]


@njit(cache=True, parallel=True)
def _shade(face_id, bary, cn, vertices, faces, method, flags, codes, kd, ks, shin, ambient,
           dir_l, dir_i, pt_pos, pt_i, eye, view, ortho, has_spec, k, out):
    h, w = face_id.shape
    n_dir = dir_l.shape[0]
    n_pt = pt_pos.shape[0]
    need_pos = n_pt > 0 or (has_spec and not ortho)
    zero = k[6]
    for r in prange(h):
        for c in range(w):
            f = face_id[r, c]
            if f < 0:
                continue
            l0 = bary[r, c, 0]
            l1 = bary[r, c, 1]
            l2 = bary[r, c, 2]
            m = codes[f] if method == TIERED else method
            nx, ny, nz = normal_at(m, cn, f, l0, l1, l2, flags[f], k)
            kdf = kd[f]
            ksf = ks[f]
            acc = ambient * kdf
            px = zero
            py = zero
            pz = zero
            if need_pos:
                px, py, pz = _position(vertices, faces, f, l0, l1, l2)
            vx = view[0]
            vy = view[1]
            vz = view[2]
            if has_spec and not ortho:
                vx = eye[0] - px
                vy = eye[1] - py
                vz = eye[2] - pz
                vl = np.sqrt(vx * vx + vy * vy + vz * vz)
                vx /= vl
                vy /= vl
                vz /= vl
            for j in range(n_dir + n_pt):
                lx, ly, lz, li = _light(j, dir_l, dir_i, pt_pos, pt_i, px, py, pz)
                d = nx * lx + ny * ly + nz * lz
                if d > zero:
                    acc += li * (kdf * d)
                if has_spec and ksf > zero:
                    hx = lx + vx
                    hy = ly + vy
                    hz = lz + vz
                    hl = np.sqrt(hx * hx + hy * hy + hz * hz)
                    if hl > zero:
                        sp = (nx * hx + ny * hy + nz * hz) / hl
                        if sp > zero:
                            acc += li * (ksf * sp ** shin[f])
            out[r, c] = acc


@njit(cache=True, parallel=True)
def _diffuse_pair(face_id, bary, cn, vertices, faces, method, codes, kd, dir_l, dir_i, pt_pos,
                  pt_i, k, d_exact, d_none, d_abs):
    h, w = face_id.shape
    n_dir = dir_l.shape[0]
    n_pt = pt_pos.shape[0]
    zero = k[6]
    for r in prange(h):
        for c in range(w):
            f = face_id[r, c]
            if f < 0:
                continue
            l0 = bary[r, c, 0]
            l1 = bary[r, c, 1]
            l2 = bary[r, c, 2]
            m = codes[f] if method == TIERED else method
            mx, my, mz = normal_at(m, cn, f, l0, l1, l2, False, k)
            ex, ey, ez = normal_at(EXACT, cn, f, l0, l1, l2, True, k)
            px = zero
            py = zero
            pz = zero
            if n_pt > 0:
                px, py, pz = _position(vertices, faces, f, l0, l1, l2)
            se = zero
            sn = zero
            sa = zero
            for j in range(n_dir + n_pt):
                lx, ly, lz, li = _light(j, dir_l, dir_i, pt_pos, pt_i, px, py, pz)
                de = ex * lx + ey * ly + ez * lz
                if de > zero:
                    se += li * (kd[f] * de)
                    sa += li * (kd[f] * (abs(ex * lx) + abs(ey * ly) + abs(ez * lz)))
                dn = mx * lx + my * ly + mz * lz
                if dn > zero:
                    sn += li * (kd[f] * dn)
            d_exact[r, c] = se
            d_none[r, c] = sn
            d_abs[r, c] = sa


# ----------------------------------------------------------------------------- stand-ins
# numpy versions of _shade and _diffuse_pair for a cold start, bit for bit: the same operations
# in the same order and dtype (no FMA: numba compiles without fastmath), each pixel's branch
# as a selection, sqrt and division exact in both, the power from the C library.

_POW = {}


def libm_pow(dtype):
    """Elementwise ``pow`` of the C library for ``dtype`` (``powf`` for float32), as numba's
    compiled ``x ** y`` calls it, or None where the library cannot be loaded.

    numpy's ``power`` is a SIMD approximation (AVX-512 here) that differs in the last bit
    (16 % of float32 and 5 % of float64 arguments in [0, 1) to powers 1 .. 128, measured);
    ``math.pow`` in float64 then rounded is not ``powf`` either (0.08 %). One ctypes call
    per element: the stand-ins run only on small images.
    """
    dt = np.dtype(dtype)
    if dt not in _POW:
        try:
            import ctypes
            name = "powf" if dt == np.float32 else "pow"
            try:        # the process's own symbol, the one numba's compiled code resolves
                fn = getattr(ctypes.CDLL(None), name)
            except (OSError, AttributeError):  # pragma: no cover - libm not in the process
                import ctypes.util
                fn = getattr(ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6"), name)
            c = ctypes.c_float if dt == np.float32 else ctypes.c_double
            fn.restype, fn.argtypes = c, [c, c]
            ufunc = np.frompyfunc(fn, 2, 1)
            _POW[dt] = lambda x, y: (ufunc(x, y).astype(dt) if np.size(x)
                                     else np.zeros(np.shape(x), dt))
        except (OSError, AttributeError, TypeError):  # pragma: no cover - no C library
            _POW[dt] = None
    return _POW[dt]


def _normal_numpy(method, cn, f, l0, l1, l2, flag, k):
    """:func:`normal_at` for fragments of faces ``f``: ``method`` (n,) codes (no SLERP),
    ``flag`` (n,) bool or a bool."""
    nx = l0 * cn[f, 0, 0] + l1 * cn[f, 1, 0] + l2 * cn[f, 2, 0]
    ny = l0 * cn[f, 0, 1] + l1 * cn[f, 1, 1] + l2 * cn[f, 2, 1]
    nz = l0 * cn[f, 0, 2] + l1 * cn[f, 1, 2] + l2 * cn[f, 2, 2]
    m = method
    keep = (m == NONE) | ((m == ADAPTIVE) & ~np.asarray(flag, dtype=bool))
    exact = ~keep & ((m == EXACT) | (m == ADAPTIVE))
    scaled = ~keep & ~exact                    # rsqrt, taylor, else newton (as the kernel)
    x = nx * nx + ny * ny + nz * nz
    s = np.sqrt(x)
    divide = exact & (s > k[6])
    d = x - k[2]
    r = np.where(m == RSQRT, k[2] / np.sqrt(x),
                 np.where(m == TAYLOR, k[2] - d * k[0] + k[1] * (d * d), (k[3] - x) * k[0]))
    return tuple(np.where(divide, c / s, np.where(scaled, c * r, c)) for c in (nx, ny, nz))


def _fragments(face_id, bary, method, codes, flags):
    """Covered pixels (rows, cols), their faces, barycentrics, method codes and flags."""
    rows, cols = np.nonzero(face_id >= 0)
    f = face_id[rows, cols].astype(np.int64)
    b = bary[rows, cols]
    m = codes[f].astype(np.int64) if method == TIERED else np.full(len(f), method, np.int64)
    # flags are read by adaptive only (a caller may pass a placeholder otherwise)
    use = flags is not None and (m == ADAPTIVE).any()
    flag = flags[f] if use else np.zeros(len(f), dtype=bool)
    return rows, cols, f, b[:, 0], b[:, 1], b[:, 2], m, flag


# the kernels' own Python bodies, on arrays of fragments (the same operations in order)
_position_numpy = _position.py_func
_light_numpy = _light.py_func


def _shade_numpy(face_id, bary, cn, vertices, faces, method, flags, codes, kd, ks, shin,
                 ambient, dir_l, dir_i, pt_pos, pt_i, eye, view, ortho, has_spec, k, out):
    """Stand-in of :func:`_shade` (same arguments, same ``out`` bit for bit; no SLERP)."""
    rows, cols, f, l0, l1, l2, m, flag = _fragments(face_id, bary, method, codes, flags)
    n_dir = dir_l.shape[0]
    n_pt = pt_pos.shape[0]
    need_pos = n_pt > 0 or (has_spec and not ortho)
    zero = k[6]
    with np.errstate(all="ignore"):
        nx, ny, nz = _normal_numpy(m, cn, f, l0, l1, l2, flag, k)
        kdf = kd[f]
        ksf = ks[f]
        acc = ambient * kdf
        px = py = pz = zero
        if need_pos:
            px, py, pz = _position_numpy(vertices, faces, f, l0, l1, l2)
        vx, vy, vz = view[0], view[1], view[2]
        if has_spec and not ortho:
            vx = eye[0] - px
            vy = eye[1] - py
            vz = eye[2] - pz
            vl = np.sqrt(vx * vx + vy * vy + vz * vz)
            vx = vx / vl
            vy = vy / vl
            vz = vz / vl
        for j in range(n_dir + n_pt):          # lights: a handful
            lx, ly, lz, li = _light_numpy(j, dir_l, dir_i, pt_pos, pt_i, px, py, pz)
            d = nx * lx + ny * ly + nz * lz
            acc = np.where(d > zero, acc + li * (kdf * d), acc)
            if has_spec:
                hx = lx + vx
                hy = ly + vy
                hz = lz + vz
                hl = np.sqrt(hx * hx + hy * hy + hz * hz)
                sp = (nx * hx + ny * hy + nz * hz) / hl
                lit = np.flatnonzero((ksf > zero) & (hl > zero) & (sp > zero))
                power = libm_pow(sp.dtype)(sp[lit], shin[f[lit]])
                acc[lit] = acc[lit] + li * (ksf[lit] * power)
    out[rows, cols] = acc


def _diffuse_pair_numpy(face_id, bary, cn, vertices, faces, method, codes, kd, dir_l, dir_i,
                        pt_pos, pt_i, k, d_exact, d_none, d_abs):
    """Stand-in of :func:`_diffuse_pair` (same arguments and outputs bit for bit)."""
    rows, cols, f, l0, l1, l2, m, _ = _fragments(face_id, bary, method, codes, None)
    n_dir = dir_l.shape[0]
    n_pt = pt_pos.shape[0]
    zero = k[6]
    with np.errstate(all="ignore"):
        mx, my, mz = _normal_numpy(m, cn, f, l0, l1, l2, False, k)
        ex, ey, ez = _normal_numpy(np.full(len(f), EXACT), cn, f, l0, l1, l2, True, k)
        px = py = pz = zero
        if n_pt > 0:
            px, py, pz = _position_numpy(vertices, faces, f, l0, l1, l2)
        kdf = kd[f]
        se = np.full(len(f), zero)
        sn = np.full(len(f), zero)
        sa = np.full(len(f), zero)
        for j in range(n_dir + n_pt):
            lx, ly, lz, li = _light_numpy(j, dir_l, dir_i, pt_pos, pt_i, px, py, pz)
            de = ex * lx + ey * ly + ez * lz
            lit = de > zero
            se = np.where(lit, se + li * (kdf * de), se)
            sa = np.where(lit, sa + li * (kdf * (np.abs(ex * lx) + np.abs(ey * ly)
                                                 + np.abs(ez * lz))), sa)
            dn = mx * lx + my * ly + mz * lz
            sn = np.where(dn > zero, sn + li * (kdf * dn), sn)
    d_exact[rows, cols] = se
    d_none[rows, cols] = sn
    d_abs[rows, cols] = sa


def _cold(face_id, kernel, method, codes, args, power=None) -> bool:
    """Whether ``kernel(*args)`` should take its stand-in: fewer than ``jit.COLD_FACES``
    covered pixels (the stand-in's work), the kernel not compiled, a method the stand-in
    has (no ``slerp``), and the C library's power where the shading needs one."""
    if method == SLERP or (method == TIERED and (codes == SLERP).any()):
        return False
    if power is not None and libm_pow(power) is None:  # pragma: no cover - no C library
        return False
    return jit.cold(max(1, int(np.count_nonzero(face_id >= 0))), kernel, *args)


def constants(dtype):
    """The constants of the kernels, rounded once to the working dtype."""
    return np.array([0.5, 0.375, 1.0, 3.0, 1e-6, 2.0, 0.0], dtype=dtype)


def tier_codes(face_tier, methods) -> np.ndarray:
    """Per-face method codes of ``tiered``: ``METHOD_CODE[methods[face_tier[f]]]``, (F,) int8.

    Parameters
    ----------
    face_tier : (F,) int, index into ``methods``
    methods : sequence of str, each one of :data:`TIER_CODE_METHODS`

    Raises
    ------
    ValueError
        A method that does not scale N, or a class outside ``methods``.
    """
    names = tuple(methods)
    bad = [m for m in names if m not in TIER_CODE_METHODS]
    if bad or not names:
        raise ValueError(f"tier methods must be among {', '.join(TIER_CODE_METHODS)}, got "
                         f"{list(names)}")
    t = np.asarray(face_tier)
    if t.size and (t.min() < 0 or t.max() >= len(names)):
        raise ValueError(f"a face class is outside 0..{len(names) - 1}")
    table = np.array([METHOD_CODE[m] for m in names], dtype=np.int8)
    return table[t.astype(np.int64)]


def _codes(method, codes):
    if method != "tiered":
        return _NO_CODES
    if codes is None:
        raise ValueError("the tiered method needs per-face codes (tier_codes)")
    return np.ascontiguousarray(codes, dtype=np.int8)


def shade(coverage, cn, vertices, faces, method: str, flags, params, out=None, *, codes=None):
    """Shade a coverage with one method; returns (H, W) intensities in the working dtype.

    ``params`` is a :class:`meshtool.render.core.ShadingParams`; ``cn`` (F, 3, 3) in the
    working dtype; ``flags`` (F,) bool (read by ``adaptive`` only); ``codes`` (F,) int8
    method code per face (read by ``tiered`` only, :func:`tier_codes`).
    """
    face_id, bary = coverage
    dt = cn.dtype
    if out is None:
        out = np.zeros(face_id.shape, dtype=dt)
    p = params
    code = METHOD_CODE[method]
    c = _codes(method, codes)
    args = (*_ro(face_id, bary, cn, vertices, faces), code,
            *_ro(flags, c, p.kd, p.ks, p.shininess), dt.type(p.ambient),
            *_ro(p.dir_l, p.dir_i, p.pt_pos, p.pt_i, p.eye, p.view), p.orthographic,
            p.has_specular, *_ro(constants(dt)), out)
    if _cold(face_id, _shade, code, c, args, dt if p.has_specular else None):
        _shade_numpy(*args)
    else:
        _shade(*args)
    return out


def diffuse_pair(coverage, cn, vertices, faces, params, method: str = "none", *, codes=None):
    """Diffuse term only, exact and with ``method``, plus the magnitude sum_k |n_k L_k| kd I.

    ``method`` (default ``none``: unnormalized) is a scale method, or ``tiered`` with
    ``codes`` (:func:`tier_codes`). Returns three (H, W) arrays in the working dtype; the
    third bounds the rounding of the dot products (relative error of the diffuse term at
    most ~4 eps * d_abs / d_exact).
    """
    if method not in TIER_CODE_METHODS + ("tiered",):
        raise ValueError(f"diffuse_pair takes a scale method or tiered, not {method!r}")
    face_id, bary = coverage
    dt = cn.dtype
    shape = face_id.shape
    d_exact = np.zeros(shape, dt)
    d_method = np.zeros(shape, dt)
    d_abs = np.zeros(shape, dt)
    p = params
    code = METHOD_CODE[method]
    c = _codes(method, codes)
    args = (*_ro(face_id, bary, cn, vertices, faces), code,
            *_ro(c, p.kd, p.dir_l, p.dir_i, p.pt_pos, p.pt_i, constants(dt)), d_exact,
            d_method, d_abs)
    if _cold(face_id, _diffuse_pair, code, c, args):
        _diffuse_pair_numpy(*args)
    else:
        _diffuse_pair(*args)
    return d_exact, d_method, d_abs
