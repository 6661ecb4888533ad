"""The Mesh record every stage passes on.

A :class:`Mesh` holds a triangle mesh in file face order (the face index is the key of every
per-face output), the per-corner normals the criteria read, and where each face came from.
It is validated once, at construction, and its arrays are made read-only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .asset import Asset, FaceSource, MeshCounts, frozen_array as _frozen
from .kernels.geometry import index_dtype, indices_within
from .errors import BadMeshError

__all__ = ["Mesh", "FaceSource"]


@dataclass(frozen=True, eq=False)
class Mesh(MeshCounts):
    """A triangle mesh with per-corner normals, in file face order.

    Attributes
    ----------
    vertices : (V, 3) float64
        Vertex positions (world space for a flattened glTF scene).
    faces : (F, 3) int32 or int64
        Vertex indices of each triangle, in the order of the file: int32 where they came
        as 32-bit signed (or narrower) integers, as a PLY reader gives them, else int64
        (:func:`meshtool.kernels.geometry.index_dtype`).
    corner_normals : (F, 3, 3) float64
        ``corner_normals[f, k]`` is the unit normal at corner ``k`` of face ``f`` (the layout of
        libigl's ``per_corner_normals``). These are what the criteria read. May be passed as
        None when ``vertex_normals`` are given: then it is gathered on first access.
    vertex_normals : (V, 3) float64 or None
        Unit per-vertex normals that ``corner_normals`` were gathered from
        (``corner_normals == vertex_normals[faces]``); None when corners were split at creases.
    normals_source : str
        ``"file"`` (authored), ``"file+angle"`` (authored, some repaired), ``"angle"``,
        ``"area"``, ``"uniform"``, optionally with ``"+crease"``.
    face_degenerate : (F,) bool
        Faces with zero area or a repeated vertex index; they stay in the mesh.
    authored_normals : (V, 3) float64 or None
        The normals of the file made unit length (None when the file has none); vertices whose
        authored normal was zero or NaN hold NaN here.
    vertex_attributes : dict[str, ndarray]
        Other per-vertex data of the input (colours, texture coordinates), kept for writers.
    face_source : FaceSource or None
        For glTF inputs, the node, mesh and primitive of every face.
    path : str or None
        The file the mesh was read from.
    format : str or None
        ``"ply"``, ``"obj"``, ``"stl"``, ``"off"``, ``"gltf"`` or ``"glb"``.
    warnings : tuple of str
        What was wrong with the input and how it was handled (counted).
    asset : Asset or None
        The asset the mesh is the geometric view of (everything else the file carries:
        attributes, materials, comments, glTF instances); None for a mesh built in memory.
    """

    vertices: np.ndarray
    faces: np.ndarray
    corner_normals: np.ndarray
    vertex_normals: np.ndarray | None = None
    normals_source: str = "unknown"
    face_degenerate: np.ndarray | None = None
    authored_normals: np.ndarray | None = None
    vertex_attributes: dict = field(default_factory=dict)
    face_source: FaceSource | None = None
    path: str | None = None
    format: str | None = None
    warnings: tuple = ()
    asset: Asset | None = None

    def __post_init__(self):
        v = np.asarray(self.vertices)
        f = np.asarray(self.faces)
        if v.ndim != 2 or v.shape[1] != 3:
            raise BadMeshError(f"vertices must have shape (V, 3), got {v.shape}", self.path)
        if f.ndim != 2 or f.shape[1] != 3:
            raise BadMeshError(f"faces must have shape (F, 3), got {f.shape}", self.path)
        if not indices_within(f, len(v)):
            bad = int(np.count_nonzero((f < 0) | (f >= len(v))))
            raise BadMeshError(
                f"{bad} face vertex indices out of range [0, {len(v)})", self.path)
        object.__setattr__(self, "vertices", _frozen(v, np.float64))
        object.__setattr__(self, "faces", _frozen(f, index_dtype(f)))
        object.__setattr__(self, "vertex_normals", _frozen(self.vertex_normals))
        if self.corner_normals is None:
            vn = self.vertex_normals
            if vn is None or vn.shape != (len(v), 3):
                raise BadMeshError("corner_normals may only be omitted when vertex_normals "
                                   f"of shape ({len(v)}, 3) are given", self.path)
            # gathered on first access (__getattr__): a bake that reads vertex normals never
            # pays the (F, 3, 3) float64 array (72 bytes a face)
            object.__delattr__(self, "corner_normals")
        else:
            cn = np.asarray(self.corner_normals)
            if cn.shape != (len(f), 3, 3):
                raise BadMeshError(
                    f"corner_normals must have shape ({len(f)}, 3, 3), got {cn.shape}", self.path)
            object.__setattr__(self, "corner_normals", _frozen(cn))
        object.__setattr__(self, "authored_normals", _frozen(self.authored_normals))
        if self.face_degenerate is None:
            from .kernels.geometry import face_areas_and_degenerate
            area, degenerate = face_areas_and_degenerate(self.vertices, self.faces)
            object.__setattr__(self, "face_degenerate", degenerate)
            object.__setattr__(self, "_face_areas", _frozen(area))
        object.__setattr__(self, "face_degenerate", _frozen(self.face_degenerate, bool))
        object.__setattr__(self, "warnings", tuple(self.warnings))

    def __getattr__(self, name):
        # only reached for attributes not set on the instance: the lazy corner normals
        d = self.__dict__
        if name == "corner_normals" and d.get("vertex_normals") is not None and "faces" in d:
            f = d["faces"]
            cn = np.take(d["vertex_normals"], f.ravel(), axis=0).reshape(f.shape[0], 3, 3)
            cn = _frozen(cn)
            object.__setattr__(self, "corner_normals", cn)
            object.__setattr__(self, "_corner_gathered", True)
            return cn
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def face_areas(self) -> np.ndarray:
        """(F,) float64 triangle areas (0 for degenerate faces)."""
        cached = self.__dict__.get("_face_areas")
        if cached is not None:           # computed with face_degenerate at construction
            return cached
        from .kernels.geometry import face_areas
        area = _frozen(face_areas(self.vertices, self.faces))
        object.__setattr__(self, "_face_areas", area)
        return area

    def release_caches(self) -> None:
        """Drop what the mesh computed on the side and keeps: the face areas (8 bytes a face,
        computed with ``face_degenerate``) and the corner normals gathered from
        ``vertex_normals`` on first access (72 bytes a face; never corner normals passed in). Both are computed again on next access, with the same
        values; a pipeline that is done with them (``bake_file`` before it writes) lowers its
        peak memory."""
        d = self.__dict__
        d.pop("_face_areas", None)
        if d.pop("_corner_gathered", False):          # not corner normals given at construction
            d.pop("corner_normals", None)

    def with_stored_normals(self) -> "Mesh":
        """The same mesh with its normals rounded to float32, as a bake stores them and reads
        them back (:func:`meshtool.bake.stored.stored_normals` returns these as they are):
        the flags, criteria and outputs of a bake of either are the same, bit for bit. For a
        pipeline that only bakes (``bake_file``): the float64 normals (12 bytes a face) are
        not kept. The face areas computed at construction come along."""
        from .kernels.threads import cast
        name = "vertex_normals" if self.vertex_normals is not None else "corner_normals"
        normals = getattr(self, name)
        if normals.dtype == np.float32:
            return self
        # corner normals gathered from vertex normals are not kept (None: gathered again)
        out = self.replace(**{"corner_normals": None, name: cast(normals, np.float32)})
        area = self.__dict__.get("_face_areas")
        if area is not None:
            object.__setattr__(out, "_face_areas", area)
        return out

    def replace(self, **changes) -> "Mesh":
        """Return a copy with some fields replaced (validated again)."""
        from dataclasses import replace
        return replace(self, **changes)
