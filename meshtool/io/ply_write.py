"""Binary PLY writer for baked meshes (schema "meshtool/1", docs/schema.md).

The bytes follow trimesh's ``export_ply`` exactly (one numpy structured array per element,
``tobytes``, the same header lines; a test checks byte equality), which is the fast path
SCHEMA.md measured (0.23 s for 1.3M faces, against 6.3 s for plyfile's writer). It is written
here rather than called so that the vertex properties keep their names and types (colours as
``uchar red green blue alpha``, texture coordinates as ``float s t``) and no trimesh object,
hash or cache is built for a write.
"""

from __future__ import annotations

import json

import numpy as np

from ..errors import BadMeshError

__all__ = ["ply_bytes", "write_ply", "read_ply_record", "RECORD_PREFIX", "FACE_PROPERTIES"]

#: Header comment carrying the bake record (parameters, input stamp, statistics) as JSON.
RECORD_PREFIX = "comment meshtool "

#: Characters of the record per comment line (vcglib/MeshLab fail on header lines of ~1000).
RECORD_LINE = 200

#: Face properties written after ``vertex_indices``, all float32 (libigl aborts on mixed types).
FACE_PROPERTIES = ("eta", "bound", "normalize", "quality")

_PLY_TYPES = {
    np.dtype("int8"): "char", np.dtype("uint8"): "uchar", np.dtype("int16"): "short",
    np.dtype("uint16"): "ushort", np.dtype("int32"): "int", np.dtype("uint32"): "uint",
    np.dtype("float32"): "float", np.dtype("float64"): "double",
}


def _ply_type(dtype) -> str:
    dt = np.dtype(dtype).newbyteorder("=")
    if dt not in _PLY_TYPES:
        raise BadMeshError(f"cannot write a PLY property of dtype {dtype}")
    return _PLY_TYPES[dt]


def _header(vertices, faces, face_properties, vertex_properties, record):
    """The header bytes, the packed record dtypes and the checked vertex and face properties."""
    n_v, n_f = len(vertices), len(faces)
    vprops = {k: np.asarray(a) for k, a in (vertex_properties or {}).items()}
    header = ["ply\n", "format binary_little_endian 1.0\n"]
    if record is not None:
        text = json.dumps(record, separators=(",", ":"), sort_keys=True, allow_nan=False)
        if "\n" in text or "\r" in text:  # pragma: no cover - json.dumps escapes them
            raise ValueError("record must serialise to one line")
        # one JSON document cut into comment lines: MeshLab's header parser rejects long lines
        header += [RECORD_PREFIX + text[i:i + RECORD_LINE] + "\n"
                   for i in range(0, len(text), RECORD_LINE)]
    header += [f"element vertex {n_v}\n", "property float x\n", "property float y\n",
               "property float z\n", "property float nx\n", "property float ny\n",
               "property float nz\n"]
    vdtype = [("vertex", "<f4", (3,)), ("normals", "<f4", (3,))]
    for name, arr in vprops.items():
        if arr.shape != (n_v,):
            raise BadMeshError(f"vertex property {name!r} must have shape ({n_v},), got {arr.shape}")
        header.append(f"property {_ply_type(arr.dtype)} {name}\n")
        vdtype.append((name, arr.dtype.newbyteorder("<")))
    header += [f"element face {n_f}\n", "property list uchar int vertex_indices\n"]
    fdtype = [("count", "<u1"), ("index", "<i4", (3,))]
    for name in face_properties:
        header.append(f"property float {name}\n")
        fdtype.append((name, "<f4"))
    header.append("end_header\n")

    if n_f and faces.max(initial=0) > np.iinfo(np.int32).max:  # pragma: no cover
        raise BadMeshError("vertex index does not fit PLY int")
    fprops = {k: np.asarray(a) for k, a in face_properties.items()}
    for name, arr in fprops.items():
        if arr.shape != (n_f,):
            raise BadMeshError(f"face property {name!r} must have shape ({n_f},), got {arr.shape}")
    return "".join(header).encode("ascii"), np.dtype(vdtype), np.dtype(fdtype), vprops, fprops


def _blocks(vertices, faces, vertex_normals, face_properties, vprops, vdtype, fdtype,
            rows: int | None):
    """The element blocks, ``rows`` records at a time (one reused buffer per element), or
    each element in one block when ``rows`` is None."""
    n_v, n_f = len(vertices), len(faces)
    step = max(1, rows or max(n_v, n_f, 1))
    vpack = np.empty(min(n_v, step) if rows else 0, dtype=vdtype)
    for s in range(0, n_v, step):
        e = min(n_v, s + step)
        pack = vpack[: e - s] if rows else np.empty(e - s, dtype=vdtype)
        pack["vertex"] = vertices[s:e]
        pack["normals"] = vertex_normals[s:e]
        for name, arr in vprops.items():
            pack[name] = arr[s:e]
        yield memoryview(pack).cast("B")
    fpack = np.empty(min(n_f, step) if rows else 0, dtype=fdtype)
    for s in range(0, n_f, step):
        e = min(n_f, s + step)
        pack = fpack[: e - s] if rows else np.empty(e - s, dtype=fdtype)
        pack["count"] = 3
        pack["index"] = faces[s:e]
        with np.errstate(over="ignore"):   # beyond float32: inf, as astype gives
            for name, arr in face_properties.items():
                pack[name] = arr[s:e]          # cast to float32 as astype does
        yield memoryview(pack).cast("B")


def ply_bytes(vertices, faces, vertex_normals, *, face_properties: dict,
              vertex_properties: dict | None = None, record: dict | None = None) -> list:
    """Encode a baked mesh as binary little-endian PLY.

    Parameters
    ----------
    vertices : (V, 3) float
        Written as float32 ``x y z``.
    faces : (F, 3) int
        Written as ``property list uchar int vertex_indices``.
    vertex_normals : (V, 3) float32
        Written as ``nx ny nz``: the normals the flags were computed from.
    face_properties : dict[str, (F,) array]
        Extra face properties in order (e.g. ``eta bound normalize quality``), cast to float32.
    vertex_properties : dict[str, (V,) array], optional
        Extra scalar vertex properties in order, written in their own dtype.
    record : dict, optional
        JSON-serialisable bake record, written as ``comment meshtool ...`` header lines (the JSON
        text cut into pieces of :data:`RECORD_LINE` characters, concatenated on reading).

    Returns
    -------
    list of bytes
        Header and element blocks (write them in order; ``b"".join`` for one buffer).
    """
    vertices, faces = np.asarray(vertices), np.asarray(faces)
    head, vdtype, fdtype, vprops, fprops = _header(vertices, faces, face_properties,
                                                   vertex_properties, record)
    return [head, *_blocks(vertices, faces, vertex_normals, fprops, vprops, vdtype, fdtype,
                           None)]


#: Records per block when writing a file (bounds the packed copies: ~29 MiB of faces).
WRITE_ROWS = 1 << 20


def write_ply(path, vertices, faces, vertex_normals, *, face_properties: dict,
              vertex_properties: dict | None = None, record: dict | None = None) -> None:
    """Write :func:`ply_bytes` to ``path`` atomically (temporary file, fsync, rename), packing
    :data:`WRITE_ROWS` records at a time."""
    from .atomic import atomic_path
    vertices, faces = np.asarray(vertices), np.asarray(faces)
    head, vdtype, fdtype, vprops, fprops = _header(vertices, faces, face_properties,
                                                   vertex_properties, record)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(head)
            for block in _blocks(vertices, faces, vertex_normals, fprops, vprops, vdtype,
                                 fdtype, WRITE_ROWS):
                fh.write(block)


def read_ply_record(path) -> dict | None:
    """The bake record in a PLY header written by meshtool, or None (not ours / unreadable)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(65536)
    except OSError:
        return None
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return None
    parts = [line[len(RECORD_PREFIX):] for line in head[:end].decode("ascii", "replace").split("\n")
             if line.startswith(RECORD_PREFIX)]
    if not parts:
        return None
    try:
        rec = json.loads("".join(parts))
    except ValueError:
        return None
    return rec if isinstance(rec, dict) else None
