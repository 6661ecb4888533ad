"""The bake's criteria straight from the stored float32 normals, without per-face temporaries:
the fused pass of :mod:`meshtool.kernels.criteria_fast` evaluated in float64."""

from __future__ import annotations

import numpy as np

__all__ = ["face_eta_bound_stored"]


def face_eta_bound_stored(faces, vertex_normals32=None, corner_normals32=None):
    """Paper eq. (1) and the exact bound per face, in float64, from float32 stored normals.

    The same values as ``face_eta``/``face_bound`` on the float64 corner normals
    ``vertex_normals32.astype(float64)[faces]``, without building that (F, 3, 3) array: each
    face reads its three vertex normals and widens them (``criteria_fast.fused(...,
    dtype=float64)``).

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

    Raises
    ------
    IndexError
        A face index outside [0, V).
    """
    try:
        from .criteria_fast import fused
    except ImportError:  # pragma: no cover - numba missing: the numpy reference
        from .criteria import face_bound, face_eta
        cn = (np.asarray(vertex_normals32, dtype=np.float64)[np.asarray(faces)]
              if vertex_normals32 is not None
              else np.asarray(corner_normals32, dtype=np.float64))
        return face_eta(cn), face_bound(cn)
    if vertex_normals32 is not None:
        out = fused(vertex_normals=np.asarray(vertex_normals32, dtype=np.float32), faces=faces,
                    want=("eta", "bound"), dtype=np.float64)
    else:
        out = fused(np.asarray(corner_normals32, dtype=np.float32).reshape(-1, 3, 3),
                    want=("eta", "bound"), dtype=np.float64)
    return out["eta"], out["bound"]
