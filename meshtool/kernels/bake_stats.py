"""Bake kernels without per-face temporaries (numba): the criteria straight from the stored
normals, and the per-mesh sums the statistics need."""

from __future__ import annotations

import numpy as np

try:
    import numba as _nb
except ImportError:  # pragma: no cover
    _nb = None

__all__ = ["area_sums", "face_eta_bound_stored"]


def _area_sums_py(vertices, faces, skip):
    a = vertices[faces[:, 0]]
    e1 = vertices[faces[:, 1]] - a
    e2 = vertices[faces[:, 2]] - a
    c = np.cross(e1, e2)
    area = 0.5 * np.sqrt(np.einsum("ij,ij->i", c, c))
    area = np.where(np.isfinite(area), area, 0.0)
    return float(area.sum()), float(area[skip].sum())


if _nb is not None:
    @_nb.njit(cache=True, nogil=True)
    def _area_sums_nb(vertices, faces, skip):  # pragma: no cover - compiled
        total = 0.0
        skipped = 0.0
        for i in range(faces.shape[0]):
            a, b, c = faces[i, 0], faces[i, 1], faces[i, 2]
            e1x = vertices[b, 0] - vertices[a, 0]
            e1y = vertices[b, 1] - vertices[a, 1]
            e1z = vertices[b, 2] - vertices[a, 2]
            e2x = vertices[c, 0] - vertices[a, 0]
            e2y = vertices[c, 1] - vertices[a, 1]
            e2z = vertices[c, 2] - vertices[a, 2]
            cx = e1y * e2z - e1z * e2y
            cy = e1z * e2x - e1x * e2z
            cz = e1x * e2y - e1y * e2x
            area = 0.5 * np.sqrt(cx * cx + cy * cy + cz * cz)
            if not np.isfinite(area):
                area = 0.0
            total += area
            if skip[i]:
                skipped += area
        return total, skipped


def area_sums(vertices, faces, skip) -> tuple[float, float]:
    """Total surface area and the area of the faces in ``skip``.

    Parameters
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    skip : (F,) bool

    Returns
    -------
    total, skipped : float
        Sums of the triangle areas ``|e1 x e2| / 2``; a non-finite area counts as 0. Callers
        that need robustness to coordinates beyond ~1e150 use
        :func:`meshtool.kernels.geometry.face_areas` (scale-robust) instead.
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    s = np.ascontiguousarray(skip, dtype=np.bool_)
    if _nb is None or len(f) == 0:
        return _area_sums_py(v, f, s)
    t, k = _area_sums_nb(v, f, s)
    return float(t), float(k)


if _nb is not None:
    from numba import prange as _prange

    from .criteria_fast import _bound, _consts, _edge, _nsq64, _ok

    _EB = dict(cache=True, error_model="numpy", parallel=True)

    @_nb.njit(inline="always", cache=True, error_model="numpy")
    def _eb_face(ax, ay, az, bx, by, bz, cx, cy, cz, k):  # pragma: no cover - compiled
        na, nb, nc = _nsq64(ax, ay, az), _nsq64(bx, by, bz), _nsq64(cx, cy, cz)
        ok = _ok(na, nb, nc)
        eta = ((_edge(ax, ay, az, bx, by, bz, k) + _edge(ax, ay, az, cx, cy, cz, k))
               + _edge(bx, by, bz, cx, cy, cz, k))
        bound = _bound(ax, ay, az, bx, by, bz, cx, cy, cz, na, nb, nc, k)
        return (eta if ok else k[9]), (bound if ok else k[9])

    @_nb.njit(**_EB)
    def _eb_vertex_kernel(vn, faces, eta, bound, k):  # pragma: no cover - compiled
        for i in _prange(faces.shape[0]):
            a, b, c = faces[i, 0], faces[i, 1], faces[i, 2]
            eta[i], bound[i] = _eb_face(
                np.float64(vn[a, 0]), np.float64(vn[a, 1]), np.float64(vn[a, 2]),
                np.float64(vn[b, 0]), np.float64(vn[b, 1]), np.float64(vn[b, 2]),
                np.float64(vn[c, 0]), np.float64(vn[c, 1]), np.float64(vn[c, 2]), k)

    @_nb.njit(**_EB)
    def _eb_corner_kernel(cn, eta, bound, k):  # pragma: no cover - compiled
        for i in _prange(cn.shape[0]):
            eta[i], bound[i] = _eb_face(
                np.float64(cn[i, 0, 0]), np.float64(cn[i, 0, 1]), np.float64(cn[i, 0, 2]),
                np.float64(cn[i, 1, 0]), np.float64(cn[i, 1, 1]), np.float64(cn[i, 1, 2]),
                np.float64(cn[i, 2, 0]), np.float64(cn[i, 2, 1]), np.float64(cn[i, 2, 2]), k)


def _readonly(a, dtype):
    a = np.ascontiguousarray(a, dtype=dtype).view()
    a.setflags(write=False)      # one compiled signature for writable and read-only inputs
    return a


def face_eta_bound_stored(faces, vertex_normals32=None, corner_normals32=None):
    """Paper eq. (1) and the exact bound per face, in float64, from float32 stored normals.

    The same values as ``face_eta``/``face_bound`` of :mod:`meshtool.kernels.criteria_fast`
    on the float64 corner normals ``vertex_normals32.astype(float64)[faces]``, without
    building that (F, 3, 3) array: each face reads its three vertex normals and widens them.

    Parameters
    ----------
    faces : (F, 3) int
    vertex_normals32 : (V, 3) float32, optional
    corner_normals32 : (F, 3, 3) float32, optional
        Used when ``vertex_normals32`` is None (crease-split normals).

    Returns
    -------
    eta, bound : (F,) float64
        +inf where undefined (a zero, huge or non-finite normal).
    """
    if _nb is None:  # pragma: no cover - numba missing: the numpy reference
        from .criteria import face_bound, face_eta
        cn = (np.asarray(vertex_normals32, dtype=np.float64)[np.asarray(faces)]
              if vertex_normals32 is not None
              else np.asarray(corner_normals32, dtype=np.float64))
        return face_eta(cn), face_bound(cn)
    k = _consts(np.float64)
    k.setflags(write=False)
    if vertex_normals32 is not None:
        f = np.asarray(faces)
        f = _readonly(f, np.int64 if f.dtype.itemsize > 4 else np.int32)
        n = f.shape[0]
        if f.size and (f.min() < 0 or f.max() >= len(vertex_normals32)):   # no bounds checks
            raise IndexError(f"face vertex indices out of range [0, {len(vertex_normals32)})")
        eta, bound = np.empty(n), np.empty(n)
        if n:
            _eb_vertex_kernel(_readonly(vertex_normals32, np.float32), f, eta, bound, k)
        return eta, bound
    cn = _readonly(corner_normals32, np.float32).reshape(-1, 3, 3)
    eta, bound = np.empty(cn.shape[0]), np.empty(cn.shape[0])
    if cn.shape[0]:
        _eb_corner_kernel(cn, eta, bound, k)
    return eta, bound
