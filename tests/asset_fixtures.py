"""Hand-made files for each feature of the asset readers and writers, written in tmp_path by
plain code (struct, text, numpy), independent of meshtool's writers.

Each builder returns the path it wrote and, where a test needs them, the values it put in.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

__all__ = ["GltfBuilder", "meshlab_ply", "binary_ply_with_lists", "obj_with_mtl",
           "quantized_gltf", "QUAD", "png_bytes"]

#: A unit square as two triangles and as one quad, with per-corner UVs.
QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0.5, 0.1]], dtype=np.float64)


def png_bytes(rgb=(200, 120, 40), size=2) -> bytes:
    """A valid ``size`` x ``size`` RGB PNG of one colour (zlib, struct: no image library)."""
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + \
            struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    row = b"\0" + bytes(rgb) * size
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", size, size, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(row * size)) + chunk(b"IEND", b""))


class GltfBuilder:
    """A glTF document with one buffer; :meth:`add` appends an accessor, returns its index."""

    def __init__(self):
        self.blob = bytearray()
        self.doc = {"asset": {"version": "2.0"}, "buffers": [], "bufferViews": [],
                    "accessors": [], "meshes": [], "nodes": [], "scenes": [{"nodes": []}],
                    "scene": 0}

    def view(self, data: bytes, stride=None, target=None):
        while len(self.blob) % 4:
            self.blob.append(0)
        bv = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if stride:
            bv["byteStride"] = stride
        if target:
            bv["target"] = target
        self.blob += data
        self.doc["bufferViews"].append(bv)
        return len(self.doc["bufferViews"]) - 1

    def add(self, array, ctype, kind, normalized=False, stride=None, **extra):
        a = np.ascontiguousarray(array)
        data = a.tobytes()
        if stride:                                   # pad each element to the stride
            row = a.reshape(len(a), -1).view(np.uint8).reshape(len(a), -1)
            pad = np.zeros((len(a), stride), np.uint8)
            pad[:, :row.shape[1]] = row
            data = pad.tobytes()
        acc = {"bufferView": self.view(data, stride), "componentType": ctype,
               "count": len(a), "type": kind, **extra}
        if normalized:
            acc["normalized"] = True
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def mesh(self, *prims, name=""):
        self.doc["meshes"].append({"primitives": list(prims), "name": name})
        return len(self.doc["meshes"]) - 1

    def node(self, root=True, **fields):
        self.doc["nodes"].append(fields)
        if root:
            self.doc["scenes"][0]["nodes"].append(len(self.doc["nodes"]) - 1)
        return len(self.doc["nodes"]) - 1

    def write(self, path: Path, *, glb=False, uri="data.bin") -> Path:
        path = Path(path)
        doc = json.loads(json.dumps(self.doc))
        blob = bytes(self.blob)
        if glb:
            doc["buffers"] = [{"byteLength": len(blob)}]
            js = json.dumps(doc).encode()
            js += b" " * (-len(js) % 4)
            bb = blob + b"\0" * (-len(blob) % 4)
            out = struct.pack("<4sII", b"glTF", 2, 28 + len(js) + len(bb))
            out += struct.pack("<II", len(js), 0x4E4F534A) + js
            out += struct.pack("<II", len(bb), 0x004E4942) + bb
            path.write_bytes(out)
            return path
        if uri is None:
            doc["buffers"] = [{"byteLength": len(blob), "uri": "data:application/octet-stream;"
                               "base64," + base64.b64encode(blob).decode()}]
        else:
            doc["buffers"] = [{"byteLength": len(blob), "uri": uri}]
            (path.parent / uri).write_bytes(blob)
        path.write_text(json.dumps(doc))
        return path


def meshlab_ply(path: Path, *, binary: bool = False) -> dict:
    """A PLY as MeshLab (vcglib) writes one: ``comment VCGLIB generated``, ``comment
    TextureFile tex.png``, per-wedge ``property list uchar float texcoord``, face colours
    and ``texnumber``, a vertex ``quality`` (double), one triangle and one quad.

    Returns the values written: ``wedge`` (per polygon, its 2 * n floats), ``color``
    (R, 4) uint8, ``quality`` (V,) float64, ``polygons``.
    """
    v = QUAD[:4]
    polys = [[0, 1, 2], [0, 2, 3, 1]]
    wedge = [np.array([0.599829, 0.1, 0.2, 0.3, 0.4, 0.5], np.float32),
             np.array([0.6, 0.7, 0.8, 0.9, 0.15, 0.25, 0.35, 0.45], np.float32)]
    color = np.array([[255, 0, 0, 255], [0, 128, 255, 200]], np.uint8)
    quality = np.array([0.5, -1.25, 3.0, 1e-3])
    head = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
            "comment VCGLIB generated", "comment TextureFile tex.png",
            "obj_info made by hand", f"element vertex {len(v)}", "property float x",
            "property float y", "property float z", "property double quality",
            f"element face {len(polys)}", "property list uchar int vertex_indices",
            "property list uchar float texcoord", "property uchar red", "property uchar green",
            "property uchar blue", "property uchar alpha", "property int texnumber",
            "end_header"]
    text = "\n".join(head) + "\n"
    if not binary:
        rows = [f"{x:.9g} {y:.9g} {z:.9g} {float(q)!r}" for (x, y, z), q in zip(v, quality)]
        for p, w, c in zip(polys, wedge, color):
            rows.append(f"{len(p)} {' '.join(map(str, p))} {len(w)} "
                        + " ".join(repr(float(x)) for x in w)
                        + f" {' '.join(map(str, c))} 0")
        Path(path).write_text(text + "\n".join(rows) + "\n")
    else:
        body = b""
        for (x, y, z), q in zip(v.astype(np.float32), quality):
            body += struct.pack("<fffd", x, y, z, q)
        for p, w, c in zip(polys, wedge, color):
            body += struct.pack(f"<B{len(p)}i", len(p), *p)
            body += struct.pack(f"<B{len(w)}f", len(w), *w)
            body += struct.pack("<4Bi", *c, 0)
        Path(path).write_bytes(text.encode() + body)
    (Path(path).parent / "tex.png").write_bytes(png_bytes((10, 20, 30)))
    return {"wedge": wedge, "color": color, "quality": quality, "polygons": polys,
            "vertices": v}


def binary_ply_with_lists(path: Path) -> dict:
    """Binary PLY: a vertex int list property, face properties of several types including a
    ragged int list and a short material index, an ``edge`` element after the faces."""
    v = QUAD[:4].astype(np.float32)
    faces = [[0, 1, 2], [0, 2, 3]]
    ids = [[7], [1, 2, 3]]
    mat = np.array([3, -2], np.int16)
    edges = [(0, 1, 250), (2, 3, 7)]
    vflag = [[1, 2], [3, 4], [5, 6], [7, 8]]
    head = ["ply", "format binary_little_endian 1.0", "comment made by hand",
            f"element vertex {len(v)}", "property float x", "property float y", "property float z",
            "property list uchar int flags", f"element face {len(faces)}",
            "property list uchar uint vertex_indices", "property short material_index",
            "property list ushort int segment_ids", "property double weight",
            f"element edge {len(edges)}", "property int vertex1", "property int vertex2",
            "property uchar crease", "end_header"]
    body = b""
    for (x, y, z), fl in zip(v, vflag):
        body += struct.pack("<fffB2i", x, y, z, 2, *fl)
    for f, m, i, w in zip(faces, mat, ids, (0.25, 1e300)):
        body += struct.pack("<B3Ih", 3, *f, m)
        body += struct.pack(f"<H{len(i)}i", len(i), *i)
        body += struct.pack("<d", w)
    for a, b, c in edges:
        body += struct.pack("<iiB", a, b, c)
    Path(path).write_bytes(("\n".join(head) + "\n").encode() + body)
    return {"material_index": mat, "segment_ids": ids, "weight": np.array([0.25, 1e300]),
            "edges": edges, "flags": vflag}


def obj_with_mtl(folder: Path, *, mtllib="model.mtl", map_kd="wood.png") -> Path:
    """An OBJ with ``mtllib``, two materials (one textured), two groups, an object, ``vt``
    and a smoothing group; the MTL and the texture beside it (paths as given)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "wood.png").write_bytes(png_bytes((120, 80, 40)))
    (folder / "model.mtl").write_text(
        "# two materials\nnewmtl wood\nKd 0.8 0.6 0.4\nd 1\nNs 50\n"
        f"map_Kd -s 1 1 1 {map_kd}\nnewmtl paint\nKd 0.1 0.2 0.9\nKs 0.5 0.5 0.5\nNs 200\n")
    lines = ["# made by hand", f"mtllib {mtllib}", "o thing",
             "v 0 0 0", "v 1 0 0", "v 1 1 0", "v 0 1 0", "v 2 0.5 0.1",
             "vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1", "vt 0.5 0.5",
             "g top", "usemtl wood", "s 1", "f 1/1 2/2 3/3", "f 1/1 3/3 4/4",
             "g side", "usemtl paint", "s off", "f 2/2 5/5 3/3"]
    path = folder / "model.obj"
    path.write_text("\n".join(lines) + "\n")
    return path


def quantized_gltf(path: Path, *, glb: bool = True, skin: bool = True) -> dict:
    """A glTF with KHR_mesh_quantization UVs (uint16, not normalized) dequantized by a
    KHR_texture_transform on the base colour texture, a TANGENT, a COLOR_0 (normalized
    uint8), and (``skin``) JOINTS_0 / WEIGHTS_0 with a skin and an animation.

    Returns the values written: ``uv_raw`` (V, 2) uint16, ``scale``, ``offset`` (the
    transform), ``tangent``, ``color``, ``joints``, ``weights``, ``positions``, ``faces``.
    """
    g = GltfBuilder()
    pos = QUAD[:4].astype(np.float32)
    faces = np.array([[0, 1, 2], [0, 2, 3]], np.uint16)
    uv_raw = np.array([[0, 0], [4095, 0], [4095, 4095], [0, 2048]], np.uint16)
    scale, offset = [1 / 4095, 1 / 4095], [0.0, 0.0]
    tangent = np.array([[1, 0, 0, 1]] * 4, np.float32)
    color = np.array([[255, 0, 0, 255], [0, 255, 0, 128], [0, 0, 255, 255], [9, 9, 9, 9]],
                     np.uint8)
    normal = np.array([[0, 0, 1]] * 4, np.float32)
    attrs = {"POSITION": g.add(pos, 5126, "VEC3", min=pos.min(0).tolist(),
                               max=pos.max(0).tolist()),
             "NORMAL": g.add(normal, 5126, "VEC3"),
             "TANGENT": g.add(tangent, 5126, "VEC4"),
             "TEXCOORD_0": g.add(uv_raw, 5123, "VEC2"),
             "COLOR_0": g.add(color, 5121, "VEC4", normalized=True)}
    joints = np.array([[0, 1, 0, 0]] * 4, np.uint8)
    weights = np.array([[0.75, 0.25, 0, 0]] * 4, np.float32)
    if skin:
        attrs["JOINTS_0"] = g.add(joints, 5121, "VEC4")
        attrs["WEIGHTS_0"] = g.add(weights, 5126, "VEC4")
    idx = g.add(faces.reshape(-1), 5123, "SCALAR")
    g.mesh({"attributes": attrs, "indices": idx, "material": 0}, name="quad")
    g.doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": 0, "extensions": {"KHR_texture_transform": {
            "offset": offset, "scale": scale}}}, "metallicFactor": 0.0}}]
    g.doc["textures"] = [{"source": 0}]
    g.doc["images"] = [{"uri": "base.png"}]
    (Path(path).parent / "base.png").write_bytes(png_bytes((255, 255, 255)))
    g.doc["extensionsUsed"] = ["KHR_mesh_quantization", "KHR_texture_transform"]
    g.doc["extensionsRequired"] = ["KHR_mesh_quantization"]
    if skin:
        ibm = g.add(np.tile(np.eye(4, dtype=np.float32).reshape(1, 16), (2, 1)), 5126, "MAT4")
        j0 = g.node(root=False, name="j0", children=[2])
        g.node(mesh=0, skin=0, name="skinned")
        g.node(root=False, name="j1", translation=[0, 1, 0])
        g.doc["scenes"][0]["nodes"].append(j0)
        g.doc["skins"] = [{"joints": [j0, 2], "inverseBindMatrices": ibm}]
        times = g.add(np.array([0, 1], np.float32), 5126, "SCALAR", min=[0], max=[1])
        rot = g.add(np.array([[0, 0, 0, 1], [0, 0, 0.5, 0.8660254]], np.float32), 5126, "VEC4")
        g.doc["animations"] = [{"channels": [{"sampler": 0, "target": {"node": 2,
                                                                       "path": "rotation"}}],
                                "samplers": [{"input": times, "output": rot}]}]
    else:
        g.node(mesh=0)
    g.write(path, glb=glb)
    return {"uv_raw": uv_raw, "scale": scale, "offset": offset, "tangent": tangent,
            "color": color, "joints": joints, "weights": weights, "positions": pos,
            "faces": faces.astype(np.int64)}


def read_gltf_file(path):
    """(JSON dict, buffers) of a .gltf / .glb read with pygltflib and plain file reads (not
    meshtool's reader): the independent side of the round-trip tests."""
    from pygltflib import GLTF2
    path = Path(path)
    g = GLTF2().load(str(path))
    doc = json.loads(g.to_json())
    buffers = []
    for b in doc.get("buffers", []):
        if b.get("uri") is None:
            buffers.append(bytes(g.binary_blob()))
        elif b["uri"].startswith("data:"):
            buffers.append(base64.b64decode(b["uri"].split(",", 1)[1]))
        else:
            from urllib.parse import unquote
            buffers.append((path.parent / unquote(b["uri"])).read_bytes())
    return doc, buffers


_DT = {5126: "<f4", 5125: "<u4", 5123: "<u2", 5121: "<u1", 5122: "<i2", 5120: "<i1"}
_NC = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def gltf_accessor(doc, buffers, index, *, decode=True):
    """One accessor decoded with numpy (byteStride, normalized; no sparse: meshtool's outputs
    write none): (count, ncomp), float64 when ``decode`` and float or normalized."""
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    dt = np.dtype(_DT[acc["componentType"]])
    n = _NC[acc["type"]]
    stride = view.get("byteStride") or dt.itemsize * n
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    buf = buffers[view.get("buffer", 0)]
    out = np.ndarray((acc["count"], n), dtype=dt, buffer=buf, offset=start,
                     strides=(stride, dt.itemsize)).copy()
    if not decode:
        return out
    if acc.get("normalized"):
        d = {"u1": 255.0, "u2": 65535.0, "i1": 127.0, "i2": 32767.0}[dt.str[1:]]
        return np.maximum(out / d, -1.0)
    return out.astype(np.float64) if dt.kind == "f" else out


def gltf_triangles(doc, buffers, prim):
    """(T, 3) int64 triangles of a TRIANGLES primitive (indexed or not)."""
    if "indices" in prim:
        return gltf_accessor(doc, buffers, prim["indices"], decode=False).reshape(-1, 3) \
            .astype(np.int64)
    n = doc["accessors"][prim["attributes"]["POSITION"]]["count"]
    return np.arange(n, dtype=np.int64).reshape(-1, 3)
