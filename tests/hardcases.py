"""Generators of hard and broken mesh files, written into a test's tmp_path (issue 7).

Nothing broken is committed: every file is made here from a small valid mesh. Each writer
returns the bytes (or writes the files) and, for formats with a fixed layout, the byte offsets
of its sections, so that tests can truncate a file exactly at a header, a vertex block, a face
block or a GLB chunk.

The base mesh is a curved 4 x 4 grid patch (16 vertices, 18 faces) with analytic unit normals,
so that computed and authored normals differ from face to face and flags are not all equal.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

__all__ = [
    "base_mesh", "ply_ascii", "ply_binary", "obj_text", "stl_ascii", "stl_binary", "off_ascii",
    "glb_bytes", "gltf_files", "sections_ply_binary", "sections_glb", "sections_stl_binary",
    "write", "VALID_WRITERS",
]


# ----------------------------------------------------------------------------- base geometry

def base_mesh(n: int = 4, curvature: float = 0.3):
    """A curved n x n grid patch: z = curvature * (x^2 + y^2) over [-1, 1]^2.

    Returns
    -------
    vertices : (n*n, 3) float64
    faces : (2 (n-1)^2, 3) int64, counter-clockwise seen from +z
    normals : (n*n, 3) float64, the analytic unit normals of the surface
    """
    t = np.linspace(-1.0, 1.0, n)
    x, y = np.meshgrid(t, t, indexing="xy")
    z = curvature * (x ** 2 + y ** 2)
    vertices = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    j, i = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (j * n + i).ravel()
    b, c, d = a + 1, a + n, a + n + 1
    faces = np.stack([np.stack([a, b, d], 1), np.stack([a, d, c], 1)], 1).reshape(-1, 3)
    faces = faces.astype(np.int64)
    g = np.stack([-2 * curvature * vertices[:, 0], -2 * curvature * vertices[:, 1],
                  np.ones(len(vertices))], axis=1)
    normals = g / np.linalg.norm(g, axis=1, keepdims=True)
    return vertices, faces, normals


def _fmt(x) -> str:
    return repr(float(x)) if np.isfinite(x) else ("nan" if np.isnan(x) else ("inf" if x > 0 else "-inf"))


# ----------------------------------------------------------------------------- PLY

def _ply_header(fmt, n_vertices, n_faces, normals, face_count_type="uchar", scalar="float",
                comment="meshtool hard case"):
    lines = ["ply", f"format {fmt} 1.0", f"comment {comment}",
             f"element vertex {n_vertices}"] + [f"property {scalar} {c}" for c in "xyz"]
    if normals:
        lines += [f"property {scalar} {c}" for c in ("nx", "ny", "nz")]
    lines += [f"element face {n_faces}", f"property list {face_count_type} int vertex_indices",
              "end_header"]
    return ("\n".join(lines) + "\n").encode("ascii")


def ply_ascii(vertices, faces, normals=None, *, header_vertices=None, header_faces=None,
              scalar="double", comment=b"meshtool hard case") -> bytes:
    """ASCII PLY; ``header_vertices`` / ``header_faces`` make the header lie about the counts;
    ``comment`` is raw bytes for the header comment (non-UTF-8 tests)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    hv = len(v) if header_vertices is None else header_vertices
    hf = len(f) if header_faces is None else header_faces
    out = [_ply_header("ascii", hv, hf, normals is not None, scalar=scalar,
                       comment="@@").replace(b"@@", comment)]
    rows = v if normals is None else np.hstack([v, np.asarray(normals, dtype=np.float64)])
    out.append("".join(" ".join(_fmt(x) for x in row) + "\n" for row in rows).encode())
    out.append("".join(f"{len(face)} " + " ".join(str(int(i)) for i in face) + "\n"
                       for face in f).encode())
    return b"".join(out)


def ply_binary(vertices, faces, normals=None, *, header_vertices=None, header_faces=None,
               scalar="float") -> bytes:
    """binary_little_endian PLY (float32 or ``scalar="double"`` positions/normals, uchar + int32 faces)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    hv = len(v) if header_vertices is None else header_vertices
    hf = len(f) if header_faces is None else header_faces
    rows = v if normals is None else np.hstack([v, np.asarray(normals, dtype=np.float64)])
    vblock = rows.astype("<f4" if scalar == "float" else "<f8").tobytes()
    frec = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    frec["n"] = 3
    frec["i"] = f
    return (_ply_header("binary_little_endian", hv, hf, normals is not None, scalar=scalar)
            + vblock + frec.tobytes())


def sections_ply_binary(data: bytes, n_vertices: int, n_faces: int, normals: bool) -> dict:
    """Byte offsets where each section of a :func:`ply_binary` file starts and ends."""
    h = data.index(b"end_header\n") + len(b"end_header\n")
    vsize = n_vertices * (24 if normals else 12)
    return {"header_mid": h // 2, "header_end": h, "vertex_mid": h + vsize // 2 + 1,
            "vertex_end": h + vsize, "face_mid": h + vsize + (13 * n_faces) // 2 + 1,
            "face_last_byte": len(data) - 1}


# ----------------------------------------------------------------------------- OBJ, STL, OFF

def obj_text(vertices, faces, normals=None, *, relative: bool = False, comment: bytes = b"",
             index_shift: int = 0) -> bytes:
    """OBJ text. ``relative`` writes negative (relative) indices, each face right after its
    own vertices are known (all vertices first, so ``-1`` is the last vertex);
    ``index_shift`` adds to every 1-based index (to go out of range); ``comment`` is raw
    bytes put in a comment and a group name (non-UTF-8 tests)."""
    v = np.asarray(vertices, dtype=np.float64)
    out = [b"# meshtool hard case " + comment + b"\n"]
    if comment:
        out.append(b"g group_" + comment + b"\n")
    out.append("".join("v " + " ".join(_fmt(x) for x in row) + "\n" for row in v).encode())
    if normals is not None:
        out.append("".join("vn " + " ".join(_fmt(x) for x in row) + "\n"
                           for row in np.asarray(normals, dtype=np.float64)).encode())
    nv = len(v)
    lines = []
    for face in np.asarray(faces):
        idx = [int(i) + 1 + index_shift for i in face]
        if relative:
            idx = [i - nv - 1 for i in idx]
        if normals is not None:
            lines.append("f " + " ".join(f"{i}//{i}" for i in idx) + "\n")
        else:
            lines.append("f " + " ".join(str(i) for i in idx) + "\n")
    out.append("".join(lines).encode())
    return b"".join(out)


def _facet_normals(v, f):
    with np.errstate(all="ignore"):
        n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        ln = np.linalg.norm(n, axis=1, keepdims=True)
        return np.where(ln > 0, n / np.where(ln > 0, ln, 1), 0.0)


def stl_ascii(vertices, faces) -> bytes:
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    fn = _facet_normals(v, f)
    out = ["solid hard\n"]
    for k, face in enumerate(f):
        out.append("  facet normal " + " ".join(_fmt(x) for x in fn[k]) + "\n    outer loop\n")
        for i in face:
            out.append("      vertex " + " ".join(_fmt(x) for x in v[i]) + "\n")
        out.append("    endloop\n  endfacet\n")
    out.append("endsolid hard\n")
    return "".join(out).encode()


def stl_binary(vertices, faces, *, header: bytes = b"meshtool hard case", count=None) -> bytes:
    """Binary STL; ``count`` overrides the triangle count of the header (a lie)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    rec = np.zeros(len(f), dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"] = _facet_normals(v, f)
    rec["v"] = v[f]
    head = header[:80].ljust(80, b" ")
    return head + struct.pack("<I", len(f) if count is None else count) + rec.tobytes()


def sections_stl_binary(data: bytes) -> dict:
    return {"header_mid": 40, "count_mid": 82, "count_end": 84,
            "triangles_mid": 84 + (len(data) - 84) // 2 + 7, "last_byte": len(data) - 1}


def off_ascii(vertices, faces, *, header_vertices=None, header_faces=None) -> bytes:
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    hv = len(v) if header_vertices is None else header_vertices
    hf = len(f) if header_faces is None else header_faces
    out = [f"OFF\n{hv} {hf} 0\n"]
    out += [" ".join(_fmt(x) for x in row) + "\n" for row in v]
    out += [f"3 {int(a)} {int(b)} {int(c)}\n" for a, b, c in f]
    return "".join(out).encode()


# ----------------------------------------------------------------------------- glTF / GLB

def _pad4(b: bytes, fill: bytes = b"\x00") -> bytes:
    return b + fill * ((4 - len(b) % 4) % 4)


def _gltf_doc(vertices, faces, normals, normal_type, extensions_required, byte_length_delta,
              image_uri, bin_uri):
    v = np.asarray(vertices, dtype=np.float32)
    f = np.asarray(faces, dtype=np.uint32)
    blobs, views, accessors = [], [], []

    def add(data: bytes, target, accessor):
        off = sum(len(b) for b in blobs)
        blobs.append(_pad4(data))
        views.append({"buffer": 0, "byteOffset": off, "byteLength": len(data), "target": target})
        accessor["bufferView"] = len(views) - 1
        accessors.append(accessor)
        return len(accessors) - 1

    pos = add(v.tobytes(), 34962, {"componentType": 5126, "count": len(v), "type": "VEC3",
                                   "min": v.min(axis=0).tolist(), "max": v.max(axis=0).tolist()})
    attributes = {"POSITION": pos}
    used = []
    if normals is not None:
        n = np.asarray(normals, dtype=np.float64)
        if normal_type == "float32":
            attributes["NORMAL"] = add(n.astype(np.float32).tobytes(), 34962,
                                       {"componentType": 5126, "count": len(n), "type": "VEC3"})
        else:
            dt, ct, scale, stride = {"int8": (np.int8, 5120, 127, 4),
                                     "int16": (np.int16, 5122, 32767, 8)}[normal_type]
            q = np.round(np.clip(n, -1, 1) * scale).astype(dt)
            q = np.hstack([q, np.zeros((len(q), 1), dtype=dt)])   # stride a multiple of 4
            idx = add(q.tobytes(), 34962, {"componentType": ct, "count": len(n), "type": "VEC3",
                                          "normalized": True})
            views[-1]["byteStride"] = stride
            attributes["NORMAL"] = idx
            used.append("KHR_mesh_quantization")
    ind = add(f.ravel().tobytes(), 34963, {"componentType": 5125, "count": int(f.size),
                                           "type": "SCALAR"})
    primitive = {"attributes": attributes, "indices": ind, "mode": 4, "material": 0}
    required = list(extensions_required)
    if "KHR_draco_mesh_compression" in required:
        primitive["extensions"] = {"KHR_draco_mesh_compression": {
            "bufferView": 0, "attributes": {"POSITION": 0}}}
    material = {"name": "mat", "pbrMetallicRoughness": {"metallicFactor": 0.0,
                                                        "roughnessFactor": 0.5}}
    doc = {"asset": {"version": "2.0", "generator": "meshtool hardcases"},
           "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": "node"}],
           "meshes": [{"name": "patch", "primitives": [primitive]}],
           "materials": [material], "accessors": accessors, "bufferViews": views}
    binary = b"".join(blobs)
    buffer = {"byteLength": len(binary) + byte_length_delta}
    if bin_uri is not None:
        buffer["uri"] = bin_uri
    doc["buffers"] = [buffer]
    if image_uri is not None:
        doc["images"] = [{"uri": image_uri}]
        doc["textures"] = [{"source": 0}]
        material["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
    ext_used = sorted(set(used) | set(required))
    if ext_used:
        doc["extensionsUsed"] = ext_used
    req = sorted(set(required) | ({"KHR_mesh_quantization"} if used else set()))
    if req:
        doc["extensionsRequired"] = req
    return doc, binary


def glb_bytes(vertices, faces, normals=None, *, normal_type="float32", extensions_required=(),
              byte_length_delta=0, image_uri=None, bin_chunk_delta=0) -> bytes:
    """A GLB (JSON + BIN chunks) with one triangle primitive.

    ``byte_length_delta`` makes ``buffers[0].byteLength`` lie; ``bin_chunk_delta`` makes the
    BIN chunk header lie about its length; ``image_uri`` adds a texture that refers to a file.
    """
    doc, binary = _gltf_doc(vertices, faces, normals, normal_type, extensions_required,
                            byte_length_delta, image_uri, None)
    js = _pad4(json.dumps(doc).encode(), b" ")
    bn = _pad4(binary)
    total = 12 + 8 + len(js) + 8 + len(bn)
    return (struct.pack("<III", 0x46546C67, 2, total)
            + struct.pack("<II", len(js), 0x4E4F534A) + js
            + struct.pack("<II", len(bn) + bin_chunk_delta, 0x004E4942) + bn)


def sections_glb(data: bytes) -> dict:
    """Offsets in a GLB: inside the 12-byte header, the JSON chunk, the BIN chunk."""
    jlen = struct.unpack_from("<I", data, 12)[0]
    jend = 20 + jlen
    return {"header_mid": 6, "header_end": 12, "json_chunk_header_mid": 16, "json_mid": 20 + jlen // 2,
            "json_end": jend, "bin_chunk_header_mid": jend + 4, "bin_start": jend + 8,
            "bin_mid": jend + 8 + (len(data) - jend - 8) // 2, "last_byte": len(data) - 1}


def gltf_files(folder, name, vertices, faces, normals=None, *, write_bin=True, image_uri=None,
               byte_length_delta=0, extensions_required=(), normal_type="float32") -> Path:
    """Write NAME.gltf (+ NAME.bin unless ``write_bin`` is False) into folder; return the .gltf path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    doc, binary = _gltf_doc(vertices, faces, normals, normal_type, extensions_required,
                            byte_length_delta, image_uri, f"{name}.bin")
    path = folder / f"{name}.gltf"
    path.write_text(json.dumps(doc, indent=1))
    if write_bin:
        (folder / f"{name}.bin").write_bytes(binary)
    return path


# ----------------------------------------------------------------------------- helpers

def write(folder, name: str, data: bytes) -> Path:
    """Write bytes to folder/name and return the path."""
    p = Path(folder) / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(data)
    return p


def _valid(ext):
    v, f, n = base_mesh()
    return {
        ".ply": lambda: ply_binary(v, f, n),
        "ascii.ply": lambda: ply_ascii(v, f, n),
        ".obj": lambda: obj_text(v, f, n),
        ".stl": lambda: stl_binary(v, f),
        "ascii.stl": lambda: stl_ascii(v, f),
        ".off": lambda: off_ascii(v, f),
        ".glb": lambda: glb_bytes(v, f, n),
    }[ext]()


#: name -> (file extension, bytes of a valid small file of that format)
VALID_WRITERS = {k: (".ply" if "ply" in k else ".stl" if "stl" in k else k, lambda k=k: _valid(k))
                 for k in (".ply", "ascii.ply", ".obj", ".stl", "ascii.stl", ".off", ".glb")}


# ----------------------------------------------------------------------------- outcomes

class Hang(Exception):
    """A call ran past its time bound (raised by :func:`time_bound`)."""


class time_bound:
    """Context manager: raise :class:`Hang` if the block runs longer than ``seconds``.

    Uses SIGALRM (main thread only; elsewhere it does not bound). The bound is a guard against
    hangs, far above the expected time, not a timing assertion.
    """

    def __init__(self, seconds: float):
        self.seconds = seconds

    def __enter__(self):
        import signal
        import threading
        self._on = threading.current_thread() is threading.main_thread()
        if self._on:
            def _raise(signum, frame):
                raise Hang(f"ran longer than {self.seconds} s")
            self._old = signal.signal(signal.SIGALRM, _raise)
            signal.setitimer(signal.ITIMER_REAL, self.seconds)
        return self

    def __exit__(self, *exc):
        import signal
        if self._on:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._old)
        return False


def outcome(fn, path, *args, seconds: float = 30, **kwargs):
    """Call ``fn(path, ...)``: ``("ok", value)`` or ``("error", MeshtoolError)``.

    Anything else (another exception type, a hang) propagates and fails the test; a
    MeshtoolError must name the path: ``str(err).startswith(f"{path}: ")``.
    """
    from meshtool.errors import MeshtoolError
    try:
        with time_bound(seconds):
            return "ok", fn(path, *args, **kwargs)
    except MeshtoolError as err:
        assert str(err).startswith(f"{path}: "), f"error does not name the file: {err!r}"
        assert len(str(err)) > len(f"{path}: ") + 3, f"error without a reason: {err!r}"
        return "error", err


# ----------------------------------------------------------------------------- mutations

def mutate(data: bytes, ops) -> bytes:
    """Apply mutation ops to bytes, in order; positions are taken modulo the current length.

    ops : iterable of tuples
        ``("flip", pos, bit)``, ``("truncate", pos)``, ``("dup", start, length, at)``
        (a copy of a chunk inserted at ``at``), ``("drop", start, length)``,
        ``("set", pos, byte)``, ``("insert", pos, bytes)``.
    """
    b = bytearray(data)
    for op in ops:
        kind = op[0]
        n = len(b)
        if kind == "flip" and n:
            b[op[1] % n] ^= 1 << (op[2] % 8)
        elif kind == "set" and n:
            b[op[1] % n] = op[2] % 256
        elif kind == "truncate":
            del b[op[1] % (n + 1):]
        elif kind == "dup" and n:
            s = op[1] % n
            chunk = bytes(b[s:s + op[2]])
            at = op[3] % (n + 1)
            b[at:at] = chunk
        elif kind == "drop" and n:
            s = op[1] % n
            del b[s:s + op[2]]
        elif kind == "insert":
            at = op[1] % (n + 1)
            b[at:at] = op[2]
    return bytes(b)


def fuzz_seeds():
    """name -> (file name, valid bytes, {other file: bytes}): the files the fuzzers mutate."""
    v, f, n = base_mesh()
    doc, binary = _gltf_doc(v, f, n, "float32", (), 0, None, "seed.bin")
    return {
        "ply-binary": ("seed.ply", ply_binary(v, f, n), {}),
        "ply-ascii": ("seed.ply", ply_ascii(v, f, n), {}),
        "obj": ("seed.obj", obj_text(v, f, n), {}),
        "stl-binary": ("seed.stl", stl_binary(v, f), {}),
        "stl-ascii": ("seed.stl", stl_ascii(v, f), {}),
        "off": ("seed.off", off_ascii(v, f), {}),
        "glb": ("seed.glb", glb_bytes(v, f, n), {}),
        "glb-quantized": ("seed.glb", glb_bytes(v, f, n, normal_type="int16"), {}),
        "gltf-json": ("seed.gltf", json.dumps(doc).encode(), {"seed.bin": binary}),
    }


def run_case(path, *, seconds: float = 10.0, bake_dir=None):
    """One fuzz case: read, load (normals), criteria and flags, and (when ``bake_dir`` is given
    and the bake API exists) bake and save. Returns "ok" or the MeshtoolError class name.

    Raises anything else (the fuzzers' failure) and :class:`Hang` past ``seconds``.
    """
    from meshtool.errors import MeshtoolError
    from meshtool.criteria import face_criteria
    from meshtool.guard import decide_normalize
    try:
        with time_bound(seconds):
            from meshtool.loading import load
            mesh = load(path)
            crit = face_criteria(mesh.corner_normals)
            d = decide_normalize(crit, face_degenerate=mesh.face_degenerate)
            norm = np.asarray(d.normalize)
            assert norm.dtype == bool and norm.shape == (mesh.n_faces,)
            assert norm[mesh.face_degenerate].all()
            assert norm[~np.isfinite(crit.eta)].all()
            if bake_dir is not None:
                _bake_and_check(mesh, path, bake_dir)
            return "ok"
    except MeshtoolError as err:
        assert str(err).startswith(f"{path}: "), f"error does not name the file: {err!r}"
        import re
        wrapped = re.search(r"\((\w+(?:Error|Exception|Warning)): ", err.message)
        # a library exception re-raised by a catch-all: a MeshtoolError, but its reason is
        # the library's words; the long fuzz run counts these separately
        return type(err).__name__ + (f"[{wrapped.group(1)}]" if wrapped else "")


def _bake_and_check(mesh, path, bake_dir):
    """bake + save to PLY, then read the output back with plyfile: same faces, same flags."""
    from plyfile import PlyData

    from meshtool.pipeline import bake, save
    result = bake(mesh)
    norm = np.asarray(result.normalize)
    assert norm.dtype == bool and norm.shape == (mesh.n_faces,)
    assert norm[~np.isfinite(result.value)].all()
    out = Path(bake_dir) / (Path(path).stem + ".ply")
    save(result, out)
    face = PlyData.read(str(out))["face"]
    assert face.count == mesh.n_faces
    assert np.array_equal(np.asarray(face["normalize"]) == 1.0, norm)
