"""Bake kernel without per-face temporaries (numba): the criteria straight from the stored
normals."""

from __future__ import annotations

import numpy as np

try:
    import numba as _nb
except ImportError:  # pragma: no cover
    _nb = None

__all__ = ["face_eta_bound_stored"]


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
        f = _readonly(faces, np.int64)      # one signature (Mesh faces are int64 already)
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
