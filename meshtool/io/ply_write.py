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
    vertices = np.asarray(vertices)
    faces = np.asarray(faces)
    n_v, n_f = len(vertices), len(faces)
    vprops = dict(vertex_properties or {})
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
        arr = np.asarray(arr)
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

    vpack = np.empty(n_v, dtype=vdtype)
    vpack["vertex"] = vertices
    vpack["normals"] = vertex_normals
    for name, arr in vprops.items():
        vpack[name] = arr
    fpack = np.empty(n_f, dtype=fdtype)
    fpack["count"] = 3
    if n_f and faces.max(initial=0) > np.iinfo(np.int32).max:  # pragma: no cover
        raise BadMeshError("vertex index does not fit PLY int")
    fpack["index"] = faces
    for name, arr in face_properties.items():
        arr = np.asarray(arr)
        if arr.shape != (n_f,):
            raise BadMeshError(f"face property {name!r} must have shape ({n_f},), got {arr.shape}")
        fpack[name] = arr.astype(np.float32, copy=False)
    return ["".join(header).encode("ascii"), memoryview(vpack).cast("B"),
            memoryview(fpack).cast("B")]


def write_ply(path, vertices, faces, vertex_normals, *, face_properties: dict,
              vertex_properties: dict | None = None, record: dict | None = None) -> None:
    """Write :func:`ply_bytes` to ``path`` atomically (temporary file, fsync, rename)."""
    from .atomic import atomic_path
    chunks = ply_bytes(vertices, faces, vertex_normals, face_properties=face_properties,
                       vertex_properties=vertex_properties, record=record)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            for c in chunks:
                fh.write(c)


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
