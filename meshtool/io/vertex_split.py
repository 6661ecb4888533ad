"""Splitting vertices where per-corner data differs (crease-split normals, per-wedge UVs,
face colours): what a per-vertex format (glTF, PLY vertex properties) needs."""

from __future__ import annotations

import numpy as np

__all__ = ["split_corners", "split_by_corners", "unit_placeholder"]


def unit_placeholder(normals):
    """Normals with non-finite rows (no defined normal: their faces always normalize) as
    (0, 0, 1), which glTF requires (unit NORMAL); and how many rows were replaced.

    Parameters
    ----------
    normals : (..., 3) float

    Returns
    -------
    (same shape float32, int)
    """
    vn = np.asarray(normals, dtype=np.float32)
    bad = ~np.isfinite(vn).all(axis=-1)
    if not bad.any():
        return vn, 0
    vn = vn.copy()
    vn[bad] = (0.0, 0.0, 1.0)
    return vn, int(bad.sum())


def split_by_corners(faces, *corner_arrays):
    """One vertex per distinct (vertex, corner values...) of the faces' corners.

    Parameters
    ----------
    faces : (F, 3) int
    *corner_arrays : (F, 3, ...) arrays
        Per-corner values; corners of one vertex with equal bits in all of them share a new
        vertex.

    Returns
    -------
    new_faces : (F, 3) int64
        Indices into the new vertices (new vertices ordered by (vertex, values)).
    source_vertex : (V',) int64
        The original vertex of every new vertex.
    first_corner : (V',) int64
        A flat corner index (``f * 3 + k``) of every new vertex: gather any per-corner array
        with ``arr.reshape(3 * F, ...)[first_corner]``.
    """
    faces = np.asarray(faces, dtype=np.int64)
    n = len(faces)
    cols = [faces.reshape(-1, 1).view(np.uint8)]
    for a in corner_arrays:
        a = np.ascontiguousarray(a)
        cols.append(a.reshape(3 * n, -1).view(np.uint8).reshape(3 * n, -1))
    key = np.ascontiguousarray(np.concatenate(cols, axis=1))
    kv = key.view(np.dtype((np.void, key.shape[1]))).ravel()
    _, first, inverse = np.unique(kv, return_index=True, return_inverse=True)
    return (inverse.reshape(n, 3).astype(np.int64), faces.reshape(-1)[first],
            first.astype(np.int64))


def split_corners(faces, corner_normals32):
    """Split vertices so that each corner's normal is a vertex normal (crease-split normals).

    Every used vertex keeps one place, in vertex order, with the normal of its first corner;
    each other distinct normal at a vertex becomes one new vertex after them, ordered by
    vertex, then by the corner where it first appears (:mod:`meshtool.kernels.split`: one
    compiled pass over the corners; 21M faces took 7.8 s through ``np.unique`` before).

    Parameters
    ----------
    faces : (F, 3) int
    corner_normals32 : (F, 3, 3) float32

    Returns
    -------
    new_faces : (F, 3) int64
    source_vertex : (V', ) int64
        The original vertex of every new vertex.
    vertex_normals32 : (V', 3) float32

    Examples
    --------
    >>> f = np.array([[0, 1, 2], [0, 2, 3]])
    >>> cn = np.zeros((2, 3, 3), np.float32); cn[..., 2] = 1; cn[1, 0] = (1, 0, 0)
    >>> nf, src, vn = split_corners(f, cn)
    >>> len(src), src.tolist().count(0), nf.tolist()
    (5, 2, [[0, 1, 2], [4, 2, 3]])
    """
    from ..kernels.split import split_ids
    faces = np.asarray(faces)
    n = len(faces)
    cn = np.ascontiguousarray(corner_normals32, dtype=np.float32).reshape(-1, 3)
    if n == 0:
        return (np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64),
                cn.reshape(0, 3))
    fv = faces.reshape(-1)
    ids, first, rep = split_ids(fv, cn.view(np.uint32), int(fv.max()) + 1)
    kept = np.flatnonzero(first >= 0)
    source_vertex = np.concatenate([kept, fv[rep].astype(np.int64)])
    normals = np.concatenate([cn[first[kept]], cn[rep]])
    return ids.reshape(n, 3), source_vertex, normals
