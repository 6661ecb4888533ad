"""Format adapters: a file -> :class:`~meshtool.asset.Asset` (readers), an Asset + the per-face
arrays it is given -> a file (writers). No flags are decided here, and nothing here imports
the bake or batch layers (tests/test_layers.py)."""

from __future__ import annotations

import os

import numpy as np

from ..asset import Asset
from ..errors import BadFileError, MeshtoolError, UnsupportedFormatError
from ..kernels.geometry import finite_rows, index_dtype, indices_within
from ..resolve import Resolver
from . import gltf_read, obj_read, off_read, ply_read, stl_read
from .base import RawMesh

__all__ = ["read_asset", "read_mesh", "RawMesh", "MESH_EXTENSIONS", "format_of"]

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


def read_asset(path, *, resolver: Resolver | None = None) -> Asset:
    """Read a mesh file into an :class:`~meshtool.asset.Asset` (file face order, every
    attribute, material and comment the file carries).

    The format is chosen by the extension. Readers (each module's docstring says why):

    ========  =====================================================================
    ``.ply``  :func:`meshtool.io.ply_read.read_ply` (numpy; ascii and binary)
    ``.obj``  :func:`meshtool.io.obj_read.read_obj` (numpy; polygons triangulated; mtl)
    ``.stl``  :func:`meshtool.io.stl_read.read_stl` (numpy binary, trimesh ascii)
    ``.off``  :func:`meshtool.io.off_read.read_off` (numpy; ascii token stream, binary)
    ``.gltf`` :func:`meshtool.io.gltf_read.read_gltf` (the glTF layer, mesh space)
    ``.glb``  same as ``.gltf``
    ========  =====================================================================

    Faces are never reordered, merged or dropped; polygons become consecutive triangles in
    their place; degenerate faces stay.

    Parameters
    ----------
    path : str or os.PathLike
    resolver : meshtool.resolve.Resolver, optional
        Where the file's resources (glTF buffers and images, OBJ ``mtllib`` and maps, PLY
        ``TextureFile``) may come from; default: the file's own folder, refusing the rest.

    Returns
    -------
    Asset
        ``vertices`` (V, 3) float64, ``faces`` (F, 3) int32 or int64
        (:func:`meshtool.kernels.geometry.index_dtype`) with F >= 1 and every index in
        ``[0, V)``, ``normals`` (V, 3) float64 or None.

    Raises
    ------
    BadFileError
        The file is missing, unreadable, empty, truncated or corrupt, has no faces, or refers
        to a resource outside its folder (the message, ``"PATH: reason"``, says which). No
        other exception type escapes.
    UnsupportedFormatError
        Unknown extension, or a required glTF extension meshtool cannot decode.
    """
    fmt = format_of(path)
    p = os.fspath(path)
    try:
        if resolver is None:
            resolver = Resolver(p)
        with np.errstate(all="ignore"):     # NaN/inf in file data: counted in warnings instead
            asset = _reader(fmt)(p, resolver)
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
    return _check(asset, p)


def read_mesh(path, *, resolver: Resolver | None = None) -> Asset:
    """:func:`read_asset` (the name earlier versions used; it returned the same fields)."""
    return read_asset(path, resolver=resolver)


def _reader(fmt: str):
    return {"ply": ply_read.read_ply, "obj": obj_read.read_obj, "stl": stl_read.read_stl,
            "off": off_read.read_off, "gltf": gltf_read.read_gltf,
            "glb": gltf_read.read_gltf}[fmt]


def _check(asset: Asset, path: str) -> Asset:
    """The Asset contract every reader must meet (a failure here is a reader bug or bad data)."""
    v, f = asset.vertices, asset.faces
    if v.dtype != np.float64 or not v.flags.c_contiguous:
        v = np.ascontiguousarray(v, dtype=np.float64)
    idx = index_dtype(f)
    if f.dtype != idx or not f.flags.c_contiguous:
        f = np.ascontiguousarray(f, dtype=idx)
    n = asset.normals
    if n is not None and (n.dtype != np.float64 or not n.flags.c_contiguous):
        n = np.ascontiguousarray(n, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise BadFileError(f"reader produced vertices {v.shape} and faces {f.shape}", path)
    if len(f) == 0:
        raise BadFileError(f"no faces ({len(v)} vertices, 0 triangles)", path)
    if not indices_within(f, len(v)):
        raise BadFileError(f"face vertex indices outside [0, {len(v)})", path)
    if n is not None and n.shape != v.shape:
        raise BadFileError(f"normals {n.shape} do not match vertices {v.shape}", path)
    warnings = list(asset.warnings)
    n_bad = len(v) - int(np.count_nonzero(finite_rows(v)))
    if n_bad:
        warnings.append(f"{n_bad} vertices with NaN or infinite coordinates")
    return asset.replace(vertices=v, faces=f, normals=n, warnings=tuple(warnings))
