"""Per-fragment kernels for the benchmark: interpolate, normalize with one method, diffuse.

Each method runs its own loop (the method is a constant inside it), single-threaded, over
fragments stored contiguously: corner normals (n, 3, 3) and barycentrics (n, 3) gathered from
a rasterized coverage. The per-fragment arithmetic is the renderer's
(:func:`meshtool.render.shade.normal_at`), so errors measured here are the renderer's.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .shade import EXACT, METHOD_CODE, NEWTON, NONE, RSQRT, SLERP, TAYLOR, TIERED, normal_at

__all__ = ["gather_fragments", "fragment_diffuse", "fragment_normals"]


@njit(cache=True, inline="always")
def _diffuse_one(method, cnf, i, bary, flag, L, k):
    nx, ny, nz = normal_at(method, cnf, i, bary[i, 0], bary[i, 1], bary[i, 2], flag, k)
    d = nx * L[0] + ny * L[1] + nz * L[2]
    return d if d > k[6] else k[6]


@njit(cache=True)
def _fragment_diffuse(method, cnf, bary, flags, codes, L, k, out, lo, hi):
    # one loop per method with the method a constant: each compiles to its own specialised
    # loop, so the timing is that of the method, not of a branch per fragment
    if method == EXACT:
        for i in range(lo, hi):
            out[i] = _diffuse_one(EXACT, cnf, i, bary, True, L, k)
    elif method == RSQRT:
        for i in range(lo, hi):
            out[i] = _diffuse_one(RSQRT, cnf, i, bary, True, L, k)
    elif method == TAYLOR:
        for i in range(lo, hi):
            out[i] = _diffuse_one(TAYLOR, cnf, i, bary, True, L, k)
    elif method == NEWTON:
        for i in range(lo, hi):
            out[i] = _diffuse_one(NEWTON, cnf, i, bary, True, L, k)
    elif method == SLERP:
        for i in range(lo, hi):
            out[i] = _diffuse_one(SLERP, cnf, i, bary, True, L, k)
    elif method == NONE:
        for i in range(lo, hi):
            out[i] = _diffuse_one(NONE, cnf, i, bary, False, L, k)
    elif method == TIERED:
        _tiered_diffuse(cnf, bary, codes, L, k, out, lo, hi)
    else:
        _adaptive_diffuse(cnf, bary, flags, L, k, out, lo, hi)


@njit(cache=True)
def _blocked_diffuse(method, cnf, bary, flags, codes, L, k, out, block, inner):
    # each block of fragments is shaded `inner` times while it sits in cache
    n = cnf.shape[0]
    for lo in range(0, n, block):
        hi = min(lo + block, n)
        for _ in range(inner):
            _fragment_diffuse(method, cnf, bary, flags, codes, L, k, out, lo, hi)


@njit(cache=True)
def _adaptive_diffuse(cnf, bary, flags, L, k, out, lo, hi):
    # a per-fragment branch on the face's flag (a GPU would rather draw two batches)
    # (written out: two inlined _diffuse_one calls in the branches ran 7x slower)
    for i in range(lo, hi):
        if flags[i]:
            nx, ny, nz = normal_at(EXACT, cnf, i, bary[i, 0], bary[i, 1], bary[i, 2], True, k)
        else:
            nx, ny, nz = normal_at(NONE, cnf, i, bary[i, 0], bary[i, 1], bary[i, 2], False, k)
        d = nx * L[0] + ny * L[1] + nz * L[2]
        out[i] = d if d > k[6] else k[6]


@njit(cache=True)
def _tiered_diffuse(cnf, bary, codes, L, k, out, lo, hi):
    # a per-fragment branch on the face's class, written out as _adaptive_diffuse (a GPU
    # would rather draw one batch per class: see the benchmark's "batched" model)
    # (normal_at with the code as a run-time value: its chain of method tests is the branch)
    for i in range(lo, hi):
        nx, ny, nz = normal_at(codes[i], cnf, i, bary[i, 0], bary[i, 1], bary[i, 2], True, k)
        d = nx * L[0] + ny * L[1] + nz * L[2]
        out[i] = d if d > k[6] else k[6]


@njit(cache=True)
def _fragment_normals(method, cnf, bary, flags, codes, k, out):
    for i in range(cnf.shape[0]):
        m = codes[i] if method == TIERED else method
        nx, ny, nz = normal_at(m, cnf, i, bary[i, 0], bary[i, 1], bary[i, 2], flags[i], k)
        out[i, 0] = nx
        out[i, 1] = ny
        out[i, 2] = nz


def gather_fragments(face_id, bary, corner_normals, dtype=np.float32):
    """Covered pixels as fragments: (face (n,), corner normals (n, 3, 3), bary (n, 3))."""
    cov = face_id >= 0
    f = face_id[cov].astype(np.int64)
    cnf = np.ascontiguousarray(np.asarray(corner_normals)[f], dtype=dtype)
    b = np.ascontiguousarray(bary[cov], dtype=dtype)
    return f, cnf, b


def _codes_of(method, codes, n):
    if method != "tiered":
        return np.zeros(1, np.int8)
    c = np.ascontiguousarray(codes, dtype=np.int8)
    if c.shape != (n,):
        raise ValueError(f"tiered needs one method code per fragment, got shape {c.shape}")
    return c


def fragment_diffuse(method: str, cnf, bary, flags, light, out=None, *, block: int = 0,
                     inner: int = 1, codes=None):
    """max(N_method . L, 0) per fragment, (n,) in the dtype of ``cnf``.

    ``flags`` (n,) bool per fragment (read by ``adaptive``); ``codes`` (n,) int8 method code
    per fragment (read by ``tiered``: :func:`meshtool.render.shade.tier_codes` of the
    fragment's face); ``light`` (3,) unit vector toward the light. With ``block > 0`` the
    fragments are processed in blocks of that many, each shaded ``inner`` times in a row
    (for timing the arithmetic with the data in cache; the result is the same).
    """
    from .shade import constants
    dt = cnf.dtype
    if out is None:
        out = np.empty(len(cnf), dtype=dt)
    L = np.asarray(light, dtype=dt)
    c = _codes_of(method, codes, len(cnf))
    if block > 0:
        _blocked_diffuse(METHOD_CODE[method], cnf, bary, flags, c, L, constants(dt), out,
                         int(block), int(inner))
    else:
        _fragment_diffuse(METHOD_CODE[method], cnf, bary, flags, c, L, constants(dt), out, 0,
                          len(cnf))
    return out


def fragment_normals(method: str, cnf, bary, flags, *, codes=None):
    """The shading normal of each fragment with a method, (n, 3) in the dtype of ``cnf``."""
    from .shade import constants
    dt = cnf.dtype
    out = np.empty((len(cnf), 3), dtype=dt)
    _fragment_normals(METHOD_CODE[method], cnf, bary, flags, _codes_of(method, codes, len(cnf)),
                      constants(dt), out)
    return out
