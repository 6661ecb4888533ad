"""Reading the flags of an OpenUSD file (usd-core, through :func:`meshtool.io.usd_read.read_usd`):
the ``meshtool:normalize`` uniform primvar, else the ``meshtool:normalize`` GeomSubsets
(``normalize`` / ``skip``), and the normals as stored (vertex or faceVarying)."""

from __future__ import annotations

import numpy as np

from ..errors import BadFileError
from .gltf import _is_similarity
from .parts import Part, fan_triangles

__all__ = ["read_usd_parts"]


def _flags(m) -> tuple[np.ndarray, str]:
    n = m.n_faces
    flags = np.full(n, -1, dtype=np.int8)
    if m.face_normalize is not None and len(m.face_normalize) == n:
        return np.where(np.asarray(m.face_normalize) == 0, 0, 1).astype(np.int8), "usd primvar"
    subsets = m.subset_faces("meshtool:normalize")
    if not subsets:
        return flags, "none"
    for name, value in (("normalize", 1), ("skip", 0)):
        idx = np.asarray(subsets.get(name, []), dtype=np.int64)
        idx = idx[(idx >= 0) & (idx < n)]
        clash = flags[idx] != -1              # in both subsets: no flag
        flags[idx] = value
        flags[idx[clash]] = -1
    return flags, "usd subsets"


def read_usd_parts(path) -> tuple[list, dict | None, bool | None]:
    """Every UsdGeom.Mesh of a USD file with its flags, the bake record, and whether any
    mesh's geometry differs from the checksum in its record (None: no checksum).

    Raises
    ------
    BadFileError
        Cannot be opened; a mesh without normals or with inconsistent counts.
    MeshtoolError
        usd-core is not installed.
    """
    from ..io.usd_read import read_usd
    usd = read_usd(path)
    parts, changed = [], None
    for m in usd.meshes:
        counts = np.asarray(m.face_vertex_counts, dtype=np.int64)
        fvi = np.asarray(m.face_vertex_indices, dtype=np.int64)
        corners, tri_face = fan_triangles(counts)
        tri_vertices = fvi[corners] if len(corners) else np.zeros((0, 3), np.int64)
        if m.normals is None:
            raise BadFileError(f"mesh {m.path} has no normals: nothing to verify the flags "
                               "against", path)
        if m.normals_interpolation == "faceVarying":
            tri_normals = corners
        elif m.normals_interpolation in ("vertex", "varying"):
            tri_normals = tri_vertices
        else:
            raise BadFileError(f"mesh {m.path}: normals of interpolation "
                               f"{m.normals_interpolation!r} (vertex or faceVarying needed)", path)
        if tri_normals.size and tri_normals.max() >= len(m.normals):
            raise BadFileError(f"mesh {m.path}: fewer normals than its faces need", path)
        flags, source = _flags(m)
        parts.append(Part(name=m.path, flags=flags, tri_vertices=tri_vertices,
                          tri_normals=tri_normals, positions=np.asarray(m.points, np.float32),
                          normals=np.asarray(m.normals, np.float32),
                          tri_face=None if (counts == 3).all() else tri_face,
                          transform_ok=_is_similarity(m.world_matrix), source=source))
        if m.geometry_changed is not None:
            changed = bool(changed) or m.geometry_changed
    return parts, usd.record, changed
