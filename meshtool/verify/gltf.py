"""Reading the flags of a glTF/GLB as a renderer meets them, whatever tool wrote it last.

pygltflib parses the container and the JSON; the accessors are decoded here (byteStride,
sparse substitution, normalized integers as KHR_mesh_quantization defines them), so that
verify does not depend on meshtool's own glTF loader: a file baked by meshtool and then
rewritten by gltfpack, gltf-transform or Blender is read as those tools left it.

Per triangle primitive (each once, in mesh space, as the bake counts them), the flag comes from:

1. ``extras.meshtool.normalize`` of the primitive (split layout);
2. a ``_FEATURE_ID_0`` vertex attribute (feature-ID layout, EXT_mesh_features): per face the
   ID of its corners, 0 = skip, an integer >= 1 = normalize; corners that disagree: no flag;
3. a ``_NORMALIZE`` vertex attribute (portable layout): 0 = skip, other finite = normalize;
   corners that disagree: no flag;
4. the material's ``extras.meshtool.normalize`` (the normalize group's material clone, when a
   tool dropped the primitive's extras): normalize;

else the faces have no flag (``missing``).

Classes (issue 16), where the file has them: ``extras.meshtool.tier`` of a split primitive
(kept by gltfpack ``-ke``), else of its material clone; the ``meshtool_tier`` feature-ID set
(features layout) or the ``_TIER`` attribute (portable layout), with the method names of the
primitive's ``extras.meshtool.tiers`` or the record's parameters.
"""

from __future__ import annotations

import base64
import os
from dataclasses import replace
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from ..errors import BadFileError, UnsupportedFormatError
from ..gltf import features
from ..kernels.tiers import METHODS, TIER_PROPERTY
from .parts import Part, tier_indices

__all__ = ["read_gltf_parts", "accessor", "mesh_transforms_ok", "FLAG_ATTRIBUTES"]

#: Vertex attributes that carry a flag, in the order they are looked for.
FLAG_ATTRIBUTES = ("_FEATURE_ID_0", "_NORMALIZE")

_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16,
               5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


class _Doc:
    def __init__(self, path: Path):
        import pygltflib
        self.path = path
        try:
            g = pygltflib.GLTF2().load(str(path))
        except Exception as exc:  # noqa: BLE001 - a library failing on bad data: one line
            raise BadFileError(f"cannot read glTF ({type(exc).__name__}: "
                               f"{' '.join(str(exc).split())[:200]})", path) from None
        if g is None:
            raise BadFileError("cannot read glTF", path)
        self.g = g
        self._buffers: dict = {}

    def buffer(self, i: int) -> bytes:
        if i not in self._buffers:
            self._buffers[i] = self._load_buffer(i)
        return self._buffers[i]

    def _load_buffer(self, i: int) -> bytes:
        try:
            b = self.g.buffers[i]
        except (IndexError, TypeError):
            raise BadFileError(f"buffer {i} is missing", self.path) from None
        uri = b.uri
        if uri is None:                            # the GLB's BIN chunk
            blob = self.g.binary_blob()
            if blob is None:
                raise BadFileError(f"buffer {i} has no data (no BIN chunk)", self.path)
            return bytes(blob)
        if uri.startswith("data:"):
            try:
                return base64.b64decode(uri.split(",", 1)[1])
            except (IndexError, ValueError):
                raise BadFileError(f"buffer {i}: bad data URI", self.path) from None
        return _read_inside(self.path, unquote(uri), f"buffer {i}")


def _read_inside(path: Path, rel: str, what: str) -> bytes:
    """A resource of the asset, read only from inside its folder."""
    base = os.path.realpath(path.parent)
    target = os.path.realpath(os.path.join(base, rel))
    if os.path.isabs(rel) or not (target + os.sep).startswith(base + os.sep):
        raise BadFileError(f"{what} {rel!r} points outside the asset's folder (not read)", path)
    try:
        with open(target, "rb") as fh:
            return fh.read()
    except OSError as exc:
        raise BadFileError(f"{what} {rel!r}: {exc.strerror or exc}", path) from None


def _strided(doc: _Doc, view_index: int, offset: int, count: int, dt, width: int, what: str):
    try:
        v = doc.g.bufferViews[view_index]
    except (IndexError, TypeError):
        raise BadFileError(f"{what}: bufferView {view_index} is missing", doc.path) from None
    data = doc.buffer(v.buffer)
    item = np.dtype(dt).itemsize * width
    stride = v.byteStride or item
    start = (v.byteOffset or 0) + (offset or 0)
    end = start + (stride * (count - 1) + item if count else 0)
    if end > (v.byteOffset or 0) + v.byteLength or end > len(data):
        raise BadFileError(f"{what} runs past the end of its bufferView", doc.path)
    if count == 0:
        return np.zeros((0, width), dtype=dt)
    a = np.ndarray((count, width), dtype=np.dtype(dt).newbyteorder("<"), buffer=data,
                   offset=start, strides=(stride, np.dtype(dt).itemsize))
    return np.array(a)


def accessor(doc: _Doc, index: int, *, raw: bool = False) -> np.ndarray:
    """(count, width) values of accessor ``index``; float32 decoded unless ``raw``.

    Normalized integers decode as KHR_mesh_quantization says: ``max(c / (2^(b-1) - 1), -1)``
    for signed and ``c / (2^b - 1)`` for unsigned, in float64, then rounded to float32.
    """
    what = f"accessor {index}"
    try:
        a = doc.g.accessors[index]
        dt = _COMPONENTS[a.componentType]
        width = _WIDTH[a.type]
        count = int(a.count)
    except (IndexError, KeyError, TypeError):
        raise BadFileError(f"{what} is missing or of an unsupported type", doc.path) from None
    if a.bufferView is not None:
        arr = _strided(doc, a.bufferView, a.byteOffset or 0, count, dt, width, what)
    else:
        arr = np.zeros((count, width), dtype=dt)
    sp = a.sparse
    if sp is not None and sp.count:
        idt = _COMPONENTS.get(sp.indices.componentType)
        if idt is None:
            raise BadFileError(f"{what}: sparse indices of an unknown type", doc.path)
        idx = _strided(doc, sp.indices.bufferView, sp.indices.byteOffset or 0, sp.count, idt, 1,
                       f"{what} sparse indices").ravel().astype(np.int64)
        vals = _strided(doc, sp.values.bufferView, sp.values.byteOffset or 0, sp.count, dt,
                        width, f"{what} sparse values")
        if idx.size and (idx.min() < 0 or idx.max() >= count):
            raise BadFileError(f"{what}: sparse index out of range", doc.path)
        arr[idx] = vals
    if raw:
        return arr
    out = arr.astype(np.float64)
    if a.normalized and np.dtype(dt).kind in "iu":
        bits = np.dtype(dt).itemsize * 8
        out = (np.maximum(out / (2.0 ** (bits - 1) - 1), -1.0) if np.dtype(dt).kind == "i"
               else out / (2.0 ** bits - 1))
    return out.astype(np.float32)


def _triangles(doc: _Doc, prim, n_vertices: int) -> np.ndarray | None:
    """(F, 3) int64 of a TRIANGLES / STRIP / FAN primitive (None for points and lines)."""
    mode = 4 if prim.mode is None else int(prim.mode)
    if mode not in (4, 5, 6):
        return None
    if prim.indices is not None:
        idx = accessor(doc, prim.indices, raw=True).ravel().astype(np.int64)
    else:
        idx = np.arange(n_vertices, dtype=np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= n_vertices):
        raise BadFileError(f"a primitive's index is out of range [0, {n_vertices})", doc.path)
    if mode == 4:
        if len(idx) % 3:
            raise BadFileError(f"a TRIANGLES primitive has {len(idx)} indices, not a multiple "
                               "of 3", doc.path)
        return idx.reshape(-1, 3)
    k = np.arange(max(len(idx) - 2, 0))
    if mode == 5:                                    # strip: every other triangle flipped
        a, b = np.where(k % 2 == 0, k, k + 1), np.where(k % 2 == 0, k + 1, k)
        return np.stack([idx[a], idx[b], idx[k + 2]], axis=1)
    return np.stack([np.full(len(k), idx[0] if len(idx) else 0), idx[k + 1], idx[k + 2]],
                    axis=1)                          # fan


def _meshtool_extras(obj) -> dict:
    ex = getattr(obj, "extras", None)
    mt = ex.get("meshtool") if isinstance(ex, dict) else None
    return mt if isinstance(mt, dict) else {}


def _per_face(values: np.ndarray, faces: np.ndarray):
    """(F,) value of a per-vertex scalar constant over each face, and (F,) agreement."""
    v = values.reshape(-1)[faces]
    same = (v[:, 0] == v[:, 1]) & (v[:, 1] == v[:, 2])
    return v[:, 0], same


def _attribute_flags(doc: _Doc, prim, name: str, faces: np.ndarray) -> np.ndarray:
    index = vars(prim.attributes)[name]
    vals, same = _per_face(accessor(doc, index, raw=name == "_FEATURE_ID_0")
                           .astype(np.float64), faces)
    flags = np.full(len(faces), -1, dtype=np.int8)
    ok = same & np.isfinite(vals)
    if name == "_FEATURE_ID_0":
        ok &= (vals >= 0) & (vals == np.round(vals))
    flags[ok] = np.where(vals[ok] == 0, 0, 1)
    return flags


def _feature_ids_are_ours(prim) -> bool:
    """False where the primitive declares ``_FEATURE_ID_0`` as another feature set (a label
    that does not name meshtool)."""
    ext = (prim.extensions or {}).get("EXT_mesh_features") if prim.extensions else None
    for fid in (ext or {}).get("featureIds", []) if isinstance(ext, dict) else []:
        if isinstance(fid, dict) and fid.get("attribute") == 0:
            label = fid.get("label")
            if isinstance(label, str) and "meshtool" not in label.lower():
                return False
    return True


def _local(node) -> np.ndarray:
    if node.matrix is not None and len(node.matrix) == 16:
        return np.array(node.matrix, dtype=np.float64).reshape(4, 4).T
    m = np.eye(4)
    x, y, z, w = node.rotation if node.rotation is not None else (0.0, 0.0, 0.0, 1.0)
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    s = np.array(node.scale if node.scale is not None else (1.0, 1.0, 1.0), dtype=np.float64)
    m[:3, :3] = r * s[None, :]
    m[:3, 3] = node.translation if node.translation is not None else (0.0, 0.0, 0.0)
    return m


def _is_similarity(m: np.ndarray, rtol: float = 1e-6) -> bool:
    m3 = m[:3, :3]
    g = m3.T @ m3
    s2 = np.trace(g) / 3
    return bool(s2 > 0 and np.all(np.abs(g - s2 * np.eye(3)) <= rtol * s2))


def mesh_transforms_ok(g) -> dict:
    """{mesh index: False} for meshes placed under a transform that is not a rotation times a
    uniform scale (their flags cannot hold, docs/schema.md "Transforms")."""
    nodes = g.nodes or []
    if g.scenes:
        scene = g.scenes[g.scene if g.scene is not None else 0]
        roots = list(scene.nodes or [])
    else:
        children = {c for n in nodes for c in (n.children or [])}
        roots = [i for i in range(len(nodes)) if i not in children]
    out: dict = {}
    stack = [(i, np.eye(4), 0) for i in roots]
    while stack:
        i, parent, depth = stack.pop()
        if not 0 <= i < len(nodes) or depth > 256:
            continue
        world = parent @ _local(nodes[i])
        if nodes[i].mesh is not None:
            out[nodes[i].mesh] = out.get(nodes[i].mesh, True) and _is_similarity(world)
        stack.extend((c, world, depth + 1) for c in nodes[i].children or [])
    return out


def read_gltf_parts(path) -> tuple[list, dict | None]:
    """Every triangle primitive of a glTF/GLB with its flags, and the bake record.

    Returns
    -------
    parts : list of Part
        Each triangle primitive once, in mesh space (as the bake counts faces).
    record : dict or None
        ``asset.extras.meshtool`` when present.

    Raises
    ------
    BadFileError
        Not a glTF, or broken accessors, buffers or indices.
    UnsupportedFormatError
        A required extension that changes what the accessors hold (Draco, meshopt
        compression).
    """
    path = Path(path)
    doc = _Doc(path)
    g = doc.g
    required = set(g.extensionsRequired or [])
    compressed = required & {"KHR_draco_mesh_compression", "EXT_meshopt_compression",
                             "KHR_meshopt_compression"}
    if compressed:
        raise UnsupportedFormatError(f"requires {', '.join(sorted(compressed))}; decompress "
                                     "it first (e.g. gltfpack without -c, gltf-transform "
                                     "copy)", path)
    transforms = mesh_transforms_ok(g)
    rec = (g.asset.extras or {}).get("meshtool") if isinstance(g.asset.extras, dict) else None
    rec = rec if isinstance(rec, dict) else None
    parts = []
    for mi, mesh in enumerate(g.meshes or []):
        for pi, prim in enumerate(mesh.primitives or []):
            attrs = {k: v for k, v in vars(prim.attributes).items() if v is not None}
            if "POSITION" not in attrs:
                continue
            positions = accessor(doc, attrs["POSITION"])
            faces = _triangles(doc, prim, len(positions))
            if faces is None:
                continue
            normals = accessor(doc, attrs["NORMAL"]) if "NORMAL" in attrs else None
            pe = _meshtool_extras(prim)
            if isinstance(pe.get("normalize"), bool):
                flags = np.full(len(faces), int(pe["normalize"]), dtype=np.int8)
                source = "split"
            elif "_FEATURE_ID_0" in attrs and _feature_ids_are_ours(prim):
                flags, source = _attribute_flags(doc, prim, "_FEATURE_ID_0", faces), "features"
            elif "_NORMALIZE" in attrs:
                flags, source = _attribute_flags(doc, prim, "_NORMALIZE", faces), "portable"
            elif prim.material is not None and 0 <= prim.material < len(g.materials or []) \
                    and _meshtool_extras(g.materials[prim.material]).get("normalize") is True:
                flags, source = np.ones(len(faces), dtype=np.int8), "material"
            else:
                flags, source = np.full(len(faces), -1, dtype=np.int8), "none"
            part = Part(name=f"mesh {mi} primitive {pi}", flags=flags, tri_vertices=faces,
                        tri_normals=faces, positions=positions, normals=normals,
                        transform_ok=transforms.get(mi, True), source=source)
            parts.append(_with_tiers(doc, part, mesh, prim, rec))
    return parts, rec


def _with_tiers(doc: _Doc, part: Part, mesh, prim, record) -> Part:
    """The part with its classes, where the primitive (or its material) has them."""
    from ..render.tiers import record_methods
    g = doc.g
    name = _meshtool_extras(prim).get(TIER_PROPERTY)
    if name is None and prim.material is not None and 0 <= prim.material < len(g.materials or []):
        name = _meshtool_extras(g.materials[prim.material]).get(TIER_PROPERTY)
    if name is not None:
        if not isinstance(name, str) or name not in METHODS:
            raise BadFileError(f"{part.name}: extras.meshtool.tier must be one of "
                               f"{', '.join(METHODS)}, got {name!r}", doc.path)
        return replace(part, tiers=np.zeros(part.n_faces, np.int8), tier_names=(name,))
    attrs = {k: v for k, v in vars(prim.attributes).items() if v is not None}
    attr = features.tier_attribute(_prim_dict(prim))
    if attr is None and "_TIER" in attrs:
        attr = "_TIER"
    if attr is None or attr not in attrs:
        return part
    names = _meshtool_extras(prim).get("tiers") or record_methods(
        {"parameters": _mesh_parameters(mesh)}) or record_methods(record)
    if not names or any(not isinstance(m, str) or m not in METHODS for m in names):
        raise BadFileError(f"{part.name} has classes ({attr}) but no valid method names "
                           "(extras.meshtool.tiers or the record's parameters)", doc.path)
    vals, same = _per_face(accessor(doc, attrs[attr], raw=True).astype(np.float64),
                           part.tri_vertices)
    tiers = tier_indices(np.where(same, vals, np.nan), len(names))
    return replace(part, tiers=tiers, tier_names=tuple(names))


def _prim_dict(prim) -> dict:
    """The bits of a pygltflib primitive :mod:`meshtool.gltf.features` reads, as a dict."""
    attrs = {k: v for k, v in vars(prim.attributes).items() if v is not None}
    return {"attributes": attrs, "extensions": prim.extensions or {}}


def _mesh_parameters(mesh) -> dict:
    mt = _meshtool_extras(mesh)
    p = mt.get("parameters")
    return p if isinstance(p, dict) else {}
