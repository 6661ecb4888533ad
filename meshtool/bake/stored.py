"""The normals as they are stored (float32) and the criteria computed from them.

The flags are computed from the normals exactly as they are written, so a reader that
recomputes the criteria from the file's normals gets the same flags (docs/schema.md).
"""

from __future__ import annotations

import numpy as np

from ..kernels.threads import cast
from ..mesh import Mesh

__all__ = ["stored_normals", "criteria_from_stored"]

def stored_normals(mesh: Mesh) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The normals as they will be written: float32 per vertex, or per corner after a crease split.

    Returns
    -------
    vertex_normals : (V, 3) float32 or None
    corner_normals : (F, 3, 3) float32 or None (only when ``vertex_normals`` is None)
    """
    # new rows filled on the kernel threads; a mesh that holds its stored normals already
    # (Mesh.with_stored_normals) gives them as they are
    if mesh.vertex_normals is not None:
        return cast(mesh.vertex_normals, np.float32, copy=False), None
    return None, cast(mesh.corner_normals, np.float32, copy=False)


def criteria_from_stored(faces, vertex_normals32=None, corner_normals32=None, *,
                         criterion: str = "eta"):
    """Per-face criteria from float32 normals, evaluated in float64.

    ``eta``, ``bound`` and the chosen criterion come from one compiled pass that reads the
    normals through the faces (no (F, 3, 3) gather): :func:`meshtool.face_criteria` with
    ``dtype=float64``.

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
    from ..criteria import face_criteria
    want = ("eta", "bound", criterion)
    if vertex_normals32 is not None:
        return face_criteria(vertex_normals=vertex_normals32, faces=faces, criteria=want,
                             dtype=np.float64)
    return face_criteria(np.asarray(corner_normals32).reshape(-1, 3, 3), criteria=want,
                         dtype=np.float64)
