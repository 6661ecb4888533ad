"""What a format reader returns: :class:`RawMesh`, the file's content before normals are settled."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..mesh import FaceSource


@dataclass(eq=False)
class RawMesh:
    """A mesh as read from a file, in file face order, before normals are chosen.

    Attributes
    ----------
    vertices : (V, 3) float64
        Positions (for glTF: flattened to world space with node transforms).
    faces : (F, 3) int64
        Triangles in file order (polygons triangulated in place, strips/fans converted).
    normals : (V, 3) float64 or None
        Authored vertex normals exactly as decoded (not yet unit length; may hold zeros/NaN);
        for glTF in world space (transformed by the inverse-transpose of the node matrix).
        None when the file has none (STL facet normals are not vertex normals: None).
    vertex_attributes : dict[str, ndarray]
        Other per-vertex arrays worth keeping for writers (e.g. ``"red"``, ``"texcoord"``),
        each with first dimension V.
    face_source : FaceSource or None
        For glTF: node, mesh, primitive and local face index of every face.
    format : str
        ``"ply"``, ``"obj"``, ``"stl"``, ``"off"``, ``"gltf"`` or ``"glb"``.
    path : str
    warnings : list of str
        Problems found and how they were handled, each counted ("3 faces ... dropped" is not
        allowed: faces are never dropped).
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None
    format: str
    path: str
    vertex_attributes: dict = field(default_factory=dict)
    face_source: FaceSource | None = None
    warnings: list = field(default_factory=list)
