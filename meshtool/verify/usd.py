"""Reading the flags of an OpenUSD file (usd-core, through :func:`meshtool.io.usd_read.read_usd`):
the ``meshtool:normalize`` uniform primvar, else the ``meshtool:normalize`` GeomSubsets
(``normalize`` / ``skip``), and the normals as stored (vertex or faceVarying)."""

from __future__ import annotations

import numpy as np

from ..errors import BadFileError
from .gltf import _is_similarity
from .parts import Part, fan_triangles, tier_indices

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


def _tiers(m, record, path):
    """(classes, method names) of a mesh: the ``meshtool:tier`` primvar with the names of
    the mesh's record (or the stage record's parameters), else the ``meshtool:tier``
    subsets (one per class in use, named by method); (None, ()) without classes."""
    from ..kernels.tiers import METHODS, TIER_PROPERTY
    from ..render.tiers import record_methods
    n = m.n_faces
    if m.face_tier is not None and len(m.face_tier) == n:
        names = record_methods(m.record) or record_methods(record)
        if not names or any(x not in METHODS for x in names):
            raise BadFileError(f"mesh {m.path} has a meshtool:tier primvar but no valid method "
                               "names in its record ('tiers')", path)
        return tier_indices(m.face_tier, len(names)), tuple(names)
    subsets = m.subset_faces(f"meshtool:{TIER_PROPERTY}")
    if not subsets:
        return None, ()
    names = tuple(sorted((s for s in subsets if s in METHODS), key=lambda s: METHODS[s].cost))
    tiers = np.full(n, -1, dtype=np.int8)
    for k, name in enumerate(names):
        idx = np.asarray(subsets[name], dtype=np.int64)
        idx = idx[(idx >= 0) & (idx < n)]
        clash = tiers[idx] != -1               # in two subsets: no class
        tiers[idx] = k
        tiers[idx[clash]] = -1
    return tiers, names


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
        tiers, tier_names = _tiers(m, usd.record, path)
        parts.append(Part(name=m.path, flags=flags, tri_vertices=tri_vertices,
                          tri_normals=tri_normals, positions=np.asarray(m.points, np.float32),
                          normals=np.asarray(m.normals, np.float32),
                          tri_face=None if (counts == 3).all() else tri_face,
                          transform_ok=_is_similarity(m.world_matrix), source=source,
                          tiers=tiers, tier_names=tier_names))
        if m.geometry_changed is not None:
            changed = bool(changed) or m.geometry_changed
    return parts, usd.record, changed
