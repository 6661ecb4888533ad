"""glTF 2.0 / GLB reader: pygltflib for the document, numpy for the accessors.

trimesh ignores ``accessor.normalized`` (KHR_mesh_quantization normals come out as raw
integers), skips triangle-fan primitives and drops normals when merging primitives, so the
scene is flattened here.

Public helpers (stable; the glTF writer uses them):

* :func:`open_gltf` - the document with every buffer's bytes resolved;
* :func:`read_accessor` - one accessor decoded (byteStride, sparse, ``normalized``);
* :func:`primitive_triangles` - (T, 3) triangle-list indices of a primitive, the order
  ``FaceSource.face_local`` counts in;
* :func:`node_world_matrices` - world matrices of the default scene's nodes;
* :func:`world_normals` - mesh-space normals to world space, keeping the file's lengths;
* :func:`read_gltf` - the flattened :class:`~meshtool.io.base.RawMesh`.

Every error is a :class:`~meshtool.errors.MeshtoolError` naming the file.
"""

from __future__ import annotations

import base64
import binascii
import json
import os
import struct
from urllib.parse import unquote

import numpy as np

from ..errors import BadFileError, MeshtoolError, UnsupportedFormatError
from ..mesh import FaceSource
from .base import RawMesh, read_bytes

__all__ = ["open_gltf", "read_accessor", "primitive_triangles", "node_world_matrices",
           "world_normals", "read_gltf", "buffer_bytes", "TRIANGLE_MODES"]

#: glTF primitive modes meshtool reads as faces (TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN).
TRIANGLE_MODES = (4, 5, 6)
_MODE_NAMES = {0: "POINTS", 1: "LINES", 2: "LINE_LOOP", 3: "LINE_STRIP", 4: "TRIANGLES",
               5: "TRIANGLE_STRIP", 6: "TRIANGLE_FAN"}
_COMP = {5120: "i1", 5121: "u1", 5122: "i2", 5123: "u2", 5125: "u4", 5126: "f4"}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
#: Divisors of the glTF normalized-integer formulas (f = max(c / d, -1) for signed types).
_NORM = {"i1": 127.0, "u1": 255.0, "i2": 32767.0, "u2": 65535.0, "u4": 4294967295.0}
#: Largest count of an accessor without bufferView (all zeros but sparse entries): a cap so a
#: tiny corrupt file cannot ask for gigabytes.
_MAX_ZERO_ACCESSOR = 1 << 26
#: Required extensions that change geometry in a way meshtool cannot decode.
UNDECODABLE_EXTENSIONS = ("KHR_draco_mesh_compression", "EXT_meshopt_compression",
                          "KHR_meshopt_compression", "EXT_mesh_gpu_instancing")
#: Required extensions that do not change the geometry meshtool reads (prefixes).
_HARMLESS_PREFIXES = ("KHR_materials_", "KHR_texture_", "EXT_texture_", "KHR_lights_",
                      "KHR_xmp", "KHR_mesh_quantization", "KHR_animation_pointer",
                      "MSFT_texture_dds", "EXT_lights_")


# ----------------------------------------------------------------------------- document
def _path_of(gltf):
    return getattr(gltf, "_meshtool_path", None)


def _split_glb(data: bytes, path):
    """(json text, BIN chunk bytes or None) of a GLB container, validated."""
    if len(data) < 12:
        raise BadFileError(f"GLB truncated: {len(data)} bytes, the header needs 12", path)
    _, version, length = struct.unpack_from("<4sII", data, 0)
    if version != 2:
        raise BadFileError(f"GLB version {version} is not supported (glTF 2.0 only)", path)
    if length != len(data):
        what = "truncated" if length > len(data) else "has trailing bytes"
        raise BadFileError(f"GLB {what}: header declares {length} bytes, the file has "
                           f"{len(data)}", path)
    pos = 12
    json_text = None
    blob = None
    index = 0
    while pos < length:
        if pos + 8 > length:
            raise BadFileError(f"GLB chunk {index} header truncated at byte {pos}", path)
        clen, ctype = struct.unpack_from("<II", data, pos)
        pos += 8
        if pos + clen > length:
            raise BadFileError(f"GLB chunk {index} truncated: declares {clen} bytes, "
                               f"{length - pos} left", path)
        chunk = data[pos:pos + clen]
        if index == 0:
            if ctype != 0x4E4F534A:
                raise BadFileError("GLB first chunk is not JSON", path)
            try:
                json_text = chunk.decode("utf-8").rstrip("\x00 \t\r\n")   # padding
            except UnicodeDecodeError:
                raise BadFileError("GLB JSON chunk is not valid UTF-8", path) from None
        elif ctype == 0x004E4942 and blob is None:
            blob = chunk
        pos += clen
        index += 1
    if json_text is None:
        raise BadFileError("GLB has no JSON chunk", path)
    return json_text, blob


def open_gltf(path):
    """Parse a .gltf/.glb file and resolve its buffers.

    Parameters
    ----------
    path : str or PathLike

    Returns
    -------
    pygltflib.GLTF2
        With three attributes added: ``_meshtool_path`` (str), ``_meshtool_buffers`` (list of
        bytes, or None for a buffer without data, e.g. an EXT_meshopt_compression fallback)
        and ``_meshtool_warnings`` (list of str); ``_meshtool_json`` holds the parsed JSON
        dict. Use :func:`buffer_bytes` rather than the attributes.

    Raises
    ------
    BadFileError
        Not glTF, truncated GLB, bad JSON, a missing or short buffer file, bad base64.
    UnsupportedFormatError
        A required extension meshtool cannot decode (e.g. KHR_draco_mesh_compression).
    """
    from pygltflib import GLTF2

    p = os.fspath(path)
    data = read_bytes(p)
    warnings: list[str] = []
    blob = None
    if data[:4] == b"glTF":
        text, blob = _split_glb(data, p)
    else:
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise BadFileError("not a glTF file (neither GLB nor UTF-8 JSON)", p) from None
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as err:
        raise BadFileError(f"glTF JSON is invalid ({err})", p) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("asset"), dict):
        raise BadFileError("not a glTF file (no 'asset' object in the JSON)", p)
    version = str(doc["asset"].get("version", ""))
    if not version.startswith("2"):
        raise BadFileError(f"glTF version {version or '?'} is not supported (glTF 2.0 only)", p)
    required = doc.get("extensionsRequired") or []
    for ext in required:
        if ext in UNDECODABLE_EXTENSIONS or not str(ext).startswith(_HARMLESS_PREFIXES):
            raise UnsupportedFormatError(f"the file requires glTF extension {ext}, which meshtool "
                                         "cannot decode", p)
    try:
        gltf = GLTF2.from_json(text, infer_missing=True)
    except Exception as err:
        raise BadFileError(f"glTF JSON does not follow the glTF schema ({type(err).__name__}: "
                           f"{err})", p) from err
    gltf._meshtool_path = p
    gltf._meshtool_json = doc
    gltf._meshtool_warnings = warnings
    gltf._meshtool_buffers = _resolve_buffers(doc, blob, os.path.dirname(p), p, warnings)
    return gltf


def _resolve_buffers(doc, blob, base_dir, path, warnings):
    out = []
    for i, buf in enumerate(doc.get("buffers") or []):
        if not isinstance(buf, dict):
            raise BadFileError(f"buffer {i} is not an object", path)
        n = buf.get("byteLength")
        if not isinstance(n, int) or n < 0:
            raise BadFileError(f"buffer {i} has no valid byteLength", path)
        uri = buf.get("uri")
        if uri is None:
            if i == 0 and blob is not None:
                if len(blob) < n:
                    raise BadFileError(f"GLB binary chunk holds {len(blob)} bytes, buffer 0 "
                                       f"declares byteLength {n}", path)
                if len(blob) > n + 3:
                    warnings.append(f"GLB binary chunk has {len(blob) - n} bytes more than "
                                    "buffer 0's byteLength")
                out.append(blob[:n])
            elif "EXT_meshopt_compression" in (buf.get("extensions") or {}):
                out.append(None)
            else:
                raise BadFileError(f"buffer {i} has no uri and the file has no GLB binary chunk",
                                   path)
            continue
        if not isinstance(uri, str):
            raise BadFileError(f"buffer {i} uri is not a string", path)
        if uri.startswith("data:"):
            head, sep, payload = uri.partition(",")
            if not sep or not head.endswith(";base64"):
                raise BadFileError(f"buffer {i} data URI is not base64", path)
            try:
                got = base64.b64decode(payload, validate=True)
            except (binascii.Error, ValueError):
                raise BadFileError(f"buffer {i} data URI holds invalid base64", path) from None
            where = "data URI"
        else:
            name = unquote(uri)
            full = os.path.join(base_dir, name)
            if not os.path.isfile(full):
                raise BadFileError(f"buffer {i} file {name!r} not found (looked for {full})",
                                   path)
            try:
                with open(full, "rb") as fh:
                    got = fh.read()
            except OSError as err:
                raise BadFileError(f"buffer {i} file {name!r} cannot be read ({err})",
                                   path) from err
            where = f"file {name!r}"
        if len(got) != n:
            raise BadFileError(f"buffer {i} {where} holds {len(got)} bytes, its byteLength is "
                               f"{n}", path)
        out.append(got)
    return out


def buffer_bytes(gltf, index: int, base_dir=None) -> bytes:
    """The bytes of buffer ``index`` (resolved by :func:`open_gltf`, or here from ``base_dir``).

    Raises
    ------
    BadFileError
        No such buffer, or its data cannot be found.
    UnsupportedFormatError
        The buffer is an EXT_meshopt_compression fallback without data.
    """
    bufs = getattr(gltf, "_meshtool_buffers", None)
    path = _path_of(gltf)
    if bufs is None:
        doc = json.loads(gltf.to_json())
        bufs = _resolve_buffers(doc, gltf.binary_blob(), base_dir or getattr(gltf, "_path", "")
                                or ".", path, [])
        gltf._meshtool_buffers = bufs
    if not isinstance(index, int) or not 0 <= index < len(bufs):
        raise BadFileError(f"buffer {index} does not exist ({len(bufs)} buffers)", path)
    if bufs[index] is None:
        raise UnsupportedFormatError(f"buffer {index} is an EXT_meshopt_compression fallback "
                                     "without data; meshtool cannot decode meshopt", path)
    return bufs[index]


def _get(items, index, what, path):
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(items):
        raise BadFileError(f"{what} {index!r} does not exist (the file has {len(items)})", path)
    return items[index]


def _nonneg_int(x, what, path, default=None):
    if x is None and default is not None:
        return default
    if not isinstance(x, int) or isinstance(x, bool) or x < 0:
        raise BadFileError(f"{what} must be a non-negative integer, got {x!r}", path)
    return x


# ----------------------------------------------------------------------------- accessors
def _strided(gltf, view_index, byte_offset, count, ncomp, code, what, base_dir, allow_stride,
             check_only=False):
    """(count, ncomp) little-endian array read from a bufferView (bounds checked; with
    ``check_only`` only the bounds are checked and None is returned)."""
    path = _path_of(gltf)
    bv = _get(gltf.bufferViews, view_index, "bufferView", path)
    buf = buffer_bytes(gltf, _nonneg_int(bv.buffer, f"bufferView {view_index} buffer", path),
                       base_dir)
    bv_off = _nonneg_int(bv.byteOffset, f"bufferView {view_index} byteOffset", path, 0)
    bv_len = _nonneg_int(bv.byteLength, f"bufferView {view_index} byteLength", path)
    if bv_off + bv_len > len(buf):
        raise BadFileError(f"bufferView {view_index} (bytes {bv_off}..{bv_off + bv_len}) runs "
                           f"past the end of buffer {bv.buffer} ({len(buf)} bytes)", path)
    csize = int(code[1])
    elem = csize * ncomp
    stride = bv.byteStride if (allow_stride and bv.byteStride) else elem
    stride = _nonneg_int(stride, f"bufferView {view_index} byteStride", path)
    if stride < elem:
        raise BadFileError(f"bufferView {view_index} byteStride {stride} is smaller than the "
                           f"{elem}-byte elements of {what}", path)
    start = bv_off + byte_offset
    end = start + (stride * (count - 1) + elem if count else 0)
    if end > bv_off + bv_len:
        raise BadFileError(f"{what} needs bytes {start}..{end} but bufferView {view_index} "
                           f"ends at {bv_off + bv_len}", path)
    if check_only:
        return None
    if count == 0:
        return np.zeros((0, ncomp), dtype="<" + code)
    arr = np.ndarray((count, ncomp), dtype="<" + code, buffer=buf, offset=start,
                     strides=(stride, csize))
    return np.array(arr)


def read_accessor(gltf, accessor_index: int, base_dir=None) -> np.ndarray:
    """Decode one accessor.

    Parameters
    ----------
    gltf : pygltflib.GLTF2
        From :func:`open_gltf` (or any GLTF2; then buffers are resolved from ``base_dir``).
    accessor_index : int
    base_dir : str, optional
        Folder of external buffer files when ``gltf`` did not come from :func:`open_gltf`.

    Returns
    -------
    (count, ncomp) ndarray
        float64 for FLOAT and for ``normalized`` integer accessors (glTF formulas:
        ``max(c / 127, -1)`` int8, ``c / 255`` uint8, ``max(c / 32767, -1)`` int16,
        ``c / 65535`` uint16); int64 for other integer accessors. byteStride honoured,
        sparse substitution applied, an accessor without bufferView starts as zeros.
        ncomp is 1 (SCALAR) to 16 (MAT4).

    Raises
    ------
    BadFileError
        Bad indices, sizes or types, or data past the end of a bufferView or buffer.
    """
    path = _path_of(gltf)
    try:
        return _read_accessor(gltf, accessor_index, base_dir, path)
    except MeshtoolError:
        raise
    except Exception as err:   # malformed document fields of unexpected types
        raise BadFileError(f"accessor {accessor_index} cannot be decoded "
                           f"({type(err).__name__}: {err})", path) from err


def _read_accessor(gltf, accessor_index, base_dir, path, check_only=False):
    acc = _get(gltf.accessors, accessor_index, "accessor", path)
    what = f"accessor {accessor_index}"
    code = _COMP.get(acc.componentType)
    ncomp = _NCOMP.get(acc.type)
    if code is None or ncomp is None:
        raise BadFileError(f"{what} has an invalid componentType {acc.componentType!r} or "
                           f"type {acc.type!r}", path)
    count = _nonneg_int(acc.count, f"{what} count", path)
    offset = _nonneg_int(acc.byteOffset, f"{what} byteOffset", path, 0)
    if acc.bufferView is None:
        if count > _MAX_ZERO_ACCESSOR:
            raise BadFileError(f"{what} has no bufferView and a count of {count} (more than "
                               f"{_MAX_ZERO_ACCESSOR}); refusing to allocate it", path)
        if check_only:
            return None
        out = np.zeros((count, ncomp), dtype=code)
    else:
        out = _strided(gltf, acc.bufferView, offset, count, ncomp, code, what, base_dir, True,
                       check_only)
        if check_only:
            return None
    sp = acc.sparse
    if sp is not None:
        n = _nonneg_int(sp.count, f"{what} sparse count", path)
        if n > count:
            raise BadFileError(f"{what} sparse count {n} exceeds its count {count}", path)
        icode = _COMP.get(sp.indices.componentType)
        if icode not in ("u1", "u2", "u4"):
            raise BadFileError(f"{what} sparse indices have componentType "
                               f"{sp.indices.componentType!r}", path)
        idx = _strided(gltf, sp.indices.bufferView,
                       _nonneg_int(sp.indices.byteOffset, f"{what} sparse byteOffset", path, 0),
                       n, 1, icode, f"{what} sparse indices", base_dir, False).reshape(-1)
        vals = _strided(gltf, sp.values.bufferView,
                        _nonneg_int(sp.values.byteOffset, f"{what} sparse byteOffset", path, 0),
                        n, ncomp, code, f"{what} sparse values", base_dir, False)
        if n and int(idx.max()) >= count:
            raise BadFileError(f"{what} sparse index {int(idx.max())} is outside [0, {count})",
                               path)
        out = np.array(out)
        out[idx.astype(np.int64)] = vals
    if code == "f4":
        return out.astype(np.float64)
    if acc.normalized:
        f = out.astype(np.float64) / _NORM[code]
        if code[0] == "i":
            np.maximum(f, -1.0, out=f)
        return f
    return out.astype(np.int64)


def primitive_triangles(gltf, primitive) -> np.ndarray:
    """Triangle-list indices of a primitive, in the order ``FaceSource.face_local`` counts.

    Parameters
    ----------
    gltf : pygltflib.GLTF2
    primitive : pygltflib.Primitive

    Returns
    -------
    (T, 3) int64
        Indices into the primitive's vertex arrays. TRIANGLES: consecutive triples; strips:
        triangle i is ``(v_i, v_{i+1+i%2}, v_{i+2-i%2})``; fans: ``(v_{i+1}, v_{i+2}, v_0)``
        (glTF 2.0 spec, 3.7.2.1); non-indexed primitives use ``0 .. count-1``. (0, 3) for
        points and lines.

    Raises
    ------
    BadFileError
        No POSITION, a TRIANGLES index count not a multiple of 3, or an index outside the
        vertex count.
    """
    path = _path_of(gltf)
    mode = 4 if primitive.mode is None else primitive.mode
    if mode not in TRIANGLE_MODES:
        return np.zeros((0, 3), dtype=np.int64)
    pos = getattr(primitive.attributes, "POSITION", None)
    if pos is None:
        raise BadFileError("a triangle primitive has no POSITION attribute", path)
    n_vert = _nonneg_int(_get(gltf.accessors, pos, "accessor", path).count,
                         f"accessor {pos} count", path)
    if primitive.indices is None:
        _read_accessor(gltf, pos, None, path, check_only=True)   # the count is backed by data
        idx = np.arange(n_vert, dtype=np.int64)
    else:
        a = _get(gltf.accessors, primitive.indices, "accessor", path)
        if a.type != "SCALAR" or _COMP.get(a.componentType) not in ("u1", "u2", "u4") or \
                a.normalized:
            raise BadFileError(f"index accessor {primitive.indices} is not an unsigned integer "
                               "SCALAR", path)
        idx = read_accessor(gltf, primitive.indices).reshape(-1)
        if len(idx) and int(idx.max()) >= n_vert:
            bad = int(np.count_nonzero(idx >= n_vert))
            raise BadFileError(f"{bad} indices of accessor {primitive.indices} are outside the "
                               f"primitive's {n_vert} vertices (max {int(idx.max())})", path)
    n = len(idx)
    if mode == 4:
        if n % 3:
            raise BadFileError(f"a TRIANGLES primitive has {n} indices, not a multiple of 3", path)
        return idx.reshape(-1, 3).copy()
    if n < 3:
        return np.zeros((0, 3), dtype=np.int64)
    i = np.arange(n - 2)
    if mode == 5:
        odd = i % 2
        return np.stack([idx[i], idx[i + 1 + odd], idx[i + 2 - odd]], axis=1)
    return np.stack([idx[i + 1], idx[i + 2], np.full(n - 2, idx[0])], axis=1)


# ----------------------------------------------------------------------------- nodes
def _local_matrix(node, index, path) -> np.ndarray:
    try:
        if node.matrix is not None:
            m = np.asarray(node.matrix, dtype=np.float64)
            if m.shape != (16,):
                raise ValueError("matrix needs 16 numbers")
            return m.reshape(4, 4).T           # glTF matrices are column-major
        t = np.asarray(node.translation if node.translation is not None else [0, 0, 0], float)
        q = np.asarray(node.rotation if node.rotation is not None else [0, 0, 0, 1], float)
        s = np.asarray(node.scale if node.scale is not None else [1, 1, 1], float)
        if t.shape != (3,) or q.shape != (4,) or s.shape != (3,):
            raise ValueError("translation/rotation/scale need 3/4/3 numbers")
    except (TypeError, ValueError) as err:
        raise BadFileError(f"node {index} has an invalid transform ({err})", path) from None
    x, y, z, w = q
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    m = np.eye(4)
    m[:3, :3] = r * s[None, :]
    m[:3, 3] = t
    return m


def _scene_roots(gltf, path) -> list:
    if gltf.scenes:
        s = 0 if gltf.scene is None else gltf.scene
        scene = _get(gltf.scenes, s, "scene", path)
        return list(scene.nodes or [])
    children = {c for n in gltf.nodes for c in (n.children or [])}
    return [i for i in range(len(gltf.nodes)) if i not in children]


def node_world_matrices(gltf) -> dict:
    """World matrices of the nodes of the default scene.

    The default scene is ``gltf.scene``, else scene 0, else (no scenes) every root node.

    Returns
    -------
    dict[int, (4, 4) float64]
        Node index -> parent chain product ``M_root @ ... @ M_node`` (column vectors), in
        depth-first order (roots in scene order, children in their order): the order in which
        :func:`read_gltf` emits faces.

    Raises
    ------
    BadFileError
        A node index that does not exist, a node reached twice (cycle or two parents), or an
        invalid transform.
    """
    path = _path_of(gltf)
    world: dict[int, np.ndarray] = {}
    stack = [(r, np.eye(4)) for r in reversed(_scene_roots(gltf, path))]
    while stack:
        index, parent = stack.pop()
        node = _get(gltf.nodes, index, "node", path)
        if index in world:
            raise BadFileError(f"node {index} is reached twice in the scene graph (a cycle or "
                               "two parents)", path)
        m = parent @ _local_matrix(node, index, path)
        world[index] = m
        stack.extend((c, m) for c in reversed(node.children or []))
    return world


def _is_similarity(m3: np.ndarray, rtol: float = 1e-6) -> bool:
    """True when m3 is an orthogonal matrix times a uniform scale (within rtol)."""
    g = m3.T @ m3
    s2 = np.trace(g) / 3.0
    if not np.isfinite(s2) or s2 <= 0:
        return False
    return bool(np.max(np.abs(g - s2 * np.eye(3))) <= rtol * s2)


# ----------------------------------------------------------------------------- scene
_CLONE_SUFFIX = " (meshtool normalize)"


def _source_material_name(m) -> str:
    """A material's name, or for the normalize group's clone written by a split bake, the name
    of the material it was cloned from (``extras.meshtool.material``; files written before
    that key: the name without its suffix), so a scene naming the material means both."""
    name = m.name or ""
    ext = m.extras.get("meshtool") if isinstance(m.extras, dict) else None
    if not (isinstance(ext, dict) and ext.get("normalize") is True):
        return name
    if "material" in ext:
        return str(ext["material"] or "")
    return name[:-len(_CLONE_SUFFIX)] if name.endswith(_CLONE_SUFFIX) else name


#: Texture slots of a glTF material: (name, in pbrMetallicRoughness).
_TEXTURE_SLOTS = (("baseColorTexture", True), ("metallicRoughnessTexture", True),
                  ("normalTexture", False), ("occlusionTexture", False),
                  ("emissiveTexture", False))


def _materials(gltf) -> tuple:
    out = []
    for m in gltf.materials or []:
        pbr = m.pbrMetallicRoughness
        metallic = 1.0 if pbr is None or pbr.metallicFactor is None else float(pbr.metallicFactor)
        rough = 1.0 if pbr is None or pbr.roughnessFactor is None else float(pbr.roughnessFactor)
        base = [1.0, 1.0, 1.0, 1.0] if pbr is None or pbr.baseColorFactor is None else \
            [float(c) for c in pbr.baseColorFactor]
        info = {"name": _source_material_name(m), "metallic": metallic, "roughness": rough,
                "base_color": base}
        textures = tuple(name for name, in_pbr in _TEXTURE_SLOTS
                         if getattr(pbr if in_pbr else m, name, None) is not None)
        if textures:                    # the texture slots it uses (the renderers sample none)
            info["textures"] = textures
        out.append(info)
    return tuple(out)


def _row_lengths(a):
    """(N,) Euclidean lengths of the rows of an (N, 3) float64 array (NaN rows give NaN)."""
    with np.errstate(all="ignore"):
        return np.sqrt(np.einsum("ij,ij->i", a, a))


def world_normals(nrm, file_length, normal_matrix):
    """Mesh-space normals to world space, keeping the length the file gave them.

    Parameters
    ----------
    nrm : (N, 3) float64
        Normals in mesh space (dequantized, morph targets applied).
    file_length : (N,) float64
        Length of each normal as stored in the file (mesh space, dequantized, before
        morphing): the length :func:`meshtool.normals.compute_normals` checks, so that a
        node's scale (``inv(M3).T`` scales normals by 1/s) is not taken for a bad normal.
    normal_matrix : (3, 3) float64 or None
        ``inv(M3).T`` of the node's world matrix; None when M3 is singular (normals NaN).

    Returns
    -------
    (N, 3) float64
        Direction ``normal_matrix @ n``, length ``file_length``; zero normals stay zero and
        NaN ones NaN (both are repaired, with a count, by ``compute_normals``).
    """
    if normal_matrix is None:
        return np.full_like(nrm, np.nan)
    top = float(np.max(np.abs(normal_matrix)))
    with np.errstate(all="ignore"):
        w = nrm @ (normal_matrix / top).T if np.isfinite(top) and top > 0 else \
            np.full_like(nrm, np.nan)
        length = _row_lengths(w)
        ok = np.isfinite(length) & (length > 0)
        scale = np.divide(file_length, length, out=np.ones_like(length), where=ok)
        return w * scale[:, None]


def read_gltf(path) -> RawMesh:
    """Flatten every triangle primitive of the default scene into one world-space RawMesh.

    Each node with a mesh adds a copy of its mesh's triangle primitives (instances repeat),
    in :func:`node_world_matrices` order, primitives in mesh order, triangles in
    :func:`primitive_triangles` order. Positions get the node's world matrix M; normals
    ``inv(M3).T`` with the length the file gave them (:func:`world_normals`: a scaled node
    does not make them look non-unit; not normalized). Under a mirroring transform
    (det M3 < 0) corners 1 and 2 of each triangle are swapped so the world-space winding
    stays counter-clockwise for front faces (``face_local`` still names the primitive's
    triangle). Morph targets are
    applied with the node's (else the mesh's) default weights. Points and lines are skipped
    (counted in ``warnings``). ``vertex_attributes`` keeps ``TEXCOORD_n`` and ``COLOR_n``
    where every emitted primitive has them with the same width.

    Raises
    ------
    BadFileError, UnsupportedFormatError
        See :func:`open_gltf`, :func:`read_accessor`, :func:`primitive_triangles`; also when
        the default scene has no triangle primitive.
    """
    gltf = open_gltf(path)
    p = gltf._meshtool_path
    doc = gltf._meshtool_json
    warnings = list(gltf._meshtool_warnings)
    world = node_world_matrices(gltf)
    cache: dict[int, np.ndarray] = {}

    def acc(i):
        if i not in cache:
            cache[i] = read_accessor(gltf, i)
        return cache[i]

    tri_cache: dict = {}
    verts, norms, faces = [], [], []
    f_node, f_mesh, f_prim, f_local, f_mat = [], [], [], [], []
    attr_parts: list[dict] = []
    similarity: dict[int, bool] = {}
    skipped: dict[str, int] = {}
    n_vert = 0
    any_normals = False
    mirrored = []
    non_similar = []
    for node_index, m in world.items():
        m3 = m[:3, :3]
        similarity[node_index] = _is_similarity(m3)
        node = gltf.nodes[node_index]
        if node.mesh is None:
            continue
        mesh = _get(gltf.meshes, node.mesh, "mesh", p)
        det = float(np.linalg.det(m3))
        if not similarity[node_index]:
            non_similar.append(node_index)
        if det < 0:
            mirrored.append(node_index)
        try:
            normal_matrix = np.linalg.inv(m3).T
        except np.linalg.LinAlgError:
            normal_matrix = None
        raw_node = (doc.get("nodes") or [])[node_index]
        raw_mesh = (doc.get("meshes") or [])[node.mesh]
        weights = raw_node.get("weights") if isinstance(raw_node, dict) else None
        if weights is None and isinstance(raw_mesh, dict):
            weights = raw_mesh.get("weights")
        for prim_index, prim in enumerate(mesh.primitives or []):
            mode = 4 if prim.mode is None else prim.mode
            if mode not in TRIANGLE_MODES:
                name = _MODE_NAMES.get(mode, f"mode {mode}")
                skipped[name] = skipped.get(name, 0) + 1
                continue
            attrs = prim.attributes
            if isinstance(attrs, dict):
                from pygltflib import Attributes
                attrs = Attributes(**attrs)
            ext = prim.extensions or {}
            for e in ("KHR_draco_mesh_compression",):
                if e in ext:
                    pos_acc = _get(gltf.accessors, getattr(attrs, "POSITION", None), "accessor", p)
                    if pos_acc.bufferView is None and pos_acc.sparse is None:
                        raise UnsupportedFormatError(f"mesh {node.mesh} primitive {prim_index} "
                                                     f"is compressed with {e}, which meshtool "
                                                     "cannot decode", p)
            key = (prim.indices, mode, getattr(attrs, "POSITION", None))
            if key not in tri_cache:
                tri_cache[key] = primitive_triangles(gltf, prim)
            tri = tri_cache[key]
            pos = acc(attrs.POSITION)
            if pos.shape[1] != 3:
                raise BadFileError(f"mesh {node.mesh} primitive {prim_index} POSITION is not VEC3", p)
            pos = pos.astype(np.float64)
            nrm = acc(attrs.NORMAL).astype(np.float64) if attrs.NORMAL is not None else None
            if nrm is not None and nrm.shape != pos.shape:
                raise BadFileError(f"mesh {node.mesh} primitive {prim_index} NORMAL has "
                                   f"{nrm.shape[0]} x {nrm.shape[1]} values for {len(pos)} "
                                   "positions", p)
            nrm_length = None if nrm is None else _row_lengths(nrm)   # the file's, mesh space
            if weights and prim.targets and any(w for w in weights):
                pos = pos.copy()
                nrm = None if nrm is None else nrm.copy()
                for w, target in zip(weights, prim.targets):
                    if not w:
                        continue
                    tp = target.get("POSITION") if isinstance(target, dict) else \
                        getattr(target, "POSITION", None)
                    tn = target.get("NORMAL") if isinstance(target, dict) else \
                        getattr(target, "NORMAL", None)
                    if tp is not None:
                        pos += float(w) * acc(tp)
                    if tn is not None and nrm is not None:
                        nrm += float(w) * acc(tn)
            verts.append(pos @ m3.T + m[:3, 3])
            if nrm is not None:
                any_normals = True
                norms.append(world_normals(nrm, nrm_length, normal_matrix))
            else:
                norms.append(np.full((len(pos), 3), np.nan))
            t = tri + n_vert
            if det < 0:
                t = t[:, [0, 2, 1]]
            faces.append(t)
            nt = len(tri)
            f_node.append(np.full(nt, node_index))
            f_mesh.append(np.full(nt, node.mesh))
            f_prim.append(np.full(nt, prim_index))
            f_local.append(np.arange(nt))
            if prim.material is not None:
                _get(gltf.materials or [], prim.material, "material", p)
            f_mat.append(np.full(nt, -1 if prim.material is None else prim.material))
            extra = {}
            for name, value in vars(attrs).items():
                if value is not None and (name.startswith("TEXCOORD_") or name.startswith("COLOR_")):
                    extra[name] = acc(value)
            attr_parts.append(extra)
            n_vert += len(pos)
    if skipped:
        warnings.append("skipped non-triangle primitives: " +
                        ", ".join(f"{n} {k}" for k, n in sorted(skipped.items())))
    if not faces or sum(len(f) for f in faces) == 0:
        raise BadFileError("the default scene has no triangle primitives"
                           + (f" (skipped: {', '.join(skipped)})" if skipped else ""), p)
    if non_similar:
        warnings.append(f"{len(non_similar)} nodes (first: {non_similar[0]}) have a world "
                        "transform that is not a rotation times a uniform scale; normals were "
                        "transformed by the inverse transpose")
    if mirrored:
        warnings.append(f"{len(mirrored)} mesh nodes (first: {mirrored[0]}) mirror (det < 0): "
                        "their triangles' corners 1 and 2 are swapped to keep the winding")
    used = set(doc.get("extensionsUsed") or [])
    for ext in sorted(used & set(UNDECODABLE_EXTENSIONS)):
        warnings.append(f"extension {ext} is used but not required: read the uncompressed / "
                        "non-instanced fallback data")
    if any(n.skin is not None for n in gltf.nodes if n.mesh is not None):
        warnings.append("skinned meshes read in their bind pose (skins ignored)")
    vertex_attributes = {}
    names = set(attr_parts[0])
    for part in attr_parts[1:]:
        names &= set(part)
    for name in sorted(names):
        widths = {part[name].shape[1] for part in attr_parts}
        if len(widths) == 1:
            vertex_attributes[name] = np.concatenate([part[name] for part in attr_parts])
    source = FaceSource(
        face_node=np.concatenate(f_node), face_mesh=np.concatenate(f_mesh),
        face_primitive=np.concatenate(f_prim), face_local=np.concatenate(f_local),
        face_material=np.concatenate(f_mat), node_similarity=similarity,
        materials=_materials(gltf), mesh_names=tuple(m.name or "" for m in gltf.meshes or []))
    fmt = "glb" if p.lower().endswith(".glb") else "gltf"
    return RawMesh(vertices=np.concatenate(verts), faces=np.concatenate(faces),
                   normals=np.concatenate(norms) if any_normals else None, format=fmt, path=p,
                   vertex_attributes=vertex_attributes, face_source=source, warnings=warnings)
