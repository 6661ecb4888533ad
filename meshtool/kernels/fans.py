"""Crease-split corner normals by smooth fans: the rule of Blender's auto smooth.

An edge is sharp when the angle between the normals of its two faces exceeds the crease angle,
or when it is not shared by exactly two valid faces the same way round (a boundary, a
non-manifold edge, a winding flip). Around each vertex, the faces that are connected through
smooth edges containing the vertex form a fan; every corner of a fan gets the same normal: the
corner-angle-weighted sum of the fan's face normals, unit length. A vertex without a sharp edge
is one fan (its corners get the angle-weighted vertex normal); an isolated face is flat.

This differs from libigl's ``per_corner_normals``, which averages, per corner, the faces around
the vertex whose normal is within the crease angle of the corner's own face: on a coarse smooth
surface (a fan spanning more than the crease angle across, with no sharp edge) that splits the
normals between faces that share a smooth edge.

    corner, split = fan_corner_normals(vertices, faces, 30.0)   # (F, 3, 3), (V,) bool

:func:`fan_corner_normals` is a compiled kernel (numba); :func:`fan_corner_normals_reference`
is its numpy + scipy twin (the same rule through ``scipy.sparse.csgraph``), held together by a
parity test.
"""

from __future__ import annotations

import numpy as np

from .normals import (PreparedMesh, _corner_angle_compiled, corner_angle_numpy,
                      edge_cross, prepare, unit_rows, unit_sums)

__all__ = ["fan_corner_normals", "fan_corner_normals_reference", "corner_angles",
           "smooth_edges"]


def corner_angles(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(F, 3) corner angles in radians, as ``atan2(|x cross y|, x . y)`` (accurate on slivers)."""
    out = np.empty(f.shape, dtype=np.float64)
    for k in range(3):
        a = v[f[:, k]]
        x = v[f[:, (k + 1) % 3]] - a
        y = v[f[:, (k + 2) % 3]] - a
        out[:, k] = np.arctan2(np.linalg.norm(np.cross(x, y), axis=1),
                               np.einsum("ij,ij->i", x, y))
    return out


def smooth_edges(f: np.ndarray, face_normals: np.ndarray, valid: np.ndarray,
                 crease_angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """The smooth edges of a mesh, as pairs of edge slots.

    An edge slot is ``3 * face + k``: the edge from corner ``k`` to corner ``k + 1`` of the face.

    Returns
    -------
    slot_a, slot_b : (E,) int64
        Two slots of one smooth edge: opposite directions (consistent winding), both faces
        valid, exactly two slots on the edge, face normals within the crease angle.
    """
    a = f.reshape(-1)
    b = f[:, [1, 2, 0]].reshape(-1)
    slots = np.flatnonzero(np.repeat(valid, 3))
    lo = np.minimum(a[slots], b[slots])
    hi = np.maximum(a[slots], b[slots])
    order = np.lexsort((hi, lo))
    s_lo, s_hi, s_slot = lo[order], hi[order], slots[order]
    same = (s_lo[1:] == s_lo[:-1]) & (s_hi[1:] == s_hi[:-1])
    # groups of exactly two slots: same as the next, and neither the one before nor after
    start = np.ones(len(order), dtype=bool)
    start[1:] = ~same
    group = np.cumsum(start) - 1
    size = np.bincount(group)
    pair = size[group] == 2
    first = pair & start
    ia = s_slot[first]
    ib = s_slot[np.flatnonzero(first) + 1]
    # opposite directions: a consistent winding (a flip makes the edge sharp)
    opposite = a[ia] == b[ib]
    fa, fb = ia // 3, ib // 3
    with np.errstate(invalid="ignore"):
        cos = np.einsum("ij,ij->i", face_normals[fa], face_normals[fb])
    smooth = opposite & (cos >= np.cos(np.radians(float(crease_angle_deg)))) & (fa != fb)
    return ia[smooth], ib[smooth]


def fan_corner_normals_reference(vertices, faces, crease_angle_deg: float,
                                 fallback_vertex_normals=None, *,
                                 prep: PreparedMesh | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Corner normals split at sharp edges, smooth within each fan (Blender's auto smooth).

    Parameters
    ----------
    vertices : (V, 3) float array
    faces : (F, 3) int array
    crease_angle_deg : float in (0, 180]
        An edge whose two face normals differ by more than this is sharp.
    fallback_vertex_normals : (V, 3) float array, optional
        Normals of the corners of invalid (degenerate) faces (else NaN).
    prep : PreparedMesh, optional
        :func:`meshtool.kernels.normals.prepare` of the same vertices and faces.

    Returns
    -------
    corner_normals : (F, 3, 3) float64
        ``[face, corner, xyz]`` unit normals; NaN where undefined (invalid faces without a
        fallback, or a fan whose weighted sum cancels).
    split : (V,) bool
        Vertices whose corners are in more than one fan.

    Notes
    -----
    Corners of one fan are the connected components of the graph whose nodes are the corners
    (``3 * face + k``) and whose links join, for each smooth edge (a, b) of faces f and g, the
    corners of a in f and g, and of b in f and g (``scipy.sparse.csgraph``).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    v, f, valid = prep if prep is not None else prepare(vertices, faces)
    n = len(f)
    out = np.full((n, 3, 3), np.nan)
    split = np.zeros(len(v), dtype=bool)
    if n == 0:
        return out, split
    if fallback_vertex_normals is not None and (~valid).any():
        out[~valid] = np.asarray(fallback_vertex_normals, dtype=np.float64)[f[~valid]]
    if not valid.any():
        return out, split
    e1 = v[f[:, 1]] - v[f[:, 0]]
    e2 = v[f[:, 2]] - v[f[:, 0]]
    fn, ok = unit_rows(np.cross(e1, e2))
    valid = valid & ok
    ia, ib = smooth_edges(f, fn, valid, crease_angle_deg)
    # slot s = (face, k) runs from corner k to corner k+1; on the other face the same edge
    # runs the other way: its start corner holds our end vertex
    fa, ka = ia // 3, ia % 3
    fb, kb = ib // 3, ib % 3
    a_start, a_end = 3 * fa + ka, 3 * fa + (ka + 1) % 3
    b_start, b_end = 3 * fb + kb, 3 * fb + (kb + 1) % 3
    rows = np.concatenate([a_start, a_end])
    cols = np.concatenate([b_end, b_start])
    graph = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(3 * n, 3 * n))
    n_fans, label = connected_components(graph, directed=False)
    w = corner_angles(v, f) * valid[:, None]
    contrib = (w[:, :, None] * np.where(valid[:, None], fn, 0.0)[:, None, :]).reshape(-1, 3)
    sums = np.stack([np.bincount(label, weights=contrib[:, k], minlength=n_fans)
                     for k in range(3)], axis=1)
    unit, _ = unit_rows(sums)
    corners = unit[label].reshape(n, 3, 3)
    out[valid] = corners[valid]
    # a vertex is split when its valid corners carry more than one fan label
    cid = np.flatnonzero(np.repeat(valid, 3))
    vert, lab = f.reshape(-1)[cid], label[cid]
    order = np.lexsort((lab, vert))
    vs, ls = vert[order], lab[order]
    differs = (vs[1:] == vs[:-1]) & (ls[1:] != ls[:-1])
    split[vs[1:][differs]] = True
    return out, split


_FAN_KERNEL = None
_fan_find = _fan_angle_at = _fan_angle = None     # set by _fan_kernel (compiled helpers)


def _fan_kernel():
    """numba kernel: face normals and corner angles, each edge's twin through the vertex ->
    corner lists, union-find of the corners joined by smooth edges, fan sums, unit length."""
    global _FAN_KERNEL, _fan_angle
    if _FAN_KERNEL is None:
        import numba as nb
        _fan_angle = _corner_angle_compiled()

        @nb.njit(cache=True, nogil=True)
        def find(parent, c):  # pragma: no cover - compiled
            root = c
            while parent[root] != root:
                root = parent[root]
            while parent[c] != root:
                nxt = parent[c]
                parent[c] = root
                c = nxt
            return root

        @nb.njit(cache=True, nogil=True)
        def angle_at(v, a, b, c, area2):  # pragma: no cover - compiled
            """The corner angle at vertex a of the face (a, b, c), atan2(|x cross y|, x . y)
            (:func:`~meshtool.kernels.normals.corner_angle`): |x cross y| is the face's
            double area at every corner."""
            dot = ((v[b, 0] - v[a, 0]) * (v[c, 0] - v[a, 0])
                   + (v[b, 1] - v[a, 1]) * (v[c, 1] - v[a, 1])
                   + (v[b, 2] - v[a, 2]) * (v[c, 2] - v[a, 2]))
            return _fan_angle(area2, dot)

        # the kernel calls these through module globals, not as closure variables: numba's
        # cache key hashes a closure's variables, pickled dispatchers that differ in every
        # process, so a closure over them missed the cache every time (7.6 s of compile in
        # every bake of a mesh without normals)
        global _fan_find, _fan_angle_at
        _fan_find, _fan_angle_at = find, angle_at

        @nb.njit(cache=True, nogil=True)
        def kernel(v, f, valid, cos_t, smooth_vn, out, split, like):  # pragma: no cover - compiled
            nf = f.shape[0]
            nv = v.shape[0]
            fn = np.zeros((nf, 3))
            area2 = np.zeros(nf)
            ok = valid.copy()
            for i in range(nf):
                if not ok[i]:
                    continue
                a, b, c = f[i, 0], f[i, 1], f[i, 2]
                x0, x1, x2 = v[b, 0] - v[a, 0], v[b, 1] - v[a, 1], v[b, 2] - v[a, 2]
                y0, y1, y2 = v[c, 0] - v[a, 0], v[c, 1] - v[a, 1], v[c, 2] - v[a, 2]
                n0, n1, n2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
                ln = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
                if not (ln > 0.0) or not np.isfinite(ln):
                    ok[i] = False
                    continue
                fn[i, 0], fn[i, 1], fn[i, 2] = n0 / ln, n1 / ln, n2 / ln
                area2[i] = ln
            # corners of the valid faces, listed per vertex (counting sort)
            start = np.zeros(nv + 1, dtype=np.int64)
            for i in range(nf):
                if ok[i]:
                    for k in range(3):
                        start[f[i, k] + 1] += 1
            for a in range(nv):
                start[a + 1] += start[a]
            fill = start[:-1].copy()
            nc = start[nv]
            # corner and vertex ids in ``like``'s type (int32 below 2^31 corners: half the
            # memory the union-find walks)
            corners = np.empty(nc, dtype=like.dtype)   # per vertex, contiguous: cache-friendly
            nxt = np.empty(nc, dtype=like.dtype)       # the corner's next and previous vertex
            prv = np.empty(nc, dtype=like.dtype)
            for i in range(nf):
                if ok[i]:
                    for k in range(3):
                        a = f[i, k]
                        j = fill[a]
                        corners[j] = 3 * i + k
                        nxt[j] = f[i, (k + 1) % 3]
                        prv[j] = f[i, (k + 2) % 3]
                        fill[a] += 1
            parent = np.empty(3 * nf, dtype=like.dtype)
            for c in range(3 * nf):
                parent[c] = c
            for a in range(nv):
                for j in range(start[a], start[a + 1]):
                    b = nxt[j]
                    if b < a:
                        continue     # each edge once: from its smaller vertex's list
                    # the edge a -> b of corner j's face; its other faces around a
                    n_other = 0
                    twin_j = -1
                    opposite = False
                    for j2 in range(start[a], start[a + 1]):
                        if j2 == j:
                            continue
                        if prv[j2] == b:
                            n_other += 1
                            twin_j = j2
                            opposite = True
                        elif nxt[j2] == b:
                            n_other += 1
                            twin_j = j2
                            opposite = False
                    if n_other != 1 or not opposite:
                        continue     # sharp: a boundary, a non-manifold edge, a winding flip
                    c = np.int64(corners[j])
                    c2 = np.int64(corners[twin_j])
                    i, k = c // 3, c % 3
                    g, kk = c2 // 3, c2 % 3
                    if g == i:
                        continue
                    d = fn[i, 0] * fn[g, 0] + fn[i, 1] * fn[g, 1] + fn[i, 2] * fn[g, 2]
                    if not (d >= cos_t):
                        continue
                    # join the corners of a (c, c2) and of b (next in i, previous in g)
                    for c1, c3 in ((c, c2), (3 * i + (k + 1) % 3, 3 * g + (kk + 2) % 3)):
                        r1 = _fan_find(parent, c1)
                        r2 = _fan_find(parent, c3)
                        if r1 != r2:
                            if r1 < r2:
                                parent[r2] = r1
                            else:
                                parent[r1] = r2
            # split vertices: their valid corners in more than one fan
            for a in range(nv):
                if start[a + 1] - start[a] > 1:
                    r0 = _fan_find(parent, corners[start[a]])
                    for j in range(start[a] + 1, start[a + 1]):
                        if _fan_find(parent, corners[j]) != r0:
                            split[a] = True
                            break
            # fan sums, only where a vertex is split: corner-angle weights as in the smooth
            # kernel (atan2(|x cross y|, x . y), every corner's |cross| being 2 * area)
            slot = np.full(3 * nf, -1, dtype=like.dtype)
            n_slots = 0
            for i in range(nf):
                if ok[i] and (split[f[i, 0]] or split[f[i, 1]] or split[f[i, 2]]):
                    for k in range(3):
                        if split[f[i, k]]:
                            r = _fan_find(parent, 3 * i + k)
                            if slot[r] < 0:
                                slot[r] = n_slots
                                n_slots += 1
            acc = np.zeros((n_slots, 3))
            for i in range(nf):
                if not ok[i]:
                    continue
                for k in range(3):
                    a = f[i, k]
                    if not split[a]:
                        continue
                    wk = _fan_angle_at(v, a, f[i, (k + 1) % 3], f[i, (k + 2) % 3], area2[i])
                    q = slot[_fan_find(parent, 3 * i + k)]
                    for d in range(3):
                        acc[q, d] += wk * fn[i, d]
            for i in range(nf):
                for k in range(3):
                    a = f[i, k]
                    if not (ok[i] and split[a]):   # one fan (or a degenerate face): smooth
                        out[i, k, 0] = smooth_vn[a, 0]
                        out[i, k, 1] = smooth_vn[a, 1]
                        out[i, k, 2] = smooth_vn[a, 2]
                        continue
                    q = slot[_fan_find(parent, 3 * i + k)]
                    x, y, z = acc[q, 0], acc[q, 1], acc[q, 2]
                    m = max(abs(x), abs(y), abs(z))
                    if m > 0.0 and np.isfinite(m):
                        x /= m
                        y /= m
                        z /= m
                        ln = np.sqrt(x * x + y * y + z * z)
                        out[i, k, 0] = x / ln
                        out[i, k, 1] = y / ln
                        out[i, k, 2] = z / ln
                    else:
                        out[i, k, 0] = np.nan
                        out[i, k, 1] = np.nan
                        out[i, k, 2] = np.nan

        _FAN_KERNEL = kernel
    return _FAN_KERNEL


def fan_corner_normals(vertices, faces, crease_angle_deg: float, smooth_vertex_normals, *,
                       prep: PreparedMesh | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Corner normals split at sharp edges (the rule of :func:`fan_corner_normals_reference`),
    compiled (numba), with the smooth normals kept where nothing is split.

    Parameters
    ----------
    vertices : (V, 3) float array
    faces : (F, 3) int array
    crease_angle_deg : float in (0, 180]
    smooth_vertex_normals : (V, 3) float array
        The angle-weighted vertex normals (:func:`meshtool.kernels.normals.vertex_normals`):
        the corners of a vertex that is one fan, and of degenerate faces, take them as they
        are (bit for bit), so a mesh without sharp edges gets its smooth normals.
    prep : PreparedMesh, optional

    Returns
    -------
    corner_normals : (F, 3, 3) float64
        Fan normals at split vertices (equal to the reference's), the smooth normal elsewhere.
    split : (V,) bool
        Vertices whose corners are in more than one fan.
    """
    v, f, valid = prep if prep is not None else prepare(vertices, faces)
    n = len(f)
    out = np.empty((n, 3, 3))
    split = np.zeros(len(v), dtype=bool)
    if n == 0:
        return out, split
    from . import jit
    jit.call(n, _fan_kernel(), _fan_numpy, np.ascontiguousarray(v, dtype=np.float64),
             np.ascontiguousarray(f), np.ascontiguousarray(valid),
             float(np.cos(np.radians(float(crease_angle_deg)))),
             np.ascontiguousarray(smooth_vertex_normals, dtype=np.float64), out, split,
             np.empty(0, dtype=_index_type(3 * n, len(v))))
    return out, split


#: Below this many corners (and vertices) the fan kernel keeps its corner and vertex ids
#: in int32.
INT32_IDS = 2**31


def _index_type(n_corners: int, n_vertices: int):
    return np.int32 if n_corners < INT32_IDS and n_vertices < INT32_IDS else np.int64


def _fan_numpy(v, f, valid, cos_t, smooth_vn, out, split, like=None) -> None:
    """Numpy stand-in of :func:`_fan_kernel`, bit for bit: the same face normals, smooth
    edges and fans (``scipy.sparse.csgraph`` components instead of union-find: the same
    partition), the fan sums accumulated corner by corner in the kernel's order
    (``np.bincount``), corner angles from ``corner_angle_numpy``."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nf = len(f)
    with np.errstate(all="ignore"):
        x, y, nrm = edge_cross(v, f)
        ln = np.sqrt((nrm[:, 0] * nrm[:, 0] + nrm[:, 1] * nrm[:, 1]) + nrm[:, 2] * nrm[:, 2])
        ok = valid & (ln > 0.0) & np.isfinite(ln)
        fn = np.where(ok[:, None], nrm / np.where(ok, ln, 1.0)[:, None], 0.0)
    # each edge a -> b with a < b, as the kernel visits it from a's corner list; smooth where
    # exactly one other valid face has it, running b -> a, within the crease angle
    slot = np.flatnonzero(np.repeat(ok, 3))                  # corner 3 i + k starts edge k
    a = f.reshape(-1)[slot]
    b = f[:, [1, 2, 0]].reshape(-1)[slot]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    order = np.lexsort((hi, lo))
    s_lo, s_hi, s_slot = lo[order], hi[order], slot[order]
    start = np.ones(len(order), dtype=bool)
    start[1:] = (s_lo[1:] != s_lo[:-1]) | (s_hi[1:] != s_hi[:-1])
    group = np.cumsum(start) - 1
    first = start & (np.bincount(group)[group] == 2)
    ia, ib = s_slot[first], s_slot[np.flatnonzero(first) + 1]
    fa, fb = ia // 3, ib // 3
    up = f.reshape(-1)[ia] < f.reshape(-1)[ib]               # ia runs min -> max
    i, g = np.where(up, fa, fb), np.where(up, fb, fa)
    ci, cg = np.where(up, ia, ib), np.where(up, ib, ia)      # edge slots: a -> b in i
    with np.errstate(invalid="ignore"):
        d = (fn[i, 0] * fn[g, 0] + fn[i, 1] * fn[g, 1]) + fn[i, 2] * fn[g, 2]
    opposite = f.reshape(-1)[ia] == f[:, [1, 2, 0]].reshape(-1)[ib]
    smooth = opposite & (d >= cos_t)
    i, g, ci, cg = i[smooth], g[smooth], ci[smooth], cg[smooth]
    # in g the edge runs b -> a: g's corner at a ends its edge slot, at b starts it
    k, kk = ci % 3, cg % 3
    rows = np.concatenate([ci, 3 * i + (k + 1) % 3])
    cols = np.concatenate([3 * g + (kk + 1) % 3, cg])
    graph = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(3 * nf, 3 * nf))
    n_fans, label = connected_components(graph, directed=False)
    # split vertices: their valid corners carry more than one fan
    corner = np.flatnonzero(np.repeat(ok, 3))
    vert, lab = f.reshape(-1)[corner], label[corner]
    srt = np.lexsort((lab, vert))
    vs, ls = vert[srt], lab[srt]
    differs = (vs[1:] == vs[:-1]) & (ls[1:] != ls[:-1])
    split[:] = False
    split[vs[1:][differs]] = True
    # fan sums over the corners at split vertices, face by face, corner by corner
    fan = np.repeat(ok, 3) & split[f.reshape(-1)]
    cid = np.flatnonzero(fan)
    fi, ki = cid // 3, cid % 3
    va, vb, vc = f[fi, ki], f[fi, (ki + 1) % 3], f[fi, (ki + 2) % 3]
    dot = (((v[vb, 0] - v[va, 0]) * (v[vc, 0] - v[va, 0])
            + (v[vb, 1] - v[va, 1]) * (v[vc, 1] - v[va, 1]))
           + (v[vb, 2] - v[va, 2]) * (v[vc, 2] - v[va, 2]))
    w = corner_angle_numpy(ln[fi], dot)
    sums = [np.bincount(label[cid], weights=w * fn[fi, c], minlength=n_fans) for c in range(3)]
    flat = out.reshape(-1, 3)
    flat[:] = np.asarray(smooth_vn, dtype=np.float64)[f.reshape(-1)]
    flat[cid] = unit_sums(*(sm[label[cid]] for sm in sums), np.ones(len(cid), dtype=bool))
