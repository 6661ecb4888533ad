"""Triangulate polygon faces in place (the triangles of polygon p take its place in file order).

Used by the OBJ, PLY and OFF readers. Triangles are kept as they are, quads are split along
the diagonal that keeps both triangles facing the way of the quad (so a concave quad is split
at its reflex vertex), and larger polygons (up to ``MAX_EAR_CLIP`` corners) are ear-clipped in their best-fit plane
(a fan when ear clipping finds no ear, e.g. self-intersecting or degenerate polygons, and for
polygons with more corners: ear clipping is quadratic).
"""

from __future__ import annotations

import numpy as np

from ..errors import BadFileError
from ..kernels.geometry import index_dtype

__all__ = ["triangulate_polygons", "validated_triangles", "MAX_EAR_CLIP"]

#: Polygons with more corners than this are triangulated as a fan from their first corner.
MAX_EAR_CLIP = 256


def triangulate_polygons(vertices: np.ndarray, counts: np.ndarray, flat: np.ndarray, *,
                         reuse_flat: bool = False, polygon_ids: bool = True):
    """Triangles of polygon faces, in file order.

    Parameters
    ----------
    vertices : (V, 3) float64
        Positions (only used to choose diagonals of quads and larger polygons).
    counts : (P,) int64
        Number of corners of each polygon (every count must be >= 3).
    flat : (sum(counts),) int64
        Corner vertex indices of all polygons one after another (indices valid in ``vertices``).
    reuse_flat : bool
        The caller hands ``flat`` over: when every polygon is a triangle, ``faces`` is a view
        of it instead of a copy (a reader's temporary; saves 24 bytes a face).
    polygon_ids : bool
        False: ``face_polygon`` is None when every polygon is a triangle (it would be
        ``arange(T)``; saves 8 bytes a face).

    Returns
    -------
    faces : (T, 3) int64
        ``T = sum(counts - 2)``; the triangles of polygon p are rows
        ``cumsum(counts - 2)[p-1] ...`` (the polygon's place in the file).
    face_polygon : (T,) int64 or None
        Index of the polygon each triangle came from.

    Notes
    -----
    The winding of every triangle is the winding of its polygon. Degenerate polygons give
    degenerate triangles; nothing is dropped.

    Examples
    --------
    >>> v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    >>> f, p = triangulate_polygons(v, np.array([3, 4]), np.array([0, 1, 2, 0, 1, 2, 3]))
    >>> f.tolist(), p.tolist()
    ([[0, 1, 2], [0, 1, 2], [0, 2, 3]], [0, 1, 1])
    """
    counts = np.asarray(counts, dtype=np.int64)
    flat = np.asarray(flat)
    flat = flat.astype(index_dtype(flat), copy=False)     # int32 stays int32 (no copy)
    n_poly = len(counts)
    if n_poly and int(counts.min()) < 3:
        raise ValueError("polygons need at least 3 corners")
    if n_poly and bool(np.all(counts == 3)):
        tri = flat.reshape(-1, 3)
        return (tri if reuse_flat else tri.copy(),
                np.arange(n_poly, dtype=np.int64) if polygon_ids else None)
    n_tri = counts - 2
    tri_start = np.zeros(n_poly + 1, dtype=np.int64)
    np.cumsum(n_tri, out=tri_start[1:])
    corner_start = np.zeros(n_poly + 1, dtype=np.int64)
    np.cumsum(counts, out=corner_start[1:])
    faces = np.empty((int(tri_start[-1]), 3), dtype=flat.dtype)
    face_polygon = np.repeat(np.arange(n_poly, dtype=np.int64), n_tri)

    tri = np.flatnonzero(counts == 3)
    if len(tri):
        cs = corner_start[tri][:, None] + np.arange(3)
        faces[tri_start[tri]] = flat[cs]

    quad = np.flatnonzero(counts == 4)
    if len(quad):
        q = flat[corner_start[quad][:, None] + np.arange(4)]
        faces[tri_start[quad]], faces[tri_start[quad] + 1] = _split_quads(vertices, q)

    for p in np.flatnonzero(counts > 4):
        poly = flat[corner_start[p]:corner_start[p + 1]]
        if len(poly) > MAX_EAR_CLIP:
            tri = np.stack([np.full(len(poly) - 2, poly[0]), poly[1:-1], poly[2:]], axis=1)
        else:
            tri = _ear_clip(vertices, poly)
        faces[tri_start[p]:tri_start[p + 1]] = tri
    return faces, face_polygon


def _newell(p: np.ndarray) -> np.ndarray:
    """(..., 3) Newell normal of polygons given as (..., n, 3) corner positions."""
    q = np.roll(p, -1, axis=-2)
    return np.cross(p, q).sum(axis=-2)


def _split_quads(vertices: np.ndarray, q: np.ndarray):
    """Two (Q, 3) triangle arrays per quad: diagonal 0-2, or 1-3 where 0-2 flips a triangle."""
    p = vertices[q]                                  # (Q, 4, 3)
    n = np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1])   # Newell normal of a quad (x 2)
    a0 = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), n)
    a1 = np.einsum("ij,ij->i", np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]), n)
    b0 = np.einsum("ij,ij->i", np.cross(p[:, 2] - p[:, 1], p[:, 3] - p[:, 1]), n)
    b1 = np.einsum("ij,ij->i", np.cross(p[:, 3] - p[:, 1], p[:, 0] - p[:, 1]), n)
    use_b = (np.minimum(a0, a1) <= 0) & (np.minimum(b0, b1) > 0)
    t0 = np.where(use_b[:, None], q[:, [1, 2, 3]], q[:, [0, 1, 2]])
    t1 = np.where(use_b[:, None], q[:, [1, 3, 0]], q[:, [0, 2, 3]])
    return t0, t1


def _ear_clip(vertices: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(n-2, 3) triangles of one polygon by ear clipping in its Newell plane (fan fallback)."""
    n = len(poly)
    p3 = vertices[poly]
    normal = _newell(p3)
    norm = np.linalg.norm(normal)
    if not np.isfinite(norm) or norm == 0.0:
        return np.stack([np.full(n - 2, poly[0]), poly[1:-1], poly[2:]], axis=1)
    normal = normal / norm
    # orthonormal basis (u, w) of the plane, oriented so the polygon is counter-clockwise
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    xy = np.stack([p3 @ u, p3 @ w], axis=1)
    idx = list(range(n))
    out = []

    def cross(a, b, c):
        return (xy[b, 0] - xy[a, 0]) * (xy[c, 1] - xy[a, 1]) - \
               (xy[b, 1] - xy[a, 1]) * (xy[c, 0] - xy[a, 0])

    misses = 0
    i = 0
    while len(idx) > 3:
        m = len(idx)
        i %= m
        a, b, c = idx[i - 1], idx[i], idx[(i + 1) % m]
        ear = cross(a, b, c) > 0
        if ear:
            for k in idx:
                if k in (a, b, c) or any(xy[k, 0] == xy[j, 0] and xy[k, 1] == xy[j, 1]
                                          for j in (a, b, c)):
                    continue
                # a corner inside (or on the boundary of) triangle a b c blocks the ear
                if cross(a, b, k) >= 0 and cross(b, c, k) >= 0 and cross(c, a, k) >= 0:
                    ear = False
                    break
        if ear:
            out.append((a, b, c))
            idx.pop(i)
            i -= 1
            misses = 0
        else:
            i += 1
            misses += 1
            if misses > m:      # a full pass without an ear: fan the rest
                break
    if len(idx) > 3:
        out.extend((idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1))
        idx = idx[:3]
    out.append(tuple(idx))
    return poly[np.asarray(out, dtype=np.int64)]


def validated_triangles(vertices, counts, flat, path, what: str, *, corners: bool = False,
                        polygon_ids: bool = True):
    """Check polygon corners and triangulate them in place (PLY and OFF readers).

    Parameters
    ----------
    vertices : (V, 3) float64
    counts : (P,) int
    flat : (sum(counts),) int64
        Corner vertex indices; handed over (the faces may be a view of it).
    path, what : for messages (``what`` = ``"PLY face"``, ``"OFF face"``).
    corners : bool
        Also return the corner index (into ``flat``) of every triangle corner.
    polygon_ids : bool
        As :func:`triangulate_polygons` (without ``corners``).

    Returns
    -------
    faces : (T, 3) int64
    face_polygon : (T,) int64
    face_corners : (T, 3) int64, only with ``corners``

    Raises
    ------
    BadFileError
        A polygon with fewer than 3 corners, or an index outside ``[0, V)`` (the message
        names the first such polygon).
    """
    counts = np.asarray(counts, dtype=np.int64)
    small = np.flatnonzero(counts < 3)
    if len(small):
        raise BadFileError(f"{len(small)} {what}s with fewer than 3 corners (first: {what} "
                           f"{small[0]} has {counts[small[0]]})", path)
    if len(flat) and (int(flat.min()) < 0 or int(flat.max()) >= len(vertices)):
        bad = np.flatnonzero((flat < 0) | (flat >= len(vertices)))
        poly = int(np.searchsorted(np.cumsum(counts), bad[0], side="right"))
        raise BadFileError(f"{len(bad)} {what} vertex indices outside [0, {len(vertices)}) "
                           f"(first: {what} {poly} uses {int(flat[bad[0]])})", path)
    if not corners:
        return triangulate_polygons(vertices, counts, flat, reuse_flat=True,
                                    polygon_ids=polygon_ids)
    corner_ids, face_polygon = triangulate_polygons(vertices[flat], counts,
                                                    np.arange(len(flat), dtype=np.int64))
    return flat[corner_ids], face_polygon, corner_ids
