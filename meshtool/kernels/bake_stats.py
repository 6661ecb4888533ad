"""The bake's criteria straight from the stored float32 normals, without per-face temporaries
(compiled kernels in :mod:`meshtool.kernels.criteria_fast`)."""

from __future__ import annotations

import numpy as np

try:
    import numba as _nb
except ImportError:  # pragma: no cover
    _nb = None

__all__ = ["face_eta_bound_stored"]


if _nb is not None:
    # the compiled kernels live in criteria_fast, beside the helpers they inline (numba's cache
    # only notices changes to a kernel's own file)
    from .criteria_fast import _consts, _stored_corner_kernel, _stored_vertex_kernel


#: Below this many faces the kernels run on one thread: waking the pool costs more than it
#: gains (a glTF file of 123 primitives of ~8,500 faces baked 1.4x faster on one thread).
SERIAL_FACES = 1 << 16


def _run(kernel, n, *args):
    if n >= SERIAL_FACES:
        kernel(*args)
        return
    before = _nb.get_num_threads()
    _nb.set_num_threads(1)
    try:
        kernel(*args)
    finally:
        _nb.set_num_threads(before)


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
            _run(_stored_vertex_kernel, n, _readonly(vertex_normals32, np.float32), f, eta,
                 bound, k)
        return eta, bound
    cn = _readonly(corner_normals32, np.float32).reshape(-1, 3, 3)
    eta, bound = np.empty(cn.shape[0]), np.empty(cn.shape[0])
    if cn.shape[0]:
        _run(_stored_corner_kernel, cn.shape[0], cn, eta, bound, k)
    return eta, bound
