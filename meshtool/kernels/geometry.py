"""Small geometric kernels on (V, 3) vertices and (F, 3) faces.

Each has a plain numpy reference (``*_reference``) and a compiled version (numba, cached,
imported lazily) that the public function calls; the tests hold one to the other.
"""

from __future__ import annotations

import weakref

import numpy as np

__all__ = ["face_areas", "face_degenerate", "face_areas_and_degenerate", "face_areas_reference",
           "face_degenerate_reference", "finite_rows", "index_range", "indices_within",
           "index_dtype"]


_RANGES: dict = {}


def _immutable(a) -> bool:
    """Whether ``a``'s values cannot change: read-only down to its memory (no writable base
    array; bytes or a read-only buffer at the bottom)."""
    while isinstance(a, np.ndarray):
        if a.flags.writeable:
            return False
        a = a.base
    if a is None or isinstance(a, bytes):
        return True
    try:
        return memoryview(a).readonly
    except TypeError:
        return False


def index_dtype(a) -> np.dtype:
    """The dtype faces are kept in: int32 for indices stored in 32 bits or fewer that are
    signed, or unsigned and narrower (a PLY ``int`` / ``ushort`` list, what nearly every
    file has: half the memory and bandwidth of int64, and what the writers store), int64
    otherwise (``uint32``, ``int64``, an API user's arrays)."""
    dt = np.asarray(a).dtype
    if dt.kind == "i" and dt.itemsize <= 4 or dt.kind == "u" and dt.itemsize <= 2:
        return np.dtype(np.int32)
    return np.dtype(np.int64)


def index_range(a) -> tuple[int, int]:
    """``(min, max)`` of a non-empty integer array, remembered for an array whose values
    cannot change (read-only down to its memory, as a reader's and a Mesh's faces are), so
    that the checks of one bake's stages (reader contract, normals, Mesh, criteria, writer)
    read the (F, 3) faces once: 0.024 s a check at 21M faces."""
    key = id(a)
    hit = _RANGES.get(key)
    if hit is not None and hit[0]() is a:
        return hit[1], hit[2]
    lo, hi = int(a.min()), int(a.max())
    if _immutable(a):
        def drop(ref, key=key):
            if _RANGES.get(key, (None,))[0] is ref:
                del _RANGES[key]
        _RANGES[key] = (weakref.ref(a, drop), lo, hi)
    return lo, hi


def indices_within(a, n: int) -> bool:
    """Whether every value of the integer array ``a`` is in [0, n) (:func:`index_range`,
    one read of ``a`` at most)."""
    if not np.size(a):
        return True
    lo, hi = index_range(a)
    return lo >= 0 and hi < n


def finite_rows(a) -> np.ndarray:
    """(N,) bool: the rows of an (N, 3) array whose three values are finite.

    ``np.isfinite(a).all(axis=1)`` by three column ANDs, about 5x faster (0.02 s against
    0.12 s at 10M rows: a reduction over an axis of length 3 is numpy's slow case), its rows
    filled on the kernel threads (:func:`meshtool.kernels.threads.fill_rows`).
    """
    from .threads import fill_rows
    a = np.asarray(a)
    out = np.empty(len(a), dtype=bool)

    def work(lo, hi):
        ok = np.isfinite(a[lo:hi])
        np.logical_and(ok[:, 0], ok[:, 1], out=out[lo:hi])
        np.logical_and(out[lo:hi], ok[:, 2], out=out[lo:hi])

    fill_rows(work, len(a))
    return out


def face_areas_reference(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Numpy reference of :func:`face_areas` (the compiled pass's numbers bit for bit)."""
    return _reference(vertices, faces)[0]


def face_degenerate_reference(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Numpy reference of :func:`face_degenerate`."""
    return _reference(vertices, faces)[1]


def _reference(vertices, faces):
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    area = np.zeros(len(f))
    degen = np.zeros(len(f), dtype=bool)
    if len(f):
        _area_and_degenerate_numpy(v, f, area, degen)
    return area, degen


_COMPILED = None


def _compiled():
    global _COMPILED
    if _COMPILED is None:
        import numba as nb

        @nb.njit(cache=True, nogil=True)
        def area_and_degenerate(v, f, area, degen):  # pragma: no cover - compiled
            for i in range(f.shape[0]):
                ia, ib, ic = f[i, 0], f[i, 1], f[i, 2]
                e1x = v[ib, 0] - v[ia, 0]
                e1y = v[ib, 1] - v[ia, 1]
                e1z = v[ib, 2] - v[ia, 2]
                e2x = v[ic, 0] - v[ia, 0]
                e2y = v[ic, 1] - v[ia, 1]
                e2z = v[ic, 2] - v[ia, 2]
                s = max(abs(e1x), abs(e1y), abs(e1z), abs(e2x), abs(e2y), abs(e2z))
                if not (s > 0.0):
                    s = 1.0
                e1x /= s
                e1y /= s
                e1z /= s
                e2x /= s
                e2y /= s
                e2z /= s
                cx = e1y * e2z - e1z * e2y
                cy = e1z * e2x - e1x * e2z
                cz = e1x * e2y - e1y * e2x
                a = 0.5 * np.sqrt(cx * cx + cy * cy + cz * cz) * s * s
                if not np.isfinite(a):
                    a = 0.0
                area[i] = a
                finite = True
                for k in range(3):
                    for j in range(3):
                        if not np.isfinite(v[f[i, k], j]):
                            finite = False
                degen[i] = (ia == ib) or (ib == ic) or (ia == ic) or (not finite) or a <= 0.0
        _COMPILED = area_and_degenerate
    return _COMPILED


def face_areas_and_degenerate(vertices, faces):
    """Both :func:`face_areas` and :func:`face_degenerate` from one pass: ((F,), (F,) bool)."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    f = np.ascontiguousarray(f, dtype=index_dtype(f))
    area = np.empty(len(f))
    degen = np.empty(len(f), dtype=np.bool_)
    if len(f):
        from . import jit
        kernel = _compiled()
        jit.run_ranges(lambda lo, hi: jit.call(hi - lo, kernel, _area_and_degenerate_numpy, v,
                                               f[lo:hi], area[lo:hi], degen[lo:hi]), len(f))
    return area, degen


def _area_and_degenerate_numpy(v, f, area, degen) -> None:
    """Numpy stand-in of the compiled pass, bit for bit (same operations in the same
    order; a non-finite corner gives area 0 in both, whichever scale it picked)."""
    with np.errstate(all="ignore"):
        a = v[f[:, 0]]
        e1 = v[f[:, 1]] - a
        e2 = v[f[:, 2]] - a
        s = np.maximum(np.abs(e1).max(axis=1), np.abs(e2).max(axis=1))
        s = np.where(s > 0.0, s, 1.0)
        e1 = e1 / s[:, None]
        e2 = e2 / s[:, None]
        cx = e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]
        cy = e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2]
        cz = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        out = 0.5 * np.sqrt((cx * cx + cy * cy) + cz * cz) * s * s
    area[:] = np.where(np.isfinite(out), out, 0.0)
    rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    finite = np.isfinite(v[f]).all(axis=(1, 2))
    degen[:] = rep | ~finite | (area <= 0.0)


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangle areas.

    Parameters
    ----------
    vertices : (V, 3) float array
    faces : (F, 3) int array, indices in range

    Returns
    -------
    (F,) float64
        Areas; computed relative to the first corner (no cancellation from a far-away origin)
        and with the edges scaled by their largest component, so that tiny (1e-30) or huge
        (1e30) coordinates neither underflow nor overflow. Non-finite results are 0.
    """
    return face_areas_and_degenerate(vertices, faces)[0]


def face_degenerate(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Faces that are degenerate: a repeated vertex index, zero area, or non-finite positions.

    Returns
    -------
    (F,) bool
    """
    return face_areas_and_degenerate(vertices, faces)[1]
