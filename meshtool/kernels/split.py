"""Vertices split where corner normals differ (crease-split normals): arrays in, arrays out.

Every used vertex keeps one place, in vertex order, with the normal of its first corner; each
other distinct normal at a vertex (distinct bits) becomes one new vertex after all of them,
ordered by vertex, then by the corner where that normal first appears. One compiled pass
over the corners (:func:`split_ids`; linear, plus a small scan per split vertex) and its
numpy stand-in (:func:`split_ids_numpy`, the same ids bit for bit, for a cold cache).
"""

from __future__ import annotations

import numpy as np

__all__ = ["split_ids", "split_ids_numpy"]

#: Above this many other-normal corners at one vertex, the kernel finds the distinct normals
#: through a dictionary instead of a linear scan of those seen (a cone apex of 100k faces).
SCAN_CORNERS = 32

_KERNEL = None


def _kernel():
    global _KERNEL
    if _KERNEL is None:
        import numba as nb

        @nb.njit(cache=True, nogil=True)
        def kernel(fv, bits, n_vertices, ids, first):  # pragma: no cover - compiled
            nc = fv.shape[0]
            first[:] = -1
            for c in range(nc):
                if first[fv[c]] < 0:
                    first[fv[c]] = c
            compact = np.empty(n_vertices, dtype=np.int64)
            n_used = 0
            for a in range(n_vertices):
                compact[a] = n_used
                if first[a] >= 0:
                    n_used += 1
            start = np.zeros(n_vertices + 1, dtype=np.int64)
            n_other = 0
            for c in range(nc):
                a = fv[c]
                r = first[a]
                if bits[c, 0] == bits[r, 0] and bits[c, 1] == bits[r, 1] and \
                        bits[c, 2] == bits[r, 2]:
                    ids[c] = compact[a]
                else:
                    ids[c] = -1
                    start[a + 1] += 1
                    n_other += 1
            rep = np.empty(n_other, dtype=np.int64)
            if n_other == 0:
                return n_used, rep
            for a in range(n_vertices):
                start[a + 1] += start[a]
            fill = start[:-1].copy()
            order = np.empty(n_other, dtype=np.int64)   # other corners by vertex, in order
            for c in range(nc):
                if ids[c] < 0:
                    a = fv[c]
                    order[fill[a]] = c
                    fill[a] += 1
            n_new = 0
            seen = {(np.uint32(0), np.uint32(0), np.uint32(0)): np.int64(0)}
            for a in range(n_vertices):
                s, e = start[a], start[a + 1]
                base = n_new
                if e - s > SCAN_CORNERS:
                    seen.clear()
                for j in range(s, e):
                    c = order[j]
                    q = -1
                    if e - s > SCAN_CORNERS:
                        key = (bits[c, 0], bits[c, 1], bits[c, 2])
                        if key in seen:
                            q = seen[key]
                        else:
                            seen[key] = n_new
                    else:
                        for t in range(base, n_new):
                            r = rep[t]
                            if bits[c, 0] == bits[r, 0] and bits[c, 1] == bits[r, 1] and \
                                    bits[c, 2] == bits[r, 2]:
                                q = t
                                break
                    if q < 0:
                        q = n_new
                        rep[n_new] = c
                        n_new += 1
                    ids[c] = n_used + q
            return n_used, rep[:n_new]
        _KERNEL = kernel
    return _KERNEL


def split_ids(fv, bits, n_vertices: int):
    """New vertex ids of the corners.

    Parameters
    ----------
    fv : (C,) int32 or int64
        The corners' vertices (``faces.reshape(-1)``), in ``[0, n_vertices)``.
    bits : (C, 3) uint32
        The corners' float32 normals as bits.
    n_vertices : int

    Returns
    -------
    ids : (C,) int64
        The corner's new vertex.
    first : (n_vertices,) int64
        Each vertex's first corner (-1 where unused): the kept vertices' normals.
    rep : (K,) int64
        The first corner of each new vertex after the kept ones.
    """
    from . import jit
    fv = _read_only(np.ascontiguousarray(fv))          # one signature, writable or not
    bits = _read_only(np.ascontiguousarray(bits, dtype=np.uint32))
    ids = np.empty(len(fv), dtype=np.int64)
    first = np.empty(int(n_vertices), dtype=np.int64)
    if jit.cold(len(fv) // 3, _kernel(), fv, bits, int(n_vertices), ids, first):
        return split_ids_numpy(fv, bits, int(n_vertices))
    _, rep = _kernel()(fv, bits, int(n_vertices), ids, first)
    return ids, first, rep


def _read_only(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.setflags(write=False)
    return v


def split_ids_numpy(fv, bits, n_vertices: int):
    """Numpy stand-in of :func:`split_ids`, the same arrays: the distinct normals at a vertex
    by ``np.unique`` of (vertex, bits) keys, then the new vertices ordered by (vertex, first
    corner) as the kernel numbers them."""
    fv = np.asarray(fv, dtype=np.int64)
    nc = len(fv)
    first = np.full(int(n_vertices), nc, dtype=np.int64)
    np.minimum.at(first, fv, np.arange(nc))
    used = first < nc
    compact = np.cumsum(used) - 1
    other = (bits != bits[first[fv]]).any(axis=1)
    ids = compact[fv].astype(np.int64)
    first = np.where(used, first, -1)
    if not other.any():
        return ids, first, np.zeros(0, dtype=np.int64)
    oc = np.flatnonzero(other)
    key = np.ascontiguousarray(np.concatenate(
        [fv[oc].astype(np.uint64).view(np.uint32).reshape(-1, 2), bits[oc]], axis=1))
    kv = key.view(np.dtype((np.void, key.dtype.itemsize * key.shape[1]))).ravel()
    _, firsto, inverse = np.unique(kv, return_index=True, return_inverse=True)
    rank = np.empty(len(firsto), dtype=np.int64)
    rank[np.lexsort((firsto, fv[oc[firsto]]))] = np.arange(len(firsto))
    ids[oc] = int(used.sum()) + rank[inverse.ravel()]
    rep = oc[firsto][np.argsort(rank)]
    return ids, first, rep
