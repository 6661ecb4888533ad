"""glTF 2.0 / GLB reader: the canonical mesh-space :class:`~meshtool.asset.Asset` of a document.

The canonical face set is every triangle primitive (modes 4, 5, 6; strips and fans as lists)
of every glTF mesh instanced by the default scene, once, in (mesh, primitive, triangle)
order. Primitives with the same attribute accessors share one vertex block. The default
scene's instances (node -> mesh, world matrix) are listed; :func:`meshtool.asset.world_view`
expands them. Everything is decoded through :mod:`meshtool.gltf` (the one glTF layer).

trimesh ignores ``accessor.normalized`` (KHR_mesh_quantization normals come out as raw
integers), skips triangle-fan primitives and drops normals when merging primitives; hence this
reader.
"""

from __future__ import annotations

import base64
import binascii

import numpy as np

from ..asset import (Asset, Attribute, FaceSource, GltfPrimitive, Image, Material, Provenance,
                     TextureRef)
from ..errors import BadFileError, UnsupportedFormatError
from ..gltf.accessors import (MODE_NAMES, TRIANGLE_MODES, decode_normalized,
                              primitive_triangles, read_accessor)
from ..gltf.document import MIME_TYPES, Document, read_document
from ..gltf.materials import material_infos, texture_transform, uv_transform_of
from ..gltf.nodes import mesh_instances

__all__ = ["read_gltf", "texture_ref", "UV_PREFIX"]

UV_PREFIX = "TEXCOORD_"
_KINDS = {"TEXCOORD": "uv", "COLOR": "color", "TANGENT": "tangent", "JOINTS": "joints",
          "WEIGHTS": "weights"}
_SLOTS = (("base_color", ("pbrMetallicRoughness", "baseColorTexture")),
          ("metallic_roughness", ("pbrMetallicRoughness", "metallicRoughnessTexture")),
          ("normal", ("normalTexture",)), ("occlusion", ("occlusionTexture",)),
          ("emissive", ("emissiveTexture",)))


def _kind(semantic: str) -> str:
    return _KINDS.get(semantic.split("_")[0], "scalar")


def read_gltf(path, resolver=None) -> Asset:
    """Read a .gltf / .glb file into its canonical mesh-space :class:`~meshtool.asset.Asset`.

    Vertex attributes keep their semantic names (``TEXCOORD_0``, ``COLOR_0``, ``TANGENT``,
    ``JOINTS_0``, ``WEIGHTS_0``, custom ``_NAME``): float32 values as stored; UV sets
    dequantized with each primitive's KHR_texture_transform applied (float32); other
    integer attributes in their stored type where every block stores the same type, else
    decoded to float32 (``Attribute.note`` says which). Blocks without an attribute that
    others have are filled with zeros (noted).

    Raises
    ------
    BadFileError, UnsupportedFormatError
        Malformed document, accessor or primitive (see :mod:`meshtool.gltf`); no triangle
        primitive in the default scene; a Draco-compressed primitive without fallback data.
    """
    doc = read_document(path, resolver=resolver)
    p = doc.path
    js = doc.json
    warnings = list(doc.warnings)
    instances = mesh_instances(js, p)
    meshes = doc.items("meshes")
    materials_js = doc.items("materials")
    first_node: dict = {}
    for inst in instances:
        first_node.setdefault(inst.mesh, inst.node)
    blocks: dict = {}             # attribute key -> block index
    block_parts: list = []        # per block: dict of decoded arrays
    prims, faces = [], []
    f_node, f_mesh, f_prim, f_local, f_mat = [], [], [], [], []
    skipped: dict = {}
    n_vert = n_face = 0
    tri_cache: dict = {}
    for mi in sorted(first_node):
        for pi, prim in enumerate(meshes[mi].get("primitives") or []):
            if not isinstance(prim, dict):
                raise BadFileError(f"mesh {mi} primitive {pi} is not an object", p)
            mode = prim.get("mode", 4)
            if mode not in TRIANGLE_MODES:
                name = MODE_NAMES.get(mode, f"mode {mode}")
                skipped[name] = skipped.get(name, 0) + 1
                continue
            attrs = prim.get("attributes") if isinstance(prim.get("attributes"), dict) else {}
            _check_draco(doc, prim, attrs, mi, pi)
            mat = prim.get("material")
            if mat is not None and (not isinstance(mat, int) or not 0 <= mat < len(materials_js)):
                raise BadFileError(f"material {mat!r} does not exist (the file has "
                                   f"{len(materials_js)})", p)
            tkey = (prim.get("indices"), mode, attrs.get("POSITION"))
            if tkey not in tri_cache:
                tri_cache[tkey] = primitive_triangles(doc, prim)
            tri = tri_cache[tkey]
            key = tuple(sorted((k, v) for k, v in attrs.items()))
            if key not in blocks:
                blocks[key] = len(block_parts)
                block_parts.append(_read_block(doc, attrs, prim, mi, pi, n_vert))
                n_vert += block_parts[-1]["count"]
            part = block_parts[blocks[key]]
            part["materials"].append(mat)
            nt = len(tri)
            prims.append(GltfPrimitive(mesh=mi, primitive=pi, face_start=n_face, face_count=nt,
                                       vertex_start=part["start"], vertex_count=part["count"],
                                       attributes=dict(attrs),
                                       targets=_targets(doc, prim, part["count"], mi, pi)))
            faces.append(tri + part["start"])
            f_node.append(np.full(nt, first_node[mi]))
            f_mesh.append(np.full(nt, mi))
            f_prim.append(np.full(nt, pi))
            f_local.append(np.arange(nt))
            f_mat.append(np.full(nt, -1 if mat is None else mat))
            n_face += nt
    if skipped:
        warnings.append("skipped non-triangle primitives: " +
                        ", ".join(f"{n} {k}" for k, n in sorted(skipped.items())))
    if n_face == 0:
        raise BadFileError("the default scene has no triangle primitives"
                           + (f" (skipped: {', '.join(sorted(skipped))})" if skipped else ""), p)
    non_similar = [i.node for i in instances if not i.similarity]
    if non_similar:
        warnings.append(f"{len(non_similar)} nodes (first: {non_similar[0]}) have a world "
                        "transform that is not a rotation times a uniform scale")
    if any(isinstance(n, dict) and n.get("skin") is not None and n.get("mesh") is not None
           for n in doc.items("nodes")):
        warnings.append("skinned meshes read in their bind pose (skins ignored)")
    vertices = np.concatenate([b["POSITION"] for b in block_parts])
    has_n = any(b["NORMAL"] is not None for b in block_parts)
    normals = np.concatenate([b["NORMAL"] if b["NORMAL"] is not None else
                              np.full((b["count"], 3), np.nan) for b in block_parts]) \
        if has_n else None
    attributes = _attributes(block_parts, materials_js, warnings)
    face_material = np.concatenate(f_mat).astype(np.int32)
    if materials_js:
        attributes += (Attribute("material", "face", face_material, kind="material"),)
    images = _images(doc)
    mats = _materials(js, materials_js)
    source = FaceSource(
        face_node=np.concatenate(f_node), face_mesh=np.concatenate(f_mesh),
        face_primitive=np.concatenate(f_prim), face_local=np.concatenate(f_local),
        face_material=face_material,
        node_similarity={i.node: i.similarity for i in instances},
        materials=material_infos(js),
        mesh_names=tuple(str(m.get("name") or "") if isinstance(m, dict) else ""
                         for m in meshes))
    files = tuple(str(f) for f in doc.image_files.values())
    return Asset(vertices=vertices, faces=np.concatenate(faces), normals=normals,
                 provenance=Provenance(path=p, format=doc.format, encoding=doc.format,
                                       resources=files, document=doc),
                 position_dtype=np.float32, attributes=attributes, materials=mats,
                 images=images, instances=tuple(instances), face_source=source,
                 primitives=tuple(prims), warnings=warnings, dropped=tuple(doc.dropped))


def _check_draco(doc, prim, attrs, mi, pi):
    ext = prim.get("extensions") if isinstance(prim.get("extensions"), dict) else {}
    if "KHR_draco_mesh_compression" in ext:
        pos = attrs.get("POSITION")
        accs = doc.items("accessors")
        acc = accs[pos] if isinstance(pos, int) and 0 <= pos < len(accs) else {}
        if not isinstance(acc, dict) or (acc.get("bufferView") is None and
                                         acc.get("sparse") is None):
            raise UnsupportedFormatError(f"mesh {mi} primitive {pi} is compressed with "
                                         "KHR_draco_mesh_compression, which meshtool cannot "
                                         "decode", doc.path)


def _read_block(doc: Document, attrs: dict, prim: dict, mi: int, pi: int, start: int) -> dict:
    """Decoded arrays of one vertex block (POSITION float64, NORMAL float64 or None, and the
    other attributes raw with their accessor's description)."""
    p = doc.path
    if attrs.get("POSITION") is None:
        raise BadFileError(f"mesh {mi} primitive {pi} has no POSITION attribute", p)
    pos = read_accessor(doc, attrs["POSITION"])
    if pos.shape[1] != 3:
        raise BadFileError(f"mesh {mi} primitive {pi} POSITION is not VEC3", p)
    nrm = None
    if attrs.get("NORMAL") is not None:
        nrm = read_accessor(doc, attrs["NORMAL"])
        if nrm.shape != pos.shape:
            raise BadFileError(f"mesh {mi} primitive {pi} NORMAL has {nrm.shape[0]} x "
                               f"{nrm.shape[1]} values for {len(pos)} positions", p)
    other = {}
    accs = doc.items("accessors")
    for name, ai in attrs.items():
        if name in ("POSITION", "NORMAL"):
            continue
        raw = read_accessor(doc, ai, raw=True)
        if len(raw) != len(pos):
            raise BadFileError(f"mesh {mi} primitive {pi} {name} has {len(raw)} values for "
                               f"{len(pos)} positions", p)
        other[name] = (raw, bool(accs[ai].get("normalized")))
    return {"POSITION": pos, "NORMAL": nrm, "other": other, "start": start, "count": len(pos),
            "materials": []}


def _targets(doc, prim, count, mi, pi) -> tuple:
    out = []
    for t, target in enumerate(prim.get("targets") or []):
        if not isinstance(target, dict):
            continue
        got = []
        for sem in ("POSITION", "NORMAL"):
            ai = target.get(sem)
            if ai is None:
                got.append(None)
                continue
            d = read_accessor(doc, ai)
            if d.shape != (count, 3):
                raise BadFileError(f"mesh {mi} primitive {pi} morph target {t} {sem} has "
                                   f"{d.shape[0]} x {d.shape[1]} values for {count} vertices",
                                   doc.path)
            got.append(d)
        out.append(tuple(got))
    return tuple(out)


def _decoded32(raw, normalized):
    if raw.dtype.kind == "f":
        return raw.astype(np.float32)
    if normalized:
        return decode_normalized(raw).astype(np.float32)
    return raw.astype(np.float32)


def _attributes(parts, materials_js, warnings) -> tuple:
    names = []
    for part in parts:
        for name in part["other"]:
            if name not in names:
                names.append(name)
    out = []
    for name in sorted(names, key=lambda n: (n.startswith("_"), n)):
        have = [part["other"].get(name) for part in parts]
        kinds = {(v[0].dtype.newbyteorder("<"), v[1], v[0].shape[1]) for v in have
                 if v is not None}
        widths = {k[2] for k in kinds}
        if len(widths) != 1:
            warnings.append(f"vertex attribute {name} has different widths in different "
                            "primitives; decoded to float32 per primitive, padded with zeros")
        width = max(widths)
        kind = _kind(name)
        notes = []
        if kind == "uv":
            tc = int(name[len(UV_PREFIX):]) if name[len(UV_PREFIX):].isdigit() else 0
            cols = []
            for part, v in zip(parts, have):
                if v is None:
                    cols.append(np.zeros((part["count"], width), np.float32))
                    continue
                uv = _decoded32(*v).astype(np.float64)
                if v[0].dtype.kind != "f":
                    # KHR_mesh_quantization: the texture transform is what dequantizes the
                    # UVs, so the values mean nothing without it. (A float set keeps its
                    # values: a transform there is a texture's tiling, a material property.)
                    mats = [materials_js[m] if m is not None else None
                            for m in part["materials"]]
                    mat = next((m for m in mats if m is not None), None)
                    tr, differ = uv_transform_of(mat, tc)
                    if tr is not None:
                        uv = uv @ tr[:2, :2].T + tr[:2, 2]
                        notes.append("KHR_texture_transform applied")
                    if differ or (tr is not None and len({id(m) for m in mats}) > 1):
                        warnings.append(f"{name}: the texture transforms that dequantize one "
                                        "vertex block disagree; the first is applied")
                cols.append(uv.astype(np.float32))
            values = np.concatenate(cols)
            if any(v is not None and (v[0].dtype.kind != "f" or v[1]) for v in have):
                notes.insert(0, "dequantized")
            normalized = False
        elif len(kinds) == 1:
            dt, normalized, _ = kinds.pop()
            values = np.concatenate([v[0] if v is not None else
                                     np.zeros((part["count"], width), dtype=dt)
                                     for part, v in zip(parts, have)])
        else:
            values = np.concatenate([_pad(_decoded32(*v), width) if v is not None else
                                     np.zeros((part["count"], width), np.float32)
                                     for part, v in zip(parts, have)])
            normalized = False
            notes.append("decoded to float32 (the primitives store it in different types)")
        missing = sum(part["count"] for part, v in zip(parts, have) if v is None)
        if missing:
            notes.append(f"absent on {missing} vertices (primitives without it): zeros")
        out.append(Attribute(name, "vertex", values, kind=kind, normalized=normalized,
                             note="; ".join(dict.fromkeys(notes))))
    return tuple(out)


def _pad(a, width):
    if a.shape[1] == width:
        return a
    out = np.zeros((len(a), width), dtype=a.dtype)
    out[:, :a.shape[1]] = a
    return out


def _images(doc: Document) -> tuple:
    out = []
    views = doc.items("bufferViews")
    for i, img in enumerate(doc.items("images")):
        img = img if isinstance(img, dict) else {}
        uri = img.get("uri")
        mime = img.get("mimeType")
        data = None
        if isinstance(uri, str) and uri.startswith("data:"):
            head, _, payload = uri.partition(",")
            try:
                data = base64.b64decode(payload)
            except (binascii.Error, ValueError):
                data = None
            mime = mime or head[5:].split(";")[0] or None
            name = img.get("name") or f"image{i}"
        elif isinstance(img.get("bufferView"), int) and 0 <= img["bufferView"] < len(views):
            bv = views[img["bufferView"]]
            try:
                buf = doc.buffer(bv.get("buffer", 0))
                off = int(bv.get("byteOffset", 0))
                data = bytes(buf[off:off + int(bv["byteLength"])])
            except (BadFileError, UnsupportedFormatError, KeyError, TypeError, ValueError):
                data = None
            name = img.get("name") or f"image{i}"
        else:
            name = uri if isinstance(uri, str) else img.get("name") or f"image{i}"
        f = doc.image_files.get(i)
        if mime is None and isinstance(name, str):
            mime = MIME_TYPES.get("." + name.rsplit(".", 1)[-1].lower()) if "." in name else None
        out.append(Image(name=str(name), path=f, data=data, mime=mime))
    return tuple(out)


def _materials(js, materials_js) -> tuple:
    out = []
    for m in materials_js:
        m = m if isinstance(m, dict) else {}
        pbr = m.get("pbrMetallicRoughness") if isinstance(m.get("pbrMetallicRoughness"),
                                                          dict) else {}
        textures = {}
        for slot, keys in _SLOTS:
            info = m
            for k in keys:
                info = info.get(k) if isinstance(info, dict) else None
            ref = texture_ref(js, info) if isinstance(info, dict) else None
            if ref is not None:
                textures[slot] = ref
        out.append(Material(
            name=str(m.get("name") or ""),
            base_color=tuple(float(c) for c in pbr.get("baseColorFactor", [1, 1, 1, 1])),
            metallic=float(pbr.get("metallicFactor", 1.0)),
            roughness=float(pbr.get("roughnessFactor", 1.0)),
            emissive=tuple(float(c) for c in m.get("emissiveFactor", [0, 0, 0])),
            textures=textures, source=m))
    return tuple(out)


def texture_ref(js: dict, info: dict):
    """A glTF textureInfo as a :class:`~meshtool.asset.TextureRef` (None without an image)."""
    texs = js.get("textures") or []
    t = info.get("index")
    if not isinstance(t, int) or not 0 <= t < len(texs) or not isinstance(texs[t], dict):
        return None
    src = texs[t].get("source")
    if not isinstance(src, int):
        for e in (texs[t].get("extensions") or {}).values():
            if isinstance(e, dict) and isinstance(e.get("source"), int):
                src = e["source"]
                break
    if not isinstance(src, int):
        return None
    tr = texture_transform(info)
    return TextureRef(image=src, texcoord=int(info.get("texCoord", 0)),
                      transform=None if tr is None else
                      tuple(tuple(float(x) for x in row) for row in tr))
