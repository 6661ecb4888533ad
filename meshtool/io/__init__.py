"""Format adapters: file <-> RawMesh / Mesh + per-face arrays. No numerics here."""

from __future__ import annotations

import os

from ..errors import BadFileError, UnsupportedFormatError
from .base import RawMesh

__all__ = ["read_mesh", "RawMesh", "MESH_EXTENSIONS", "format_of"]

#: File extensions meshtool reads (lower case, with the dot).
MESH_EXTENSIONS = (".ply", ".obj", ".stl", ".off", ".gltf", ".glb")


def format_of(path) -> str:
    """The format family of a path from its extension (``"ply"``, ..., ``"glb"``)."""
    ext = os.path.splitext(str(path))[1].lower()
    if ext not in MESH_EXTENSIONS:
        raise UnsupportedFormatError(
            f"unsupported file extension {ext or '(none)'!r}; meshtool reads "
            + ", ".join(MESH_EXTENSIONS), path)
    return ext[1:]


def read_mesh(path) -> RawMesh:
    """Read a mesh file into a :class:`RawMesh` (file face order, authored normals as stored).

    Raises
    ------
    BadFileError
        The file is missing, unreadable, truncated or corrupt (the message says which).
    UnsupportedFormatError
        Unknown extension, or a required glTF extension meshtool cannot decode.
    """
    raise NotImplementedError  # filled by the io adapters
