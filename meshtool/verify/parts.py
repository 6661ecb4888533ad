"""What every reader of :mod:`meshtool.verify` gives: the faces of a file with their flags and
the normals a renderer interpolates over them, as stored."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Part", "fan_triangles", "part_mesh", "face_owner", "tier_indices", "NORMALIZE",
           "SKIP", "MISSING"]

#: Flag values of :attr:`Part.flags`.
NORMALIZE, SKIP, MISSING = 1, 0, -1


@dataclass(frozen=True, eq=False)
class Part:
    """One mesh (a PLY, a glTF primitive, a USD mesh) as stored.

    Attributes
    ----------
    name : str
        Where it is in the file (``mesh 0 primitive 1``, a USD prim path).
    flags : (F,) int8
        Per face of the file: 1 normalize, 0 skip, -1 no flag.
    tri_vertices : (T, 3) int64
        Triangles as a renderer draws them, indices into ``positions``.
    tri_normals : (T, 3) int64
        The same triangles' indices into ``normals`` (per vertex: ``tri_vertices``; per
        corner: the corner numbers).
    positions : (V, 3) float32
    normals : (N, 3) float32 or None
        Dequantized, not made unit; None when the file has none.
    tri_face : (T,) int64 or None
        The face of each triangle (polygons drawn as fans); None = triangle t is face t.
    transform_ok : bool
        False where the mesh is placed under a transform that is not a rotation times a
        uniform scale: no skip flag can hold there.
    source : str
        Where its flags came from (``ply``, ``split``, ``portable``, ``features``,
        ``material``, ``usd primvar``, ``usd subsets``, ``none``).
    tiers : (F,) int8 or None
        Per face the normalization class (issue 16), an index into ``tier_names``; -1 for a
        face without one. None: the part carries no classes.
    tier_names : tuple of str
        The methods of the classes (cheapest first).
    """

    name: str
    flags: np.ndarray
    tri_vertices: np.ndarray
    tri_normals: np.ndarray
    positions: np.ndarray
    normals: np.ndarray | None
    tri_face: np.ndarray | None = None
    transform_ok: bool = True
    source: str = "none"
    tiers: np.ndarray | None = None
    tier_names: tuple = ()

    @property
    def n_faces(self) -> int:
        return int(len(self.flags))


def fan_triangles(counts) -> tuple[np.ndarray, np.ndarray]:
    """Polygons of ``counts`` corners (flat corner numbering) as triangle fans.

    Parameters
    ----------
    counts : (F,) int
        Corners per face; corners of face f are ``offset[f] .. offset[f] + counts[f] - 1``.

    Returns
    -------
    tri_corners : (T, 3) int64
        Corner numbers ``(c0, c_j, c_j+1)``, j = 1 .. k-2, per face in order.
    tri_face : (T,) int64
        The face of each triangle (faces with fewer than 3 corners have none).
    """
    counts = np.asarray(counts, dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]]) if len(counts) else counts
    n_tri = np.maximum(counts - 2, 0)
    tri_face = np.repeat(np.arange(len(counts)), n_tri)
    first = np.concatenate([[0], np.cumsum(n_tri)[:-1]]) if len(counts) else n_tri
    j = np.arange(len(tri_face)) - first[tri_face] + 1
    base = offsets[tri_face]
    return np.stack([base, base + j, base + j + 1], axis=1), tri_face


def part_mesh(part: Part, path: str | None = None):
    """A part's geometry as stored, as the bake sees a mesh: ``(Mesh, vn32, cn32)`` with the
    normals as float32 per vertex (``vn32``, when the part's normals are indexed like its
    vertices) or per corner (``cn32``, (T, 3, 3)); faces are the part's triangles."""
    from ..mesh import Mesh
    per_vertex = part.tri_normals is part.tri_vertices
    vn32 = np.asarray(part.normals, np.float32) if per_vertex else None
    cn32 = None if per_vertex else np.asarray(part.normals, np.float32)[part.tri_normals]
    mesh = Mesh(vertices=np.asarray(part.positions, np.float64), faces=part.tri_vertices,
                vertex_normals=None if vn32 is None else vn32.astype(np.float64),
                corner_normals=None if cn32 is None else cn32.astype(np.float64), path=path)
    return mesh, vn32, cn32


def face_owner(part: Part) -> np.ndarray:
    """(T,) the face of each of the part's triangles."""
    return np.arange(len(part.tri_vertices)) if part.tri_face is None else part.tri_face


def tier_indices(values, n_names: int) -> np.ndarray:
    """Stored class values as (F,) int8 indices; -1 where a value is not a class (NaN, out of
    range, not an integer): such a face has no class."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    ok = np.isfinite(v) & (v == np.rint(v)) & (v >= 0) & (v < n_names)
    out = np.full(v.shape, -1, dtype=np.int8)
    out[ok] = v[ok].astype(np.int8)
    return out
