"""Any asset (PLY, OBJ, OFF, STL, a mesh in memory) -> a new glTF document carrying the flags
it is given (schema "meshtool/1", docs/schema.md). No flag is decided here.

* Vertex data: POSITION (float32), NORMAL (the float32 unit normals the flags hold for),
  UV sets as TEXCOORD_n (OBJ ``vt``, PLY ``s t`` / ``u v`` / ``texture_u texture_v`` pairs,
  PLY per-wedge ``texcoord``; V flipped to glTF's top-left origin), colours as COLOR_n (PLY
  ``red green blue [alpha]`` uchar / ushort as normalized integers, float as float; OBJ / OFF
  float colours; face colours per corner), every other scalar as a custom attribute
  ``_NAME`` (float32, or its own 8/16-bit integer type).
* Face-varying data (per-wedge UVs, face colours and other face values, crease-split
  normals) splits vertices where corners differ: one vertex per distinct
  (vertex, corner data).
* Structure: one node and mesh per OBJ group (one mesh named after the file without groups),
  one primitive per material (OBJ ``usemtl``, PLY ``texnumber``); split layout: each
  primitive as the normalize group (a clone of its material) and the skip group; portable:
  unwelded with ``_ETA`` / ``_NORMALIZE``; features: one primitive with the flag as an
  EXT_mesh_features feature ID, vertices split where the flags differ
  (:mod:`meshtool.gltf.features`).
* Materials: the asset's PBR-ish records (OBJ ``mtl``: ``Kd`` + ``d`` -> baseColorFactor,
  ``map_Kd`` -> baseColorTexture, ``Ke`` / ``map_Ke`` -> emissive, ``Ns`` -> roughness);
  textures embedded in a GLB or copied next to a .gltf. A mesh without materials gets a rough
  dielectric stand-in whose diffuse part is the scene default's ``kd`` 0.8.

What glTF cannot hold (face lists of varying length, STL facet normals, texture slots other
than base colour and emissive, extra PLY elements, comments) is returned as ``dropped``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..asset import Asset
from ..gltf.accessors import ARRAY_BUFFER, FLT_MAX, BufferBuilder
from ..gltf.document import MIME_TYPES
from .asset_ply import WriteReport
from .checksum import face_geometry_checksum
from .companions import image_name
from ..gltf import features
from .gltf_edit import (TIER_ATTRIBUTE, Materials, b64, features_primitive, primitive_record,
                        split_primitive, tier_accessor, write_document)
from .vertex_split import split_by_corners, unit_placeholder

__all__ = ["write_built", "stand_in_material"]

_UV_PAIRS = (("s", "t"), ("u", "v"), ("texture_u", "texture_v"), ("texture_s", "texture_t"))
_RGBA = ("red", "green", "blue", "alpha")
#: Custom attribute component types glTF's validator accepts as they are.
_KEEP_INT = (np.dtype("int8"), np.dtype("uint8"), np.dtype("int16"), np.dtype("uint16"))


def stand_in_material(name: str) -> dict:
    """The material of a mesh read from a format without glTF materials: a rough dielectric
    whose diffuse part is the scene default's ``kd`` 0.8 (what the bake assumed without a
    scene, :class:`meshtool.scene.Material`). Without one, glTF's default material applies,
    a rough metal with no diffuse part (``kd`` = 0 in :func:`meshtool.scene.material_from_pbr`):
    a viewer shows it dark, meshtool's renderers flat white."""
    return {"name": name, "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0],
                                                    "metallicFactor": 0.0,
                                                    "roughnessFactor": 1.0}}


class _Channel:
    """One output vertex attribute: per-vertex values (gathered by source vertex) or
    per-corner values (gathered by first corner)."""

    def __init__(self, semantic, values, corner: bool, normalized=False, source=""):
        self.semantic = semantic
        self.values = values
        self.corner = corner
        self.normalized = normalized
        self.source = source


def _as_custom(v, name, dropped):
    """A custom attribute's values in a type glTF takes: 8/16-bit integers and float32 as
    they are, everything else as float32 (noted when that does not hold every value, and
    non-finite values, which glTF accessors may not hold, clamped / zeroed and noted)."""
    v = np.asarray(v)
    if v.dtype.newbyteorder("=") in _KEEP_INT:
        return v
    with np.errstate(over="ignore", invalid="ignore"):
        f = v.astype(np.float32)
    if v.dtype != np.float32 and not np.array_equal(f.astype(v.dtype), v, equal_nan=True):
        dropped.append(f"{name}: written as float32, which does not hold every value exactly")
    if not np.isfinite(f).all():
        n = int(np.count_nonzero(~np.isfinite(f)))
        f = np.nan_to_num(f, nan=0.0, posinf=FLT_MAX, neginf=-FLT_MAX)
        dropped.append(f"{name}: {n} non-finite float32 values (glTF accessors hold none) "
                       "written as 0 / +-FLT_MAX")
    return f


def _channels(asset: Asset, dropped: list, notes: list) -> list:
    """The glTF vertex attributes of an asset (per vertex or per corner), in order."""
    out = []
    attrs = asset.attributes
    names = {a.name: a for a in attrs if a.domain == "vertex" and not a.is_list()}
    used = set()
    n_uv = n_color = 0

    def uv(values, corner, source):
        nonlocal n_uv
        v = np.asarray(values, dtype=np.float32)
        if v.shape[-1] > 2:
            if bool(np.any(v[..., 2:] != 0)):
                dropped.append(f"{source}: the third texture coordinate (glTF UVs are 2-D)")
            v = v[..., :2]
        v = v.copy()
        v[..., 1] = 1 - v[..., 1]              # PLY / OBJ bottom-left origin -> glTF's top-left
        bad = ~np.isfinite(v).all(axis=-1)
        if bad.any():                          # OBJ corners without vt (NaN): glTF needs numbers
            v[bad] = 0.0
            notes.append(f"{source}: {int(bad.sum())} vertices without a texture coordinate "
                         "are written with (0, 0)")
        out.append(_Channel(f"TEXCOORD_{n_uv}", v, corner, source=source))
        n_uv += 1

    def color(values, corner, source, normalized):
        nonlocal n_color
        out.append(_Channel(f"COLOR_{n_color}", values, corner, normalized, source))
        n_color += 1

    for a in attrs:                               # UV sets first: TEXCOORD_0 is the main one
        if a.domain == "vertex" and a.kind == "uv" and a.values.ndim == 2:
            uv(a.values, False, a.name)
            used.add(("vertex", a.name))
    for su, sv in _UV_PAIRS:
        if su in names and sv in names:
            uv(np.column_stack([names[su].values, names[sv].values]), False, f"{su} {sv}")
            used.update((("vertex", su), ("vertex", sv)))
    for a in attrs:
        if a.domain == "corner" and a.kind == "uv":
            uv(a.values, True, a.name)
            used.add(("corner", a.name))
    for domain in ("vertex", "face"):
        group = {a.name: a for a in attrs if a.domain == domain and not a.is_list()}
        rgb = [group.get(c) for c in _RGBA[:3]]
        if all(c is not None for c in rgb):
            cols = rgb + ([group["alpha"]] if "alpha" in group else [])
            dts = {c.values.dtype.newbyteorder("=") for c in cols}
            v = np.column_stack([c.values for c in cols])
            norm = False
            if dts == {np.dtype("uint8")} or dts == {np.dtype("uint16")}:
                v = v.astype(dts.pop())
                norm = True
            else:
                v = np.clip(v.astype(np.float32), 0, 1)
            color(v, domain == "face", " ".join(c.name for c in cols), norm)
            used.update((domain, c.name) for c in cols)
        for a in attrs:
            if a.domain == domain and a.kind == "color" and a.values.ndim == 2 and \
                    a.values.shape[1] in (3, 4) and (domain, a.name) not in used:
                v = a.values.astype(np.float32)
                if v.size and float(np.nanmax(v)) > 1.0:     # OFF colours given as 0..255
                    v = v / 255.0
                color(np.clip(v, 0, 1), domain == "face", a.name, False)
                used.add((domain, a.name))
    for a in attrs:
        key = (a.domain, a.name)
        if key in used or (a.domain == "face" and a.kind in ("material", "label")
                           and a.name in ("material", "group", "texnumber")):
            continue
        if a.domain == "corner":
            dropped.append(f"corner attribute {a.name!r} (not a UV set)")
            continue
        if a.is_list() and (a.counts is not None or a.values.ndim != 2 or
                            a.values.shape[1] > 4):
            dropped.append(f"{a.domain} list property {a.name!r} (glTF has no lists)")
            continue
        if a.kind == "normal":
            dropped.append(f"{a.domain} attribute {a.name!r} (glTF has no per-face normals)")
            continue
        v = _as_custom(a.values, f"{a.domain} attribute {a.name!r}", dropped)
        if v.ndim == 2 and v.shape[1] > 4:
            dropped.append(f"{a.domain} attribute {a.name!r} ({v.shape[1]} components)")
            continue
        sem = "_" + "".join(c if c.isalnum() else "_" for c in a.name).upper()
        if any(c.semantic == sem for c in out):
            sem = f"{sem}_{a.domain.upper()}"
        out.append(_Channel(sem, v, a.domain == "face", source=a.name))
    return out


def _groups(asset: Asset):
    """(mesh name, faces of the mesh) per OBJ group, else one for the whole asset."""
    g = asset.attribute("group", "face")
    stem = Path(asset.path).stem if asset.path else "mesh"
    if g is None or not g.labels or len(g.labels) < 2:
        return [(stem, np.arange(asset.n_faces))]
    ids = np.asarray(g.values)
    if not asset.triangles_are_records():
        ids = ids[asset.face_polygon]
    out = []
    for gid in np.unique(ids):
        name = g.labels[gid] if gid >= 0 else "(no group)"
        out.append((name, np.flatnonzero(ids == gid)))
    return out


def _face_material(asset: Asset):
    for name in ("material", "texnumber"):
        a = asset.attribute(name, "face")
        if a is not None and a.values.ndim == 1:
            ids = np.asarray(a.values).astype(np.int64)
            return ids if asset.triangles_are_records() else ids[asset.face_polygon]
    if len(asset.materials) == 1:
        return np.zeros(asset.n_faces, dtype=np.int64)
    return None


def _materials(asset: Asset, out: BufferBuilder, stem: str, dropped, warnings):
    """glTF materials, textures and images of an asset's materials; image bytes by index."""
    js = out.doc
    mats, textures, images, data = [], [], [], {}
    image_index: dict = {}
    taken: dict = {}
    for m in asset.materials:
        base = [float(np.clip(c, 0, 1)) for c in m.base_color]
        gm = {"name": m.name, "pbrMetallicRoughness": {
            "baseColorFactor": base, "metallicFactor": float(m.metallic),
            "roughnessFactor": float(m.roughness)}}
        if any(m.emissive):
            gm["emissiveFactor"] = [float(np.clip(c, 0, 1)) for c in m.emissive]
        if base[3] < 1:
            gm["alphaMode"] = "BLEND"
        for slot, ref in m.textures.items():
            if slot not in ("base_color", "emissive"):
                dropped.append(f"material {m.name!r} {slot} texture (not written to glTF)")
                continue
            if ref.image not in image_index:
                img = asset.images[ref.image]
                raw = img.read()
                name = image_name(img, stem, taken, raw)
                entry = {"uri": name}
                ext = "." + name.rsplit(".", 1)[-1].lower() if "." in name else ""
                if ext in MIME_TYPES:
                    entry["mimeType"] = MIME_TYPES[ext]
                if raw is None:
                    warnings.append(f"texture {img.name!r} of material {m.name!r} is missing; "
                                    "the output refers to it as well")
                else:
                    data[len(images)] = raw
                images.append(entry)
                textures.append({"source": len(images) - 1})
                image_index[ref.image] = len(textures) - 1
            key = "baseColorTexture" if slot == "base_color" else "emissiveTexture"
            info = {"index": image_index[ref.image]}
            if slot == "base_color":
                gm["pbrMetallicRoughness"][key] = info
            else:
                gm[key] = info
                gm.setdefault("emissiveFactor", [1.0, 1.0, 1.0])
        mats.append(gm)
    if images:
        js["images"] = images
        js["textures"] = textures
    return mats, data


def write_built(path, asset: Asset, *, fmt: str, layout: str, params: dict, normalize, eta,
                highlight, vertex_normals32, corner_normals32, bound=None,
                record=None, tier=None, tier_names=()) -> WriteReport:
    """Write a new glTF document for a non-glTF asset with the given flags per face.

    Parameters are those of :func:`meshtool.io.gltf_edit.write_baked` (the record gets the
    ``checksum`` of the faces as written, positions and NORMAL, for ``meshtool verify``).

    Returns
    -------
    WriteReport
    """
    dropped, warnings = [], []
    js = {"asset": {"version": "2.0", "generator": "meshtool"}, "scene": 0, "scenes": [{}],
          "nodes": [], "meshes": []}
    out = BufferBuilder(js)
    faces = np.asarray(asset.faces, dtype=np.int64)
    n = len(faces)
    chans = _channels(asset, dropped, warnings)
    fp = None if asset.triangles_are_records() else asset.face_polygon
    corner_arrays = []
    for c in chans:
        if c.corner:
            v = np.asarray(c.values)
            if v.ndim == 3:                                   # (F, 3, k) corner data
                c.values = np.ascontiguousarray(v)
            else:                                             # face data, per corner
                rows = v if fp is None else v[fp]
                c.values = np.repeat(rows.reshape(n, 1, -1), 3, axis=1)
            corner_arrays.append(c.values)
    if corner_normals32 is not None:
        corner_arrays.append(np.ascontiguousarray(corner_normals32, dtype=np.float32))
    if layout == "features":                  # vertices split where the flags differ
        group = normalize if tier is None else np.asarray(tier, np.int16) + 1
        corner_arrays.append(np.repeat(np.asarray(group, dtype=np.uint8)[:, None], 3, 1))
    if corner_arrays and layout in ("split", "features"):
        faces_out, src_v, first = split_by_corners(faces, *corner_arrays)
    else:
        faces_out, src_v, first = faces, None, None
    if corner_normals32 is not None:
        vn = np.ascontiguousarray(corner_normals32, dtype=np.float32).reshape(-1, 3)
        vn = vn[first] if first is not None else vn
    else:
        vn = np.asarray(vertex_normals32, dtype=np.float32)
        vn = vn[src_v] if src_v is not None else vn
    vn = unit_placeholder(vn)[0]
    if asset.materials:
        mats, image_data = _materials(asset, out, Path(path).stem, dropped, warnings)
    else:
        mats, image_data = [], {}
    default_mat = None
    face_mat = _face_material(asset)
    if face_mat is not None:                  # ids naming no material: the stand-in
        face_mat = np.where((face_mat >= 0) & (face_mat < len(mats)), face_mat, -1)
    if face_mat is None or (len(face_mat) and face_mat.min() < 0) or not mats:
        default_mat = len(mats)
        mats.append(stand_in_material("meshtool skip" if layout == "split" else "meshtool"))
    js["materials"] = mats
    for what in ("comments", "elements"):
        got = getattr(asset, what)
        if got:
            dropped.append(f"{len(got)} {what} of the input (glTF has no place for them)")
    if layout in ("split", "features"):
        acc = _vertex_accessors(out, asset, chans, src_v, first)
        acc["NORMAL"] = out.accessor(vn, "VEC3", target=ARRAY_BUFFER)
        n_vert = len(vn)
    if layout == "features":
        feature_acc = features.feature_accessors(out, faces_out, normalize, eta, bound, n_vert,
                                                 tier)
        prop_attr = features.declare_metadata(js)
    mats_clone = Materials(js)
    for mesh_name, sel in _groups(asset):
        prims, info = [], []
        mids = np.zeros(len(sel), dtype=np.int64) if face_mat is None else face_mat[sel]
        for k, mid in enumerate(_ordered_unique(mids)):
            fsel = sel[mids == mid]
            material = default_mat if (face_mat is None or mid < 0) else int(mid)
            nz = np.asarray(normalize[fsel], dtype=bool)
            hl = None if highlight is None else np.asarray(highlight[fsel], dtype=bool)
            tr = None if tier is None else np.asarray(tier[fsel])
            rec = primitive_record(k, nz, eta[fsel], hl, layout, tr, tier_names)
            rec["file_faces"] = b64(fsel.astype("<u4"))
            if layout == "split":
                prim = {"attributes": {k2: v for k2, v in acc.items() if k2 != "NORMAL"},
                        "material": material}
                prims.extend(split_primitive(out, mats_clone, prim, faces_out[fsel], nz,
                                             acc["NORMAL"], n_vert, k, tier=tr,
                                             tier_names=tier_names))
            elif layout == "features":
                prim = {"attributes": dict(acc), "indices": out.indices(faces_out[fsel], n_vert),
                        "mode": 4, "material": material}
                prims.append(features_primitive(prim, feature_acc, prop_attr, k, nz,
                                                tier_names))
            else:
                prims.append(_portable(out, asset, chans, faces, fsel, nz, eta, vn,
                                       corner_normals32, material, k, tr, tier_names))
            info.append(rec)
        js["meshes"].append({"name": mesh_name, "primitives": prims, "extras": {"meshtool": {
            "schema": "meshtool/1", "layout": layout, "parameters": params,
            "transform_warning": False, "primitives": info}}})
        js["nodes"].append({"mesh": len(js["meshes"]) - 1, "name": mesh_name})
    js["scenes"][0]["nodes"] = list(range(len(js["nodes"])))
    if layout in ("split", "features"):       # the faces as written, for meshtool verify
        pos = asset.vertices if src_v is None else asset.vertices[src_v]
        checksum = face_geometry_checksum(faces_out, pos, vn)
    elif corner_normals32 is not None:
        checksum = face_geometry_checksum(faces, asset.vertices, None, vn.reshape(-1, 3, 3))
    else:
        checksum = face_geometry_checksum(faces, asset.vertices, vn)
    record = {**(record or {}), "checksum": checksum}
    files, more = write_document(None, out, Path(path), fmt, record, image_data)
    return WriteReport(files=tuple(files), dropped=tuple(dropped),
                       warnings=tuple(warnings + more))


def _ordered_unique(ids):
    _, first = np.unique(ids, return_index=True)
    return ids[np.sort(first)]


def _vertex_accessors(out, asset, chans, src_v, first) -> dict:
    pos = asset.vertices if src_v is None else asset.vertices[src_v]
    acc = {"POSITION": out.accessor(np.asarray(pos, dtype=np.float32), "VEC3",
                                    target=ARRAY_BUFFER, minmax=True)}
    for c in chans:
        v = np.asarray(c.values)
        if c.corner:
            v = v.reshape(-1, v.shape[-1]) if first is None else \
                v.reshape(-1, v.shape[-1])[first]
        elif src_v is not None:
            v = v[src_v]
        acc[c.semantic] = out.accessor(v.reshape(len(v), -1), None, target=ARRAY_BUFFER,
                                       normalized=c.normalized)
    return acc


def _portable(out, asset, chans, faces, fsel, nz, eta, vn_corner_or_vertex, corner_normals32,
              material, k, tier=None, tier_names=()):
    tris = faces[fsel]
    flat = tris.reshape(-1)
    attrs = {"POSITION": out.accessor(np.asarray(asset.vertices[flat], dtype=np.float32),
                                      "VEC3", target=ARRAY_BUFFER, minmax=True)}
    if corner_normals32 is not None:
        nrm = unit_placeholder(np.asarray(corner_normals32[fsel]).reshape(-1, 3))[0]
    else:
        nrm = vn_corner_or_vertex[flat]
    attrs["NORMAL"] = out.accessor(nrm, "VEC3", target=ARRAY_BUFFER)
    for c in chans:
        v = np.asarray(c.values)
        v = v[fsel].reshape(3 * len(fsel), -1) if c.corner else v[flat]
        attrs[c.semantic] = out.accessor(v.reshape(len(v), -1), None, target=ARRAY_BUFFER,
                                         normalized=c.normalized)
    et = np.minimum(np.asarray(eta[fsel], dtype=np.float64), FLT_MAX).astype(np.float32)
    attrs["_ETA"] = out.accessor(np.repeat(et, 3), "SCALAR", target=ARRAY_BUFFER)
    attrs["_NORMALIZE"] = out.accessor(np.repeat(nz.astype(np.float32), 3), "SCALAR",
                                       target=ARRAY_BUFFER)
    mt = {"layout": "portable", "source_primitive": k, "faces": int(len(fsel)),
          "faces_normalize": int(nz.sum())}
    if tier is not None:
        attrs[TIER_ATTRIBUTE] = tier_accessor(out, tier)
        mt["tiers"] = list(tier_names)
    return {"attributes": attrs, "mode": 4, "material": material, "extras": {"meshtool": mt}}
