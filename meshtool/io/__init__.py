"""Format adapters: file <-> RawMesh / Mesh + per-face arrays. No numerics here."""

from __future__ import annotations

import os

from ..errors import BadFileError, MeshtoolError, UnsupportedFormatError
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

    The format is chosen by the extension. Readers (each module's docstring says why):

    ========  =====================================================================
    ``.ply``  :func:`meshtool.io.ply_read.read_ply` (numpy; ascii and binary)
    ``.obj``  :func:`meshtool.io.obj_read.read_obj` (numpy; polygons triangulated)
    ``.stl``  :func:`meshtool.io.stl_read.read_stl` (numpy binary, trimesh ascii)
    ``.off``  :func:`meshtool.io.off_read.read_off` (numpy; ascii and "OFF BINARY")
    ``.gltf`` :func:`meshtool.io.gltf_read.read_gltf` (pygltflib + numpy accessors)
    ``.glb``  same as ``.gltf``
    ========  =====================================================================

    Faces are never reordered, merged or dropped; polygons become consecutive triangles in
    their place; degenerate faces stay.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    RawMesh
        ``vertices`` (V, 3) float64, ``faces`` (F, 3) int64 with F >= 1 and every index in
        ``[0, V)``, ``normals`` (V, 3) float64 or None.

    Raises
    ------
    BadFileError
        The file is missing, unreadable, empty, truncated or corrupt, or has no faces (the
        message, ``"PATH: reason"``, says which). No other exception type escapes.
    UnsupportedFormatError
        Unknown extension, or a required glTF extension meshtool cannot decode.
    """
    import numpy as np

    fmt = format_of(path)
    p = os.fspath(path)
    try:
        with np.errstate(all="ignore"):     # NaN/inf in file data: counted in warnings instead
            raw = _reader(fmt)(p)
    except MeshtoolError as err:
        if err.path is None:
            raise err.with_path(p) from err
        raise
    except MemoryError as err:
        raise BadFileError("not enough memory to read the file (corrupt counts or too large)",
                           p) from err
    except RecursionError as err:
        raise BadFileError("structure nested too deeply (corrupt file)", p) from err
    except Exception as err:    # a library failed on bad data: name the file and the reason
        raise BadFileError(f"cannot read {fmt.upper()} file ({type(err).__name__}: {err})",
                           p) from err
    _check(raw, p)
    return raw


def _reader(fmt: str):
    if fmt == "ply":
        from .ply_read import read_ply
        return read_ply
    if fmt == "obj":
        from .obj_read import read_obj
        return read_obj
    if fmt == "stl":
        from .stl_read import read_stl
        return read_stl
    if fmt == "off":
        from .off_read import read_off
        return read_off
    from .gltf_read import read_gltf
    return read_gltf


def _check(raw: RawMesh, path: str) -> None:
    """The RawMesh contract every reader must meet (a failure here is a reader bug or bad data)."""
    import numpy as np

    raw.vertices = np.ascontiguousarray(raw.vertices, dtype=np.float64)
    raw.faces = np.ascontiguousarray(raw.faces, dtype=np.int64)
    if raw.normals is not None:
        raw.normals = np.ascontiguousarray(raw.normals, dtype=np.float64)
    v, f = raw.vertices, raw.faces
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise BadFileError(f"reader produced vertices {v.shape} and faces {f.shape}", path)
    if len(f) == 0:
        raise BadFileError(f"no faces ({len(v)} vertices, 0 triangles)", path)
    if f.min() < 0 or f.max() >= len(v):
        raise BadFileError(f"face vertex indices outside [0, {len(v)})", path)
    if raw.normals is not None and raw.normals.shape != v.shape:
        raise BadFileError(f"normals {raw.normals.shape} do not match vertices {v.shape}", path)
    n_bad = int(np.count_nonzero(~np.isfinite(v).all(axis=1)))
    if n_bad:
        raw.warnings.append(f"{n_bad} vertices with NaN or infinite coordinates")
