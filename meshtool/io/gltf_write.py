"""glTF / GLB writer for baked flags (schema "meshtool/1", docs/schema.md).

Works on the file's JSON as a plain dict (no round trip through an object model), so that
everything meshtool does not touch is written back exactly: materials, textures, images,
samplers, nodes, skins, animations, morph targets, extensions and extras.

Layouts
-------
``split`` (default)
    Each triangle primitive becomes two primitives that share the original vertex attribute
    accessors: faces with normalize = 1 first (material: a clone of the primitive's material),
    then the faces that may skip. ``extras.meshtool`` on each primitive, per-face eta and source
    face order in the mesh's ``extras.meshtool``. NORMAL is float32 unit vectors (the original
    accessor when it already holds exactly those values, else a new accessor).
``portable``
    Each triangle primitive is unwelded (3 vertices per face, every attribute and morph target
    gathered) and gets float vertex attributes ``_ETA`` and ``_NORMALIZE``.

Flags are computed per primitive in MESH space: the criteria are invariant under node
transforms that are a rotation times a uniform scale. A mesh instanced under any other node
transform gets a warning and all its flags set to 1 (normalize everywhere), because such a
transform changes the lengths of the interpolated normals the renderer sees.
"""

from __future__ import annotations

import base64
import copy
import json
import os
import struct
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from ..errors import BadFileError, BadMeshError, BadParameterError, UnsupportedFormatError
from ..guard import merge_effects
from .checksum import face_geometry_checksum, parts_checksum

__all__ = ["load_gltf", "save_gltf", "bake_gltf_file", "read_gltf_record", "GltfSource",
           "accessor_values", "primitive_triangles_local", "node_world_matrices",
           "is_similarity", "SUPPORTED_REQUIRED"]

_COMP = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32,
         5126: np.float32}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_GLB_MAGIC = 0x46546C67
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_FLT_MAX = float(np.finfo(np.float32).max)

#: extensionsRequired that meshtool can decode (others, e.g. Draco, are refused).
SUPPORTED_REQUIRED = {"KHR_mesh_quantization", "KHR_texture_transform", "KHR_materials_variants",
                      "KHR_texture_basisu", "EXT_texture_webp", "KHR_materials_emissive_strength",
                      "KHR_materials_sheen", "KHR_materials_clearcoat",
                      "KHR_materials_transmission", "KHR_materials_volume", "KHR_materials_ior",
                      "KHR_materials_specular", "KHR_materials_unlit", "KHR_lights_punctual"}

_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
         ".ktx2": "image/ktx2", ".webp": "image/webp"}


# --------------------------------------------------------------------------- reading

class GltfSource:
    """A glTF asset as read: its JSON dict, its buffers' bytes and where it lives.

    Attributes
    ----------
    doc : dict
        The JSON document.
    buffers : list of bytes or None
        Bytes of each buffer (None for a buffer that could not be read).
    path : Path
    base_dir : Path
        Folder that relative URIs are resolved against.
    """

    def __init__(self, doc, buffers, path):
        self.doc = doc
        self.buffers = buffers
        self.path = Path(path)
        self.base_dir = self.path.parent


def _parse_glb(data: bytes, path):
    if len(data) < 20:
        raise BadFileError("truncated GLB (shorter than its 12-byte header and a chunk)", path)
    magic, version, length = struct.unpack_from("<III", data, 0)
    if magic != _GLB_MAGIC:
        raise BadFileError("not a GLB file (bad magic)", path)
    if version != 2:
        raise UnsupportedFormatError(f"GLB version {version} is not supported (only 2)", path)
    if length > len(data):
        raise BadFileError(f"truncated GLB: header says {length} bytes, file has {len(data)}", path)
    off = 12
    js = binary = None
    while off + 8 <= length:
        clen, ctype = struct.unpack_from("<II", data, off)
        start, end = off + 8, off + 8 + clen
        if end > length:
            raise BadFileError("truncated GLB chunk", path)
        if ctype == _CHUNK_JSON and js is None:
            js = data[start:end]
        elif ctype == _CHUNK_BIN and binary is None:
            binary = data[start:end]
        off = end      # chunk lengths are multiples of 4; tolerate inputs where they are not
    if js is None:
        raise BadFileError("GLB has no JSON chunk", path)
    return js, binary


def load_gltf(path) -> GltfSource:
    """Read a .gltf or .glb file with its buffers (external .bin files and data URIs).

    Raises
    ------
    BadFileError
        Missing or truncated file or buffer, invalid JSON.
    UnsupportedFormatError
        A required extension meshtool cannot decode (e.g. Draco).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise BadFileError(f"cannot read: {exc.strerror or exc}", path) from None
    binary = None
    if path.suffix.lower() == ".glb" or data[:4] == b"glTF":
        js, binary = _parse_glb(data, path)
    else:
        js = data
    try:
        doc = json.loads(js.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise BadFileError(f"invalid glTF JSON: {exc}", path) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("asset"), dict):
        raise BadFileError("not a glTF 2.0 document (no asset)", path)
    bad = [e for e in doc.get("extensionsRequired", []) if e not in SUPPORTED_REQUIRED]
    if bad:
        raise UnsupportedFormatError(f"required extension(s) not supported: {', '.join(bad)}", path)
    buffers = []
    for i, b in enumerate(doc.get("buffers", [])):
        uri = b.get("uri")
        if uri is None:
            if binary is None:
                raise BadFileError(f"buffer {i} has no uri and there is no GLB BIN chunk", path)
            raw = binary
        elif uri.startswith("data:"):
            try:
                raw = base64.b64decode(uri.split(",", 1)[1])
            except (IndexError, ValueError):
                raise BadFileError(f"buffer {i}: invalid data URI", path) from None
        else:
            p = path.parent / unquote(uri)
            try:
                raw = p.read_bytes()
            except OSError:
                raise BadFileError(f"buffer {i}: referenced file {uri} is missing", path) from None
        if len(raw) < b.get("byteLength", 0):
            raise BadFileError(f"buffer {i} is {len(raw)} bytes, byteLength says "
                               f"{b.get('byteLength')}", path)
        buffers.append(bytes(raw[: b.get("byteLength", len(raw))]))
    return GltfSource(doc, buffers, path)


def _view_bytes(src: GltfSource, view: int):
    bv = src.doc["bufferViews"][view]
    buf = src.buffers[bv.get("buffer", 0)]
    off = bv.get("byteOffset", 0)
    end = off + bv["byteLength"]
    if end > len(buf):
        raise BadFileError(f"bufferView {view} runs past the end of its buffer", src.path)
    return buf, off, end, bv.get("byteStride")


def _read_strided(src, view, offset, count, dt, nc, path_what):
    buf, start, end, stride = _view_bytes(src, view)
    item = dt.itemsize * nc
    stride = stride or item
    first = start + offset
    need = first + (stride * (count - 1) + item if count else 0)
    if need > end:
        raise BadFileError(f"{path_what} runs past the end of bufferView {view}", src.path)
    if count == 0:
        return np.zeros((0, nc), dtype=dt)
    a = np.ndarray((count, nc), dtype=dt, buffer=buf, offset=first, strides=(stride, dt.itemsize))
    return np.array(a)


def accessor_values(src: GltfSource, index: int, *, raw: bool = False) -> np.ndarray:
    """Values of accessor ``index`` as (count, components), sparse substitution applied.

    Parameters
    ----------
    raw : bool
        True: in the accessor's component type, as stored. False: float64, with normalized
        integers decoded (KHR_mesh_quantization: ``max(c / (2^(b-1) - 1), -1)`` for signed,
        ``c / (2^b - 1)`` for unsigned).
    """
    doc = src.doc
    try:
        a = doc["accessors"][index]
        dt = np.dtype(_COMP[a["componentType"]]).newbyteorder("<")
        nc = _NCOMP[a["type"]]
        count = int(a["count"])
    except (KeyError, IndexError, TypeError):
        raise BadFileError(f"accessor {index} is missing or invalid", src.path) from None
    if a["type"] in ("MAT2", "MAT3") and dt.itemsize < 4:  # pragma: no cover - column padding
        raise UnsupportedFormatError(f"accessor {index}: padded matrix accessors", src.path)
    if "bufferView" in a:
        arr = _read_strided(src, a["bufferView"], a.get("byteOffset", 0), count, dt, nc,
                            f"accessor {index}")
    else:
        arr = np.zeros((count, nc), dtype=dt)
    sp = a.get("sparse")
    if sp:
        n = int(sp["count"])
        idt = np.dtype(_COMP[sp["indices"]["componentType"]]).newbyteorder("<")
        idx = _read_strided(src, sp["indices"]["bufferView"], sp["indices"].get("byteOffset", 0),
                            n, idt, 1, f"accessor {index} sparse indices").ravel()
        vals = _read_strided(src, sp["values"]["bufferView"], sp["values"].get("byteOffset", 0),
                             n, dt, nc, f"accessor {index} sparse values")
        if n and idx.max() >= count:
            raise BadFileError(f"accessor {index}: sparse index out of range", src.path)
        arr[idx.astype(np.int64)] = vals
    if raw:
        return arr
    out = arr.astype(np.float64)
    if a.get("normalized") and dt.kind in "iu":
        bits = dt.itemsize * 8
        if dt.kind == "i":
            out = np.maximum(out / (2.0 ** (bits - 1) - 1), -1.0)
        else:
            out = out / (2.0 ** bits - 1)
    return out


def primitive_triangles_local(src: GltfSource, prim: dict) -> np.ndarray | None:
    """Triangles of a primitive as (T, 3) int64 local vertex indices (strips/fans converted).

    Strips: triangle i is ``(v_i, v_{i+1+i%2}, v_{i+2-i%2})``; fans: ``(v_{i+1}, v_{i+2}, v_0)``
    (the glTF 2.0 specification, as :func:`meshtool.io.gltf_read.primitive_triangles`).
    Returns None for points and lines.
    """
    mode = prim.get("mode", 4)
    if mode not in (4, 5, 6):
        return None
    n_vertices = int(src.doc["accessors"][prim["attributes"]["POSITION"]]["count"])
    if "indices" in prim:
        idx = accessor_values(src, prim["indices"], raw=True).ravel().astype(np.int64)
    else:
        idx = np.arange(n_vertices, dtype=np.int64)
    if idx.size and (idx.max() >= n_vertices):
        raise BadFileError(f"primitive index {int(idx.max())} out of range [0, {n_vertices})",
                           src.path)
    if mode == 4:
        return idx[: len(idx) // 3 * 3].reshape(-1, 3)
    n = len(idx) - 2
    if n <= 0:
        return np.zeros((0, 3), dtype=np.int64)
    i = np.arange(n)
    if mode == 5:   # strip (glTF 2.0 spec, 3.7.2.1): (v_i, v_{i+1+i%2}, v_{i+2-i%2})
        return np.stack([idx[i], idx[i + 1 + i % 2], idx[i + 2 - i % 2]], axis=1)
    return np.stack([idx[i + 1], idx[i + 2], np.full(n, idx[0])], axis=1)   # fan (spec)


def _local_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
    t = np.asarray(node.get("translation", [0, 0, 0]), float)
    x, y, z, w = np.asarray(node.get("rotation", [0, 0, 0, 1]), float)
    s = np.asarray(node.get("scale", [1, 1, 1]), float)
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = r * s[None, :]
    m[:3, 3] = t
    return m


def node_world_matrices(doc: dict) -> dict:
    """World matrix (4, 4) of every node reachable from a root (node without a parent)."""
    nodes = doc.get("nodes", [])
    children = {c for n in nodes for c in n.get("children", [])}
    world: dict = {}
    stack = [(i, np.eye(4)) for i in range(len(nodes)) if i not in children]
    while stack:
        i, parent = stack.pop()
        if i in world or i >= len(nodes):
            continue
        world[i] = parent @ _local_matrix(nodes[i])
        stack.extend((c, world[i]) for c in nodes[i].get("children", []))
    return world


def is_similarity(m: np.ndarray, rtol: float = 1e-6) -> bool:
    """True when the 3x3 part is a rotation (or reflection) times a uniform scale."""
    a = np.asarray(m, float)[:3, :3]
    g = a.T @ a
    s2 = np.trace(g) / 3
    return bool(s2 > 0 and np.all(np.isfinite(g)) and np.allclose(g, s2 * np.eye(3), rtol=0,
                                                                   atol=rtol * s2))


def read_gltf_record(path) -> dict | None:
    """The bake record (``asset.extras.meshtool``) of a glTF/GLB written by meshtool, or None."""
    path = Path(path)
    try:
        data = path.read_bytes()
        js = _parse_glb(data, path)[0] if data[:4] == b"glTF" else data
        doc = json.loads(js.decode("utf-8"))
        rec = doc["asset"]["extras"]["meshtool"]
    except (OSError, ValueError, KeyError, TypeError, BadFileError, UnsupportedFormatError):
        return None
    return rec if isinstance(rec, dict) else None


# --------------------------------------------------------------------------- writing

class _Out:
    """The output document and the one binary buffer all bufferViews live in."""

    def __init__(self, src: GltfSource):
        self.doc = copy.deepcopy(src.doc)
        self.chunks: list = []
        self.size = 0
        bases = []
        for b in src.buffers:                   # merge the input buffers into buffer 0
            bases.append(self._append(b))
        for bv in self.doc.get("bufferViews", []):
            bv["byteOffset"] = bv.get("byteOffset", 0) + bases[bv.get("buffer", 0)]
            bv["buffer"] = 0
            if bv["byteOffset"] == 0:
                del bv["byteOffset"]
        self.doc.setdefault("accessors", [])
        self.doc.setdefault("bufferViews", [])

    def _append(self, data) -> int:
        pad = -self.size % 4
        if pad:
            self.chunks.append(b"\0" * pad)
            self.size += pad
        off = self.size
        self.chunks.append(bytes(data) if not isinstance(data, (bytes, memoryview)) else data)
        self.size += len(data)
        return off

    def view(self, data: bytes, target=None) -> int:
        off = self._append(data)
        bv = {"buffer": 0, "byteLength": len(data)}
        if off:
            bv["byteOffset"] = off
        if target:
            bv["target"] = target
        self.doc["bufferViews"].append(bv)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, arr: np.ndarray, type_: str, *, target=None, normalized=False,
                 minmax=False) -> int:
        arr = np.ascontiguousarray(arr)
        ct = {np.dtype(v): k for k, v in _COMP.items()}[arr.dtype.newbyteorder("=")]
        le = arr.astype(arr.dtype.newbyteorder("<"), copy=False).reshape(arr.shape[0], -1)
        row = le.dtype.itemsize * le.shape[1]
        stride = None
        if target == _ARRAY_BUFFER and row % 4:     # vertex attributes: 4-byte aligned elements
            stride = row + (-row % 4)
            padded = np.zeros((le.shape[0], stride), dtype=np.uint8)
            padded[:, :row] = np.ascontiguousarray(le).view(np.uint8).reshape(le.shape[0], row)
            data = padded.tobytes()
        else:
            data = le.tobytes()
        acc = {"bufferView": self.view(data, target), "componentType": ct,
               "count": int(arr.shape[0]), "type": type_}
        if stride is not None:
            self.doc["bufferViews"][acc["bufferView"]]["byteStride"] = stride
        if normalized:
            acc["normalized"] = True
        if minmax:
            a2 = arr.reshape(arr.shape[0], -1)
            cast = float if arr.dtype.kind == "f" else int
            acc["min"] = [cast(x) for x in a2.min(axis=0)] if len(a2) else [0] * a2.shape[1]
            acc["max"] = [cast(x) for x in a2.max(axis=0)] if len(a2) else [0] * a2.shape[1]
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def indices(self, tris: np.ndarray, n_vertices: int) -> int:
        flat = np.ascontiguousarray(tris, dtype=np.int64).ravel()
        dt = np.uint16 if n_vertices <= 65535 else np.uint32   # 65535 is primitive restart
        return self.accessor(flat.astype(dt), "SCALAR", target=_ELEMENT_ARRAY_BUFFER)

    def blob(self) -> bytes:
        pad = -self.size % 4
        return b"".join(self.chunks) + b"\0" * pad


def _b64(arr) -> str:
    return base64.b64encode(np.ascontiguousarray(arr).tobytes()).decode("ascii")


class _Materials:
    """Clones of materials for the normalize group (one per source material, made on demand)."""

    def __init__(self, doc):
        self.doc = doc
        self.clones: dict = {}

    def clone(self, index) -> int:
        if index in self.clones:
            return self.clones[index]
        mats = self.doc.setdefault("materials", [])
        if index is None:
            m = {"name": "meshtool normalize (default material)"}
            source = None
        else:
            m = copy.deepcopy(mats[index])
            source = str(m.get("name") or "")
            m["name"] = (m.get("name") or f"material") + " (meshtool normalize)"
        extras = m.get("extras") if isinstance(m.get("extras"), dict) else {}
        # the source material's name: a scene that names it means the clone too
        m["extras"] = {**extras, "meshtool": {"normalize": True, "material": source}}
        mats.append(m)
        self.clones[index] = len(mats) - 1
        return self.clones[index]


def _mesh_space_normals(src: GltfSource, pos_acc, nrm_acc, tris_list, params, warnings,
                        per_corner_ok=False):
    """Normals of one vertex set (POSITION, NORMAL) in mesh space, as a Mesh.

    Unit float64 vertex normals; with crease-split normals (``per_corner_ok``, the portable
    layout) ``vertex_normals`` is None and ``corner_normals`` follows ``tris_list`` in order.
    """
    from .base import RawMesh
    from ..normals import compute_normals
    vertices = accessor_values(src, pos_acc)
    normals = None if nrm_acc is None else accessor_values(src, nrm_acc)
    faces = np.concatenate(tris_list) if tris_list else np.zeros((0, 3), np.int64)
    raw = RawMesh(vertices=vertices, faces=faces, normals=normals,
                  format=src.path.suffix.lower()[1:], path=str(src.path))
    m = compute_normals(raw, normals=params.normals, crease_angle_deg=params.crease_angle_deg)
    warnings.extend(m.warnings)
    if m.vertex_normals is None:
        if per_corner_ok:
            cn = np.asarray(m.corner_normals)
            bad = ~np.isfinite(cn).all(axis=2)
            if bad.any():   # undefined corners (their faces normalize): a unit placeholder
                cn = cn.copy()
                cn[bad] = (0.0, 0.0, 1.0)
                m = m.replace(corner_normals=cn)
            return vertices, m
        raise BadParameterError(
            "crease-split normals need one normal per corner, which the split glTF layout "
            "(shared vertex accessors) cannot hold; use --gltf-layout portable or --format ply",
            src.path)
    vn, n_bad = unit_placeholder(m.vertex_normals)
    if n_bad:   # the flags are then decided for the normals that are written
        m = m.replace(vertex_normals=vn, corner_normals=vn[m.faces])
        warnings.append(f"{n_bad} vertices without a defined normal are written with NORMAL "
                        "(0, 0, 1) (glTF requires unit normals)")
    return vertices, m


def unit_placeholder(vertex_normals):
    """Vertex normals with non-finite rows replaced by (0, 0, 1), and how many were replaced.

    A vertex used only by degenerate faces has no normal (NaN, its faces always normalize);
    glTF's NORMAL must be unit, so a placeholder is written there.
    """
    vn = np.asarray(vertex_normals)
    bad = ~np.isfinite(vn).all(axis=1)
    if not bad.any():
        return vn, 0
    vn = vn.copy()
    vn[bad] = (0.0, 0.0, 1.0)
    return vn, int(bad.sum())


def _decide(vertices, tris, vn64, params, scene, face_source, cn64=None):
    """bake() on one primitive in mesh space (per-vertex ``vn64`` or per-corner ``cn64``)."""
    from ..mesh import Mesh
    from ..pipeline import bake
    if cn64 is not None:
        pm = Mesh(vertices=vertices, faces=tris, corner_normals=cn64, vertex_normals=None,
                  face_source=face_source)
    else:
        pm = Mesh(vertices=vertices, faces=tris, corner_normals=vn64[tris], vertex_normals=vn64,
                  face_source=face_source)
    return bake(pm, criterion=params.criterion, threshold=params.threshold, scene=scene,
                normal_bits=params.normal_bits)


def _decide_instances(vertices, tris, vn64, params, scene, face_source, matrices, cn64=None):
    """With a scene: the flags of one primitive over all its node instances in world space.

    A face normalizes (or may show a highlight) when it does so under any instance. eta and
    bound are the mesh-space values of the stored normals.
    """
    from dataclasses import replace
    base = _decide(vertices, tris, vn64, params, None, face_source, cn64)
    # with normal_bits, the mesh-space normals are quantized too (gltfpack keeps mesh space)
    normalize = base.normalize.copy() if params.normal_bits else np.zeros(len(tris), dtype=bool)
    highlight = None
    effects: dict = {}
    for m in matrices:
        m3 = m[:3, :3]
        vw = vertices @ m3.T + m[:3, 3]
        inv = np.linalg.inv(m3)
        with np.errstate(invalid="ignore", divide="ignore"):
            if cn64 is None:
                nw = vn64 @ inv                # rows: n @ M^-1 = (M^-T n)^T
                nw = nw / np.linalg.norm(nw, axis=1, keepdims=True)
                r = _decide(vw, tris, nw, params, scene, face_source)
            else:
                cw = cn64 @ inv
                cw = cw / np.linalg.norm(cw, axis=2, keepdims=True)
                r = _decide(vw, tris, None, params, scene, face_source, cw)
        normalize |= r.normalize
        if r.highlight is not None:
            highlight = r.highlight.copy() if highlight is None else highlight | r.highlight
        effects = merge_effects((effects, r.stats.effects))
    stats = replace(base.stats, faces_normalize=int(normalize.sum()),
                    faces_skip=int(len(tris) - normalize.sum()),
                    faces_highlight=None if highlight is None else int(highlight.sum()),
                    effects=effects)
    return replace(base, normalize=normalize, highlight=highlight, stats=stats)


def bake_gltf_file(src_path, dst_path, params, *, fmt="glb", layout="split", scene=None,
                   record_extra=None):
    """Bake a glTF/GLB file into a glTF/GLB file, per primitive in mesh space.

    Parameters
    ----------
    src_path, dst_path : path
    params : meshtool.pipeline.BakeParameters
    fmt : {"glb", "gltf"}
    layout : {"split", "portable"}
    scene : Scene, optional
    record_extra : dict, optional
        Merged into the record in ``asset.extras.meshtool`` (e.g. the input stamp).

    Returns
    -------
    stats : dict
        Totals over all triangle primitives (faces, faces_normalize, skip rates, ...).
    warnings : list of str
    """
    src = load_gltf(src_path)
    out, stats, warnings = bake_gltf(src, params, layout=layout, scene=scene)
    from .base import record_stats
    checksum = stats.pop("checksum")                # the faces as written, for meshtool verify
    record = {"schema": "meshtool/1", "parameters": params.to_json(), "layout": layout,
              "stats": record_stats(stats), "checksum": checksum, **(record_extra or {})}
    _write(src, out, Path(dst_path), fmt, record, warnings)
    return stats, warnings


def bake_gltf(src: GltfSource, params, *, layout="split", scene=None):
    """Compute flags for every triangle primitive and build the output document.

    Returns
    -------
    out : _Out
    stats : dict
    warnings : list of str
    """
    from ..mesh import FaceSource
    doc = src.doc
    warnings: list = []
    world = node_world_matrices(doc)
    mesh_nodes: dict = {}
    for ni, node in enumerate(doc.get("nodes", [])):
        if "mesh" in node:
            mesh_nodes.setdefault(node["mesh"], []).append(ni)
    bad_meshes = set()
    for mi, nodes in mesh_nodes.items():
        for ni in nodes:
            if ni in world and not is_similarity(world[ni]):
                bad_meshes.add(mi)
    for mi in sorted(bad_meshes):
        name = doc["meshes"][mi].get("name") or f"#{mi}"
        warnings.append(
            f"mesh {name}: a node transform is not a rotation times a uniform scale; the flags "
            "do not hold for the normals it deforms, so all its faces are set to normalize")

    # triangles of every primitive, and the vertex sets (POSITION, NORMAL) they share
    tris: dict = {}
    groups: dict = {}
    for mi, mesh in enumerate(doc.get("meshes", [])):
        for pi, prim in enumerate(mesh.get("primitives", [])):
            if "POSITION" not in prim.get("attributes", {}):
                continue
            t = primitive_triangles_local(src, prim)
            if t is None:
                continue
            tris[(mi, pi)] = t
            key = (prim["attributes"]["POSITION"], prim["attributes"].get("NORMAL"))
            g = groups.setdefault(key, {"prims": [], "tri_keys": {}})
            g["prims"].append((mi, pi))
            tkey = (prim.get("indices"), prim.get("mode", 4))
            g["tri_keys"].setdefault(tkey, t)     # the same index list counts once
    out = _Out(src)
    mats = _Materials(out.doc)
    mesh_extras: dict = {}
    totals = {"faces": 0, "faces_normalize": 0, "faces_undefined": 0, "faces_degenerate": 0,
              "area": 0.0, "area_skip": 0.0, "faces_highlight": None, "effects": {}}
    per_prim: dict = {}
    checksum_parts: list = []
    decided: dict = {}
    materials = _material_info(doc)                 # once per file, not once per primitive
    mesh_names = tuple(m.get("name", "") for m in doc.get("meshes", []))
    areas_of: dict = {}
    for (pos_acc, nrm_acc), g in groups.items():
        vertices, gm = _mesh_space_normals(src, pos_acc, nrm_acc, list(g["tri_keys"].values()),
                                           params, warnings, per_corner_ok=layout == "portable")
        corner_of = {}              # crease split: each index list's slice of corner normals
        if gm.vertex_normals is None:
            vn32 = vn64 = None
            off = 0
            for tkey, tt in g["tri_keys"].items():
                corner_of[tkey] = np.asarray(gm.corner_normals[off:off + len(tt)],
                                             dtype=np.float32).astype(np.float64)
                off += len(tt)
        else:
            vn32 = np.ascontiguousarray(gm.vertex_normals, dtype=np.float32)
            vn64 = vn32.astype(np.float64)
        normal_acc = None
        if layout == "split":
            normal_acc = _normal_accessor(src, out, nrm_acc, vn32)
        for mi, pi in g["prims"]:
            t = tris[(mi, pi)]
            prim = doc["meshes"][mi]["primitives"][pi]
            cn64 = corner_of.get((prim.get("indices"), prim.get("mode", 4)))
            nodes = mesh_nodes.get(mi, [-1])
            fsrc = FaceSource(face_node=np.full(len(t), nodes[0]), face_mesh=np.full(len(t), mi),
                              face_primitive=np.full(len(t), pi), face_local=np.arange(len(t)),
                              face_material=np.full(len(t), prim.get("material", -1)),
                              node_similarity={n: is_similarity(world[n]) for n in nodes if n in world},
                              materials=materials, mesh_names=mesh_names)
            # same vertices, faces and material (the guard derives specular materials from
            # glTF metallic-roughness): same flags; with a scene, per mesh too (mesh names)
            rkey = (pos_acc, nrm_acc, prim.get("indices"), prim.get("mode", 4),
                    prim.get("material"), mi if scene is not None else None)
            if rkey not in decided:
                inst = [world[n] for n in nodes if n in world]
                if scene is None or not inst:
                    decided[rkey] = _decide(vertices, t, vn64, params, scene, fsrc, cn64)
                else:   # lights and cameras live in world space: decide per instance, OR them
                    decided[rkey] = _decide_instances(vertices, t, vn64, params, scene, fsrc,
                                                      inst, cn64)
            r = decided[rkey]
            normalize = r.normalize.copy()
            if mi in bad_meshes:
                normalize[:] = True
            per_prim[(mi, pi)] = (r, normalize, normal_acc, vn32)
            checksum_parts.append((t, vertices, vn32, None if vn32 is not None
                                   else r.corner_normals))
            if rkey not in areas_of:
                areas_of[rkey] = r.mesh.face_areas()
            areas = areas_of[rkey]
            totals["faces"] += len(t)
            totals["faces_normalize"] += int(normalize.sum())
            totals["faces_undefined"] += r.stats.faces_undefined
            totals["faces_degenerate"] += r.stats.faces_degenerate
            totals["area"] += float(areas.sum())
            totals["area_skip"] += float(areas[~normalize].sum())
            if r.highlight is not None:
                totals["faces_highlight"] = (totals["faces_highlight"] or 0) + int(r.highlight.sum())
            totals["effects"] = merge_effects((totals["effects"], r.stats.effects))
    # rewrite the meshes
    index_cache: dict = {}
    for mi, mesh in enumerate(out.doc.get("meshes", [])):
        new_prims = []
        info = []
        for pi, prim in enumerate(doc["meshes"][mi].get("primitives", [])):
            if (mi, pi) not in per_prim:
                new_prims.append(copy.deepcopy(prim))
                info.append({"source_primitive": pi, "faces": 0,
                             "note": "not triangles; kept as is"})
                continue
            r, normalize, normal_acc, vn32 = per_prim[(mi, pi)]
            t = tris[(mi, pi)]
            n_vertices = int(doc["accessors"][prim["attributes"]["POSITION"]]["count"])
            rec = {"source_primitive": pi, "faces": int(len(t)),
                   "faces_normalize": int(normalize.sum()),
                   "faces_skip": int(len(t) - normalize.sum()),
                   "eta": _b64(r.eta.astype("<f4"))}
            if r.highlight is not None:
                rec["faces_highlight"] = int(r.highlight.sum())
            if layout == "split":
                order = np.concatenate([np.flatnonzero(normalize), np.flatnonzero(~normalize)])
                rec["face_order"] = _b64(order.astype("<u4"))
                if r.highlight is not None:
                    rec["highlight"] = _b64(r.highlight[order].astype("<u1"))
                # primitives that share vertices, indices and flags share the new index accessors
                ikey = (prim["attributes"]["POSITION"], prim["attributes"].get("NORMAL"),
                        prim.get("indices"), prim.get("mode", 4), normalize.tobytes())
                new_prims.extend(_split_primitive(out, mats, prim, t, normalize, normal_acc,
                                                  n_vertices, pi, index_cache, ikey))
            else:
                if r.highlight is not None:
                    rec["highlight"] = _b64(r.highlight.astype("<u1"))
                new_prims.append(_portable_primitive(src, out, prim, t, normalize, r, vn32, pi))
            info.append(rec)
        if any("faces_normalize" in i for i in info):
            mesh["primitives"] = new_prims
            ex = mesh.get("extras") if isinstance(mesh.get("extras"), dict) else {}
            mesh["extras"] = {**ex, "meshtool": {
                "schema": "meshtool/1", "layout": layout, "parameters": params.to_json(),
                "transform_warning": mi in bad_meshes, "primitives": info}}
    n = totals["faces"]
    stats = {"faces": n, "faces_normalize": totals["faces_normalize"],
             "faces_skip": n - totals["faces_normalize"],
             "skip_rate": (n - totals["faces_normalize"]) / n if n else 0.0,
             "skip_rate_area": totals["area_skip"] / totals["area"] if totals["area"] > 0 else 0.0,
             "faces_undefined": totals["faces_undefined"],
             "faces_degenerate": totals["faces_degenerate"],
             "faces_highlight": totals["faces_highlight"], "effects": totals["effects"],
             "meshes_transform_warning": len(bad_meshes),
             # the faces as written (positions, NORMAL), for meshtool verify
             "checksum": parts_checksum(checksum_parts)}
    return out, stats, warnings


def _material_info(doc) -> tuple:
    out = []
    for m in doc.get("materials", []):
        pbr = m.get("pbrMetallicRoughness", {})
        out.append({"name": m.get("name", ""), "metallic": float(pbr.get("metallicFactor", 1.0)),
                    "roughness": float(pbr.get("roughnessFactor", 1.0)),
                    "base_color": list(pbr.get("baseColorFactor", [1, 1, 1, 1]))})
    return tuple(out)


def _normal_accessor(src, out, nrm_acc, vn32) -> int:
    """Index of a float32 NORMAL accessor holding exactly ``vn32`` (the original if it does)."""
    if nrm_acc is not None:
        a = src.doc["accessors"][nrm_acc]
        if a.get("componentType") == 5126 and not a.get("sparse") and not a.get("normalized"):
            orig = accessor_values(src, nrm_acc, raw=True)
            if orig.shape == vn32.shape and np.array_equal(orig.view(np.uint32),
                                                           vn32.view(np.uint32)):
                return nrm_acc
    return out.accessor(vn32, "VEC3", target=_ARRAY_BUFFER)


def _with_meshtool_extras(prim: dict, payload: dict) -> dict:
    ex = prim.get("extras") if isinstance(prim.get("extras"), dict) else {}
    prim["extras"] = {**ex, "meshtool": payload}
    return prim


def _split_primitive(out, mats, prim, tris, normalize, normal_acc, n_vertices, pi,
                     index_cache=None, key=None):
    result = []
    for flag in (True, False):
        sel = tris[normalize] if flag else tris[~normalize]
        if len(sel) == 0:
            continue
        p = copy.deepcopy(prim)
        p["attributes"]["NORMAL"] = normal_acc
        if index_cache is not None and (key, flag) in index_cache:
            p["indices"] = index_cache[(key, flag)]
        else:
            p["indices"] = out.indices(sel, n_vertices)
            if index_cache is not None:
                index_cache[(key, flag)] = p["indices"]
        p["mode"] = 4
        if flag:
            p["material"] = mats.clone(prim.get("material"))
            var = p.get("extensions", {}).get("KHR_materials_variants")
            if var:
                for mp in var.get("mappings", []):
                    if "material" in mp:
                        mp["material"] = mats.clone(mp["material"])
        result.append(_with_meshtool_extras(
            p, {"normalize": flag, "source_primitive": pi, "faces": int(len(sel))}))
    return result


def _portable_primitive(src, out, prim, tris, normalize, r, vn32, pi):
    flat = tris.reshape(-1)
    p = copy.deepcopy(prim)
    p.pop("indices", None)
    p["mode"] = 4

    def gather(acc_index, minmax):
        a = src.doc["accessors"][acc_index]
        vals = accessor_values(src, acc_index, raw=True)[flat]
        return out.accessor(vals, a["type"], target=_ARRAY_BUFFER,
                            normalized=bool(a.get("normalized")), minmax=minmax)

    attrs = {}
    for name, acc in prim["attributes"].items():
        if name == "NORMAL":
            continue
        attrs[name] = gather(acc, name == "POSITION")
    # the normals the flags were computed from, one per corner
    corners = r.corner_normals.reshape(-1, 3) if r.corner_normals is not None else r.vertex_normals[flat]
    attrs["NORMAL"] = out.accessor(corners, "VEC3", target=_ARRAY_BUFFER)
    eta = np.minimum(r.eta, _FLT_MAX).astype(np.float32)          # +inf -> FLT_MAX (valid)
    attrs["_ETA"] = out.accessor(np.repeat(eta, 3), "SCALAR", target=_ARRAY_BUFFER)
    attrs["_NORMALIZE"] = out.accessor(np.repeat(normalize.astype(np.float32), 3), "SCALAR",
                                       target=_ARRAY_BUFFER)
    p["attributes"] = attrs
    if "targets" in prim:
        p["targets"] = [{name: gather(acc, name == "POSITION") for name, acc in tg.items()}
                        for tg in prim["targets"]]
    return _with_meshtool_extras(p, {"layout": "portable", "source_primitive": pi,
                                     "faces": int(len(tris)),
                                     "faces_normalize": int(normalize.sum())})


def _write(src: GltfSource, out: _Out, dst: Path, fmt: str, record: dict, warnings: list):
    """Write the output document atomically, with its binary buffer and images."""
    from .atomic import atomic_path, atomic_write_bytes
    from ..pipeline import _json_safe
    doc = out.doc
    asset = doc["asset"]
    ex = asset.get("extras") if isinstance(asset.get("extras"), dict) else {}
    asset["extras"] = {**ex, "meshtool": _json_safe(record)}
    images = doc.get("images", [])
    copies = []
    for i, img in enumerate(images):
        uri = img.get("uri")
        if uri is None or uri.startswith("data:"):
            continue
        p = src.base_dir / unquote(uri)
        if not p.is_file():
            warnings.append(f"image {i} references missing file {uri}; the output references "
                            "it as well")
            continue
        if fmt == "glb":
            data = p.read_bytes()
            img.pop("uri")
            img["bufferView"] = out.view(data)
            img["mimeType"] = img.get("mimeType") or _MIME.get(p.suffix.lower(), "image/png")
        else:
            copies.append((p, dst.parent / unquote(uri)))
    blob = out.blob()
    dst.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "glb":
        if blob:
            doc["buffers"] = [{"byteLength": out.size}]
        else:
            doc.pop("buffers", None)
        js = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")
        js += b" " * (-len(js) % 4)
        total = 12 + 8 + len(js) + ((8 + len(blob)) if blob else 0)
        with atomic_path(dst) as tmp:
            with open(tmp, "wb") as fh:
                fh.write(struct.pack("<III", _GLB_MAGIC, 2, total))
                fh.write(struct.pack("<II", len(js), _CHUNK_JSON))
                fh.write(js)
                if blob:
                    fh.write(struct.pack("<II", len(blob), _CHUNK_BIN))
                    fh.write(blob)
        return
    for s, d in copies:
        if d.exists():
            try:
                if os.path.samefile(s, d) or d.read_bytes() == s.read_bytes():
                    continue
            except OSError:
                pass
            raise BadParameterError(f"resource {d} exists with other content; not overwriting it",
                                    src.path)
        atomic_write_bytes(d, s.read_bytes())
    # the buffer's name carries a hash of its content: a run killed between writing the new
    # buffer and the new .gltf leaves the old .gltf with its own, intact buffer
    import hashlib
    import re
    from urllib.parse import quote
    bin_name = None
    if blob:
        bin_name = f"{dst.stem}.{hashlib.sha1(blob).hexdigest()[:12]}.meshtool.bin"
        if not (dst.parent / bin_name).is_file():
            # an external buffer holds exactly byteLength bytes (the 4-byte padding is GLB's)
            atomic_write_bytes(dst.parent / bin_name, blob[:out.size])
        doc["buffers"] = [{"byteLength": out.size, "uri": quote(bin_name)}]
    else:
        doc.pop("buffers", None)
    atomic_write_bytes(dst, json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8"))
    stale = re.compile(re.escape(dst.stem) + r"\.[0-9a-f]{12}\.meshtool\.bin$")
    for p in dst.parent.iterdir():
        if p.name != bin_name and stale.fullmatch(p.name):
            try:
                p.unlink()
            except OSError:
                pass


# --------------------------------------------------------------------------- Mesh -> glTF

def _stand_in_material(name: str) -> dict:
    """The material of a mesh read from a format without glTF materials (PLY, OBJ, STL, OFF):
    a rough dielectric whose diffuse part is the scene default's ``kd`` 0.8 (what the bake
    assumed without a scene, :class:`meshtool.scene.Material`). Without one, glTF's default
    material applies, a rough metal, which has no diffuse part (``kd`` = 0 in
    :func:`meshtool.scene.material_from_pbr`): a viewer shows it dark, meshtool's renderers
    flat white, and the diffuse flags could not be seen at all."""
    return {"name": name, "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0],
                                                    "metallicFactor": 0.0,
                                                    "roughnessFactor": 1.0}}


def save_gltf(mesh, result, path, *, fmt="glb", layout="split", record=None):
    """Write a baked Mesh as glTF/GLB (the path of ``meshtool.save`` for glTF outputs).

    A mesh loaded from a glTF file is re-baked from that file per primitive in mesh space with
    ``result.params`` (so everything in the file is kept, see :func:`bake_gltf_file`). Any
    other mesh is written as one node with one mesh, split into the normalize group and the
    skip group with ``result``'s flags.
    """
    path = Path(path)
    if mesh.format in ("gltf", "glb") and mesh.path and os.path.exists(mesh.path):
        extra = {k: v for k, v in (record or {}).items() if k == "input"}
        bake_gltf_file(mesh.path, path, result.params, fmt=fmt, layout=layout, record_extra=extra)
        return path
    from ..pipeline import split_corners
    faces, vertices = mesh.faces, mesh.vertices
    vn32 = result.vertex_normals
    if vn32 is None:
        faces, src_v, vn32 = split_corners(mesh.faces, result.corner_normals)
        vertices = mesh.vertices[src_v]
    vn32 = unit_placeholder(vn32)[0]      # NaN rows (their faces normalize) -> (0, 0, 1)
    if len(faces) == 0:
        raise BadMeshError("no faces to write", path)
    pos = np.ascontiguousarray(vertices, dtype=np.float32)
    doc = {"asset": {"version": "2.0", "generator": "meshtool"}, "scene": 0,
           "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": []}], "accessors": [], "bufferViews": [], "buffers": []}
    src = GltfSource(doc, [], path)
    out = _Out(src)
    faces = np.asarray(faces, dtype=np.int64)
    normalize = result.normalize
    if layout == "split":
        pos_acc = out.accessor(pos, "VEC3", target=_ARRAY_BUFFER, minmax=True)
        nrm_acc = out.accessor(np.ascontiguousarray(vn32, dtype=np.float32), "VEC3",
                               target=_ARRAY_BUFFER)
        prim = {"attributes": {"POSITION": pos_acc}}
        mats = _Materials(out.doc)
        out.doc["materials"] = [_stand_in_material("meshtool skip")]
        prim["material"] = 0
        prims = _split_primitive(out, mats, prim, faces, normalize, nrm_acc, len(pos), 0)
        order = np.concatenate([np.flatnonzero(normalize), np.flatnonzero(~normalize)])
        info = {"source_primitive": 0, "faces": int(len(faces)),
                "faces_normalize": int(normalize.sum()),
                "faces_skip": int(len(faces) - normalize.sum()),
                "eta": _b64(result.eta.astype("<f4")), "face_order": _b64(order.astype("<u4"))}
    else:
        flat = faces.reshape(-1)
        eta = np.minimum(result.eta, _FLT_MAX).astype(np.float32)
        attrs = {"POSITION": out.accessor(pos[flat], "VEC3", target=_ARRAY_BUFFER, minmax=True),
                 "NORMAL": out.accessor(np.ascontiguousarray(vn32, np.float32)[flat], "VEC3",
                                        target=_ARRAY_BUFFER),
                 "_ETA": out.accessor(np.repeat(eta, 3), "SCALAR", target=_ARRAY_BUFFER),
                 "_NORMALIZE": out.accessor(np.repeat(normalize.astype(np.float32), 3), "SCALAR",
                                            target=_ARRAY_BUFFER)}
        out.doc["materials"] = [_stand_in_material("meshtool")]
        prims = [{"attributes": attrs, "mode": 4, "material": 0,
                  "extras": {"meshtool": {"layout": "portable", "source_primitive": 0,
                                          "faces": int(len(faces)),
                                          "faces_normalize": int(normalize.sum())}}}]
        info = {"source_primitive": 0, "faces": int(len(faces)),
                "faces_normalize": int(normalize.sum()),
                "faces_skip": int(len(faces) - normalize.sum()),
                "eta": _b64(result.eta.astype("<f4"))}
    out.doc["meshes"][0]["primitives"] = prims
    out.doc["meshes"][0]["extras"] = {"meshtool": {
        "schema": "meshtool/1", "layout": layout, "parameters": result.params.to_json(),
        "transform_warning": False, "primitives": [info]}}
    _write(src, out, path, fmt, {**(record or {"schema": "meshtool/1"}), "layout": layout,
                                 "checksum": face_geometry_checksum(faces, pos, vn32)}, [])
    return path
