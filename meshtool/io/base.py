"""What a format reader returns: :class:`RawMesh`, the file's content before normals are settled."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..asset import FaceSource
from ..resolve import read_file_bytes

__all__ = ["RawMesh", "read_bytes", "decode_text", "parse_numbers", "is_number"]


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
        for glTF in world space (transformed by the inverse-transpose of the node matrix,
        then given back the length they have in the file, so a node's scale is not mistaken
        for non-unit normals).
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
    face_polygon : (F,) int64 or None
        For polygon formats (OBJ, PLY, OFF): index of the polygon of the file each triangle
        came from (triangles of one polygon are consecutive; ``arange(F)`` when all are
        triangles). None for STL and glTF (see ``face_source``).
    vertex_file_index : (V,) int64 or None
        Index of the file's position record each vertex came from, where the reader split
        or welded vertices: OBJ corners with different ``vt``/``vn`` give extra vertices after
        the file's own (vertex ``i < n_file`` is the file's vertex ``i``); STL facet corners
        are welded by exact position. None when vertices are the file's, one to one.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None
    format: str
    path: str
    vertex_attributes: dict = field(default_factory=dict)
    face_source: FaceSource | None = None
    warnings: list = field(default_factory=list)
    face_polygon: np.ndarray | None = None
    vertex_file_index: np.ndarray | None = None


def read_bytes(path) -> bytes:
    """The whole content of ``path``; BadFileError when missing, a folder, unreadable or empty
    (:func:`meshtool.resolve.read_file_bytes`)."""
    return read_file_bytes(path)


def is_number(token) -> bool:
    """Whether a text token (str or bytes) is a number Python's ``float`` reads."""
    try:
        float(token)
        return True
    except ValueError:
        return False


def decode_text(data: bytes, path, warnings: list) -> str:
    """Decode a text format: UTF-8, else Latin-1 (every byte maps to one character) with a
    warning; numbers and keywords are ASCII either way."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        bad = sum(1 for b in data if b >= 0x80)
        warnings.append(f"file is not valid UTF-8 (first bad byte 0x{data[err.start]:02X} at "
                        f"offset {err.start}; {bad} non-ASCII bytes); decoded as Latin-1")
        return data.decode("latin-1")


def parse_numbers(text, dtype=np.float64) -> np.ndarray:
    """All whitespace-separated numbers of ``text`` (str or bytes) as a 1-D array, parsed in C.

    Raises
    ------
    ValueError
        A token that is not a number of ``dtype`` (integers: no decimal point).
    """
    import warnings

    if isinstance(text, (bytes, bytearray)):
        text = text.decode("latin-1")
    if not text or text.isspace():        # np.fromstring("  ", sep=" ") gives [-1.]
        return np.zeros(0, dtype=dtype)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        try:
            return np.fromstring(text, dtype=dtype, sep=" ")
        except DeprecationWarning as err:       # numpy < 2.? warns instead of raising
            raise ValueError(str(err)) from None
