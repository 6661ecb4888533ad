"""The normals as they are stored (float32) and the criteria computed from them.

The flags are computed from the normals exactly as they are written, so a reader that
recomputes the criteria from the file's normals gets the same flags (docs/schema.md).
"""

from __future__ import annotations

import numpy as np

from ..criteria import CRITERIA, FaceCriteria
from ..kernels.bake_stats import face_eta_bound_stored
from ..mesh import Mesh

__all__ = ["stored_normals", "criteria_from_stored", "CHUNK_FACES"]

#: Faces per chunk when gathering corner normals for the criteria (bounds peak memory).
CHUNK_FACES = 1 << 20


def _criteria_module():
    try:
        from ..kernels import criteria_fast as fast
        if hasattr(fast, "face_eta") and hasattr(fast, "face_bound"):
            return fast
    except ImportError:  # pragma: no cover
        pass
    from ..kernels import criteria as ref
    return ref


def stored_normals(mesh: Mesh) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The normals as they will be written: float32 per vertex, or per corner after a crease split.

    Returns
    -------
    vertex_normals : (V, 3) float32 or None
    corner_normals : (F, 3, 3) float32 or None (only when ``vertex_normals`` is None)
    """
    if mesh.vertex_normals is not None:
        return np.ascontiguousarray(mesh.vertex_normals, dtype=np.float32), None
    return None, np.ascontiguousarray(mesh.corner_normals, dtype=np.float32)


def criteria_from_stored(faces, vertex_normals32=None, corner_normals32=None, *,
                         criterion: str = "eta"):
    """Per-face criteria from float32 normals, evaluated in float64.

    ``eta`` and ``bound`` come from one compiled pass that reads the normals through the
    faces (no (F, 3, 3) gather); another criterion is evaluated on corner normals gathered in
    chunks of :data:`CHUNK_FACES` faces.

    Parameters
    ----------
    faces : (F, 3) int
    vertex_normals32 : (V, 3) float32, optional
    corner_normals32 : (F, 3, 3) float32, optional (when ``vertex_normals32`` is None)
    criterion : str
        Also evaluated when it is not ``eta`` or ``bound``.

    Returns
    -------
    FaceCriteria
        ``eta``, ``bound`` and the chosen criterion filled (float64, +inf where undefined);
        the other fields are None.
    """
    field_name = CRITERIA[criterion]
    faces = np.asarray(faces)
    n = len(faces)
    # eta and bound in one compiled pass that reads the float32 normals through the faces
    eta, bound = face_eta_bound_stored(faces, vertex_normals32, corner_normals32)
    extra = None
    if field_name not in ("eta", "bound"):   # another criterion: gathered in chunks
        from ..kernels import criteria as ref
        mod = _criteria_module()
        extra_fn = getattr(mod, "face_" + field_name, None) or getattr(ref, "face_" + field_name)
        extra = np.empty(n)
        buf = np.empty((min(n, CHUNK_FACES), 3, 3))
        for s in range(0, n, CHUNK_FACES):
            e = min(n, s + CHUNK_FACES)
            cn = buf[: e - s]
            if vertex_normals32 is not None:
                cn[...] = vertex_normals32[faces[s:e]]
            else:
                cn[...] = corner_normals32[s:e]
            extra[s:e] = extra_fn(cn)
    kw = {"eta": eta, "bound": bound, "eta_naive": None, "eta_linear": None,
          "eta_quadratic": None}
    if extra is not None:
        kw[field_name] = extra
    return FaceCriteria(**kw)
