"""glTF in, glTF out: the input document edited to carry the flags it is given (schema
"meshtool/1", docs/schema.md). No flag is decided here.

Works on the file's JSON as a plain dict (:mod:`meshtool.gltf`), so that everything this
module does not touch is written back exactly: materials, textures, images, samplers, nodes,
skins, animations, morph targets, extensions and extras.

Layouts
-------
``split`` (default)
    Each canonical triangle primitive becomes two primitives that share the original vertex
    attribute accessors: faces with normalize = 1 first (material: a clone of the primitive's
    material), then the faces that may skip. ``extras.meshtool`` on each primitive, per-face
    eta and source face order in the mesh's ``extras.meshtool``. NORMAL is float32 unit
    vectors (the original accessor when it already holds exactly those values, else a new
    accessor). With crease-split normals (one normal per corner) the primitive's vertices are
    split where its corner normals differ: new accessors for that primitive only.
``portable``
    Each canonical triangle primitive is unwelded (3 vertices per face, every attribute and
    morph target gathered) and gets float vertex attributes ``_ETA`` and ``_NORMALIZE``.
``features``
    Each canonical triangle primitive stays one primitive; its vertices are split only where
    the flags (and crease-split normals) of the faces that use them differ, every attribute
    and morph target gathered; the flag is an EXT_mesh_features feature ID, ``_ETA`` and
    ``_BOUND`` EXT_structural_metadata property attributes (:mod:`meshtool.gltf.features`).
"""

from __future__ import annotations

import base64
import copy
import hashlib
import json
import posixpath
import re
from pathlib import Path
from urllib.parse import quote, unquote

import numpy as np

from ..asset import Asset
from ..gltf.accessors import (ARRAY_BUFFER, FLT_MAX, BufferBuilder, read_accessor)
from ..gltf import features
from ..gltf.container import glb_bytes
from ..gltf.document import MIME_TYPES, Document, image_bytes
from ..gltf.materials import clone_material
from .asset_ply import WriteReport
from .atomic import atomic_path, atomic_write_bytes
from .checksum import parts_checksum
from .companions import companion_name, write_companions
from ..kernels.tiers import TIER_PROPERTY
from .vertex_split import split_by_corners, split_corners, unit_placeholder

__all__ = ["write_baked", "ply_dropped", "Materials", "split_primitive", "split_groups",
           "write_document",
           "b64", "primitive_record", "features_primitive", "tier_accessor", "TIER_ATTRIBUTE"]


def b64(arr) -> str:
    """Base64 of an array's little-endian bytes (mesh extras)."""
    return base64.b64encode(np.ascontiguousarray(arr).tobytes()).decode("ascii")


class Materials:
    """Clones of materials for the normalize group (one per source material, made on demand;
    with classes one per source material and class)."""

    def __init__(self, doc: dict):
        self.doc = doc
        self.clones: dict = {}

    def clone(self, index, tier: str | None = None) -> int:
        if (index, tier) not in self.clones:
            mats = self.doc.setdefault("materials", [])
            mats.append(clone_material(mats, index, tier))
            self.clones[(index, tier)] = len(mats) - 1
        return self.clones[(index, tier)]


def split_groups(normalize, tier=None, tier_names=()) -> list:
    """The split layout's groups of one primitive's faces, in file order:
    ``[(normalize, tier name or None, (F,) bool selection), ...]``, empty groups left out.

    Without classes: the normalize faces, then the skip faces. With classes (``tier``
    indexing ``tier_names``): one group per class in use, the costliest first (``exact``
    ... ``none``), so that ``none,exact`` orders the faces as the binary split does.
    """
    normalize = np.asarray(normalize, dtype=bool)
    if tier is None:
        groups = [(True, None, normalize), (False, None, ~normalize)]
    else:
        t = np.asarray(tier)
        groups = [(name != "none", name, t == k) for k, name in reversed(list(
            enumerate(tier_names)))]
    return [g for g in groups if g[2].any()]


def primitive_record(pi: int, normalize, eta, highlight, layout: str, tier=None,
                     tier_names=()) -> dict:
    """The mesh extras' record of one source primitive: face counts, per-face eta (base64
    float32, source order), and in the split layout ``face_order`` (output face k of the
    groups in file order, :func:`split_groups`, is source face ``face_order[k]``) and the
    highlights in that order. With classes: ``faces_tier`` ({method: faces})."""
    rec = {"source_primitive": pi, "faces": int(len(normalize)),
           "faces_normalize": int(normalize.sum()),
           "faces_skip": int(len(normalize) - normalize.sum()),
           "eta": b64(np.asarray(eta).astype("<f4"))}
    if tier is not None:
        counts = np.bincount(np.asarray(tier, np.int64), minlength=len(tier_names))
        rec["faces_tier"] = {m: int(c) for m, c in zip(tier_names, counts)}
    if highlight is not None:
        rec["faces_highlight"] = int(highlight.sum())
    if layout == "split":
        order = np.concatenate([np.flatnonzero(sel) for _, _, sel in
                                split_groups(normalize, tier, tier_names)] or
                               [np.zeros(0, np.int64)])
        rec["face_order"] = b64(order.astype("<u4"))
        if highlight is not None:
            rec["highlight"] = b64(highlight[order].astype("<u1"))
    elif highlight is not None:
        rec["highlight"] = b64(highlight.astype("<u1"))
    return rec


def _with_meshtool_extras(prim: dict, payload: dict) -> dict:
    ex = prim.get("extras") if isinstance(prim.get("extras"), dict) else {}
    prim["extras"] = {**ex, "meshtool": payload}
    return prim


def split_primitive(out: BufferBuilder, mats: Materials, prim: dict, tris, normalize,
                    normal_acc, n_vertices: int, pi: int, index_cache=None, key=None,
                    tier=None, tier_names=()) -> list:
    """The groups of one primitive (:func:`split_groups`: normalize then skip, or one per
    class), sharing its accessors. Each is marked ``extras.meshtool`` with ``normalize``,
    ``source_primitive``, ``faces`` and, with classes, ``tier`` (the method name); a
    normalize group gets the material clone (per class with classes)."""
    result = []
    for flag, name, mask in split_groups(normalize, tier, tier_names):
        sel = tris[mask]
        p = copy.deepcopy(prim)
        p["attributes"]["NORMAL"] = normal_acc
        ck = (key, flag, name)
        if index_cache is not None and ck in index_cache:
            p["indices"] = index_cache[ck]
        else:
            p["indices"] = out.indices(sel, n_vertices)
            if index_cache is not None:
                index_cache[ck] = p["indices"]
        p["mode"] = 4
        if flag:
            p["material"] = mats.clone(prim.get("material"), name)
            var = (p.get("extensions") or {}).get("KHR_materials_variants")
            if isinstance(var, dict):
                for mp in var.get("mappings", []):
                    if "material" in mp:
                        mp["material"] = mats.clone(mp["material"], name)
        payload = {"normalize": flag, "source_primitive": pi, "faces": int(len(sel))}
        if name is not None:
            payload[TIER_PROPERTY] = name
        result.append(_with_meshtool_extras(p, payload))
    return result


class _Out(BufferBuilder):
    """The output document: a copy of the input's JSON, every input buffer merged into
    buffer 0 (bufferViews keep their indices), new data appended."""

    def __init__(self, doc: Document):
        js = copy.deepcopy(doc.json)
        super().__init__(js)
        bases = [self.append(b if b is not None else b"") for b in doc.buffers]
        for bv in js.get("bufferViews", []):
            if not isinstance(bv, dict):
                continue
            bv["byteOffset"] = bv.get("byteOffset", 0) + bases[bv.get("buffer", 0)]
            bv["buffer"] = 0
            if bv["byteOffset"] == 0:
                del bv["byteOffset"]


def _gather(doc: Document, out: _Out, acc_index: int, rows, minmax: bool) -> int:
    a = doc.json["accessors"][acc_index]
    vals = read_accessor(doc, acc_index, raw=True)[rows]
    return out.accessor(vals, a["type"], target=ARRAY_BUFFER,
                        normalized=bool(a.get("normalized")), minmax=minmax)


def _normal_accessor(doc: Document, out: _Out, nrm_acc, vn32) -> int:
    """Index of a float32 NORMAL accessor holding exactly ``vn32`` (the original if it does)."""
    if nrm_acc is not None:
        a = doc.json["accessors"][nrm_acc]
        if a.get("componentType") == 5126 and not a.get("sparse") and not a.get("normalized"):
            orig = read_accessor(doc, nrm_acc, raw=True)
            if orig.shape == vn32.shape and np.array_equal(orig.view(np.uint32),
                                                           vn32.view(np.uint32)):
                return nrm_acc
    return out.accessor(vn32, "VEC3", target=ARRAY_BUFFER)


def write_baked(path, asset: Asset, *, fmt: str, layout: str, params: dict, normalize, eta,
                highlight, vertex_normals32, corner_normals32, bound=None,
                meshes_transform_warning=(), record: dict | None = None, tier=None,
                tier_names=()) -> WriteReport:
    """Write a glTF asset's document with the given flags (and classes) per canonical face.

    Parameters
    ----------
    path : path
    asset : Asset
        From :func:`meshtool.io.gltf_read.read_gltf` (``provenance.document`` is edited).
    fmt : {"glb", "gltf"}
    layout : {"split", "portable", "features"}
    params : dict
        The bake parameters (mesh extras).
    normalize : (F,) bool
    eta : (F,) float
    highlight : (F,) bool or None
    vertex_normals32 : (V, 3) float32 or None
    corner_normals32 : (F, 3, 3) float32 or None
        The normals the flags hold for (one of the two).
    bound : (F,) float or None
        The bound per face (the features layout's ``_BOUND``).
    meshes_transform_warning : tuple of int
        Meshes whose flags are all 1 because of a transform (recorded in their extras).
    record : dict, optional
        The bake record (``asset.extras.meshtool``); written with ``checksum``, the
        :func:`~meshtool.io.checksum.parts_checksum` of every baked triangle primitive once
        (positions as stored, NORMAL as written), for ``meshtool verify``.
    tier : (F,) int or None
        The class of each face, an index into ``tier_names`` (a bake with ``tiers``): split
        primitives per class, the class as a feature ID (features) or ``_TIER`` (portable).
    tier_names : tuple of str

    Returns
    -------
    WriteReport
    """
    doc: Document = asset.provenance.document
    out = _Out(doc)
    mats = Materials(out.doc)
    warnings: list = []
    by_mesh: dict = {}
    for cp in asset.primitives:
        by_mesh.setdefault(cp.mesh, {})[cp.primitive] = cp
    normal_of: dict = {}
    index_cache: dict = {}
    prop_attr = features.declare_metadata(out.doc) if layout == "features" else None
    if layout == "features" and prop_attr is None:
        warnings.append("_ETA and _BOUND are not declared as EXT_structural_metadata property "
                        "attributes: the input's metadata schema is external (schemaUri)")
    checksum_parts: list = []          # (faces, positions, vertex normals, corner normals)
    for mi, mesh in enumerate(out.doc.get("meshes") or []):
        canon = by_mesh.get(mi)
        if not canon:
            continue                    # not instanced by the default scene: kept as is
        src_prims = doc.json["meshes"][mi].get("primitives") or []
        new_prims, info = [], []
        for pi, prim in enumerate(src_prims):
            cp = canon.get(pi)
            if cp is None:
                new_prims.append(copy.deepcopy(prim))
                info.append({"source_primitive": pi, "faces": 0,
                             "note": "not triangles; kept as is"})
                continue
            s, e = cp.face_start, cp.face_start + cp.face_count
            t = asset.faces[s:e] - cp.vertex_start
            nz = np.asarray(normalize[s:e], dtype=bool)
            hl = None if highlight is None else np.asarray(highlight[s:e], dtype=bool)
            tr = None if tier is None else np.asarray(tier[s:e])
            rec = primitive_record(pi, nz, eta[s:e], hl, layout, tr, tier_names)
            pos = asset.vertices[cp.vertex_start:cp.vertex_start + cp.vertex_count]
            if layout == "split":
                if vertex_normals32 is not None:
                    vs, vc = cp.vertex_start, cp.vertex_count
                    if vs not in normal_of:
                        vn, n_bad = unit_placeholder(vertex_normals32[vs:vs + vc])
                        if n_bad:
                            warnings.append(f"{n_bad} vertices without a defined normal are "
                                            "written with NORMAL (0, 0, 1) (glTF requires "
                                            "unit normals; their faces normalize)")
                        normal_of[vs] = (_normal_accessor(doc, out, prim["attributes"]
                                                          .get("NORMAL"), vn), vn)
                    checksum_parts.append((t, pos, normal_of[vs][1], None))
                    ikey = (vs, prim.get("indices"), prim.get("mode", 4), nz.tobytes(),
                            None if tr is None else tr.tobytes())
                    new_prims.extend(split_primitive(out, mats, prim, t, nz, normal_of[vs][0],
                                                     cp.vertex_count, pi, index_cache, ikey,
                                                     tr, tier_names))
                else:
                    new_prims.extend(_split_creased(doc, out, mats, prim, t, nz,
                                                    corner_normals32[s:e], pi, warnings,
                                                    checksum_parts, pos, tr, tier_names))
            elif layout == "features":
                vs, vc = cp.vertex_start, cp.vertex_count
                vn = None if vertex_normals32 is None else vertex_normals32[vs:vs + vc]
                cn = None if corner_normals32 is None else corner_normals32[s:e]
                new_prims.append(_features_edit(doc, out, prim, t, nz, eta[s:e], bound[s:e],
                                                vn, cn, pi, prop_attr, warnings,
                                                checksum_parts, pos, tr, tier_names))
            else:
                corners = corner_normals32[s:e] if corner_normals32 is not None else \
                    vertex_normals32[cp.vertex_start:cp.vertex_start + cp.vertex_count][t]
                new_prims.append(_portable_primitive(doc, out, prim, t, nz, eta[s:e],
                                                     corners, pi, warnings, tr, tier_names))
                checksum_parts.append((t, pos, None, unit_placeholder(
                    np.asarray(corners).reshape(-1, 3))[0].reshape(-1, 3, 3)))
            info.append(rec)
        mesh["primitives"] = new_prims
        ex = mesh.get("extras") if isinstance(mesh.get("extras"), dict) else {}
        mesh["extras"] = {**ex, "meshtool": {
            "schema": "meshtool/1", "layout": layout, "parameters": params,
            "transform_warning": mi in set(meshes_transform_warning), "primitives": info}}
    record = {**(record or {}), "checksum": parts_checksum(checksum_parts)}
    files, more = write_document(doc, out, Path(path), fmt, record)
    return WriteReport(files=tuple(files), warnings=tuple(warnings + more))


def _split_creased(doc, out, mats, prim, t, nz, cn32, pi, warnings, checksum_parts, pos,
                   tier=None, tier_names=()):
    """The split layout with one normal per corner: the primitive's vertices split where its
    corner normals differ, every attribute (and morph target) gathered into new accessors.
    ``(faces, positions, NORMAL)`` as written is appended to ``checksum_parts``."""
    faces, src_v, vn = split_corners(t, cn32)
    vn, n_bad = unit_placeholder(vn)
    checksum_parts.append((faces, pos[src_v], vn, None))
    if n_bad:
        warnings.append(f"{n_bad} corners without a defined normal are written with NORMAL "
                        "(0, 0, 1) (glTF requires unit normals; their faces normalize)")
    p = copy.deepcopy(prim)
    p.pop("indices", None)
    p["attributes"] = {name: _gather(doc, out, acc, src_v, name == "POSITION")
                       for name, acc in prim["attributes"].items() if name != "NORMAL"}
    if "targets" in prim:
        p["targets"] = [{name: _gather(doc, out, acc, src_v, name == "POSITION")
                         for name, acc in tg.items()} for tg in prim["targets"]]
    nacc = out.accessor(vn, "VEC3", target=ARRAY_BUFFER)
    return split_primitive(out, mats, p, faces, nz, nacc, len(src_v), pi, tier=tier,
                           tier_names=tier_names)


def _features_edit(doc, out, prim, t, nz, eta, bound, vn32, cn32, pi, prop_attr, warnings,
                   checksum_parts, pos, tier=None, tier_names=()):
    """The features layout of one primitive: vertices split where the flags (and the corner
    normals, when crease-split) differ; every attribute and morph target gathered.
    ``(faces, positions, NORMAL)`` as written is appended to ``checksum_parts``."""
    arrays = [np.repeat((nz if tier is None else np.asarray(tier, np.int16) + 1)
                        .astype(np.uint8)[:, None], 3, axis=1)]
    if cn32 is not None:
        arrays.append(np.ascontiguousarray(cn32, dtype=np.float32))
    faces, src_v, first = split_by_corners(t, *arrays)
    if cn32 is not None:
        vn = np.ascontiguousarray(cn32, dtype=np.float32).reshape(-1, 3)[first]
    else:
        vn = np.asarray(vn32, dtype=np.float32)[src_v]
    vn, n_bad = unit_placeholder(vn)
    if n_bad:
        warnings.append(f"{n_bad} vertices without a defined normal are written with NORMAL "
                        "(0, 0, 1) (glTF requires unit normals; their faces normalize)")
    checksum_parts.append((faces, pos[src_v], vn, None))
    p = features.strip_features(copy.deepcopy(prim))
    p["attributes"] = {name: _gather(doc, out, acc, src_v, name == "POSITION")
                       for name, acc in p["attributes"].items() if name != "NORMAL"}
    p["attributes"]["NORMAL"] = out.accessor(vn, "VEC3", target=ARRAY_BUFFER)
    if "targets" in prim:
        p["targets"] = [{name: _gather(doc, out, acc, src_v, name == "POSITION")
                         for name, acc in tg.items()} for tg in prim["targets"]]
    p["indices"] = out.indices(faces, len(src_v))
    p["mode"] = 4
    acc = features.feature_accessors(out, faces, nz, eta, bound, len(src_v), tier)
    return features_primitive(p, acc, prop_attr, pi, nz, tier_names)


def _tier_extras(payload: dict, tier_names) -> dict:
    """``extras.meshtool`` of a primitive whose classes are a per-face value: the names."""
    if tier_names:
        payload["tiers"] = list(tier_names)
    return payload


def features_primitive(prim: dict, accessors: dict, prop_attr, pi: int, normalize,
                       tier_names=()) -> dict:
    """A primitive of the features layout: meshtool's feature IDs and property attributes
    (:func:`meshtool.gltf.features.mark_primitive`) and its ``extras.meshtool`` (with
    classes: their method names, ``tiers``)."""
    features.mark_primitive(prim, accessors, prop_attr, len(tier_names))
    return _with_meshtool_extras(prim, _tier_extras(
        {"layout": "features", "source_primitive": pi, "faces": int(len(normalize)),
         "faces_normalize": int(np.sum(normalize))}, tier_names))


def _portable_primitive(doc, out, prim, tris, normalize, eta, corner_normals32, pi, warnings,
                        tier=None, tier_names=()):
    flat = tris.reshape(-1)
    p = copy.deepcopy(prim)
    p.pop("indices", None)
    p["mode"] = 4
    attrs = {name: _gather(doc, out, acc, flat, name == "POSITION")
             for name, acc in prim["attributes"].items() if name != "NORMAL"}
    cn, n_bad = unit_placeholder(np.asarray(corner_normals32).reshape(-1, 3))
    if n_bad:
        warnings.append(f"{n_bad} corners without a defined normal are written with NORMAL "
                        "(0, 0, 1) (glTF requires unit normals; their faces normalize)")
    attrs["NORMAL"] = out.accessor(cn, "VEC3", target=ARRAY_BUFFER)
    et = np.minimum(np.asarray(eta, dtype=np.float64), FLT_MAX).astype(np.float32)
    attrs["_ETA"] = out.accessor(np.repeat(et, 3), "SCALAR", target=ARRAY_BUFFER)
    attrs["_NORMALIZE"] = out.accessor(np.repeat(normalize.astype(np.float32), 3), "SCALAR",
                                       target=ARRAY_BUFFER)
    if tier is not None:
        attrs[TIER_ATTRIBUTE] = tier_accessor(out, tier)
    p["attributes"] = attrs
    if "targets" in prim:
        p["targets"] = [{name: _gather(doc, out, acc, flat, name == "POSITION")
                         for name, acc in tg.items()} for tg in prim["targets"]]
    return _with_meshtool_extras(p, _tier_extras(
        {"layout": "portable", "source_primitive": pi, "faces": int(len(tris)),
         "faces_normalize": int(normalize.sum())}, tier_names))


#: The portable layout's vertex attribute of the class (float, the class index per corner).
TIER_ATTRIBUTE = "_TIER"


def tier_accessor(out: BufferBuilder, tier) -> int:
    """The portable layout's ``_TIER`` accessor: each face's class on its three corners."""
    return out.accessor(np.repeat(np.asarray(tier, dtype=np.float32), 3), "SCALAR",
                        target=ARRAY_BUFFER)


def write_document(doc: Document | None, out: BufferBuilder, dst: Path, fmt: str,
                   record: dict, image_data=None) -> tuple:
    """Write an output document atomically, with its binary buffer and images.

    Images with an external file are embedded (GLB) or copied next to a .gltf under a safe
    name (:func:`~meshtool.io.companions.companion_name`); a missing one keeps its reference
    with a warning. ``image_data`` gives the bytes of images of a built document by index.

    Returns
    -------
    (files, warnings)
        ``files``: (path, size) of everything written, the output first.
    """
    js = out.doc
    asset = js.setdefault("asset", {"version": "2.0"})
    ex = asset.get("extras") if isinstance(asset.get("extras"), dict) else {}
    asset["extras"] = {**ex, "meshtool": record}
    warnings, companions = [], []
    taken: dict = {}
    for i, img in enumerate(js.get("images") or []):
        if not isinstance(img, dict):
            continue
        uri = img.get("uri")
        if isinstance(uri, str) and uri.startswith("data:"):
            continue
        if uri is None and (image_data is None or i not in image_data):
            continue
        if image_data is not None and i in image_data:
            data = image_data[i]
            name = img.get("uri") or img.get("name") or f"image{i}"
        else:
            data = image_bytes(doc, i) if doc is not None else None
            name = uri
        if data is None:
            warnings.append(f"image {i} references missing file {uri}; the output references "
                            "it as well")
            continue
        if fmt == "glb":
            img.pop("uri", None)
            img["bufferView"] = out.view(data)
            ext = "." + str(name).rsplit(".", 1)[-1].lower() if "." in str(name) else ""
            img["mimeType"] = img.get("mimeType") or MIME_TYPES.get(ext, "image/png")
        else:
            safe = companion_name(unquote(str(name)), taken, data)
            # the input's own URI where it already names that file ("./a.png"), else the
            # safe name
            same = isinstance(uri, str) and \
                posixpath.normpath(unquote(uri).replace("\\", "/")) == safe
            img["uri"] = uri if same else quote(safe)
            img.pop("bufferView", None)
            companions.append((safe, data))
    blob = out.blob()
    # EXT_structural_metadata asks for 8-byte aligned GLB chunks (its 64-bit property types)
    align = 8 if features.STRUCTURAL_METADATA in (js.get("extensionsUsed") or []) else 4
    blob += b"\0" * (-len(blob) % align)
    dst.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "glb":
        if blob:
            js["buffers"] = [{"byteLength": len(blob)}]
        else:
            js.pop("buffers", None)
        text = json.dumps(js, separators=(",", ":"), allow_nan=False).encode("utf-8")
        parts = glb_bytes(text, blob, align=align)
        with atomic_path(dst) as tmp:
            with open(tmp, "wb") as fh:
                for part in parts:
                    fh.write(part)
        return [(str(dst), sum(len(p) for p in parts))], warnings
    files = []
    more = write_companions(companions, dst.parent)
    # the buffer's name carries a hash of its content: a run killed between writing the new
    # buffer and the new .gltf leaves the old .gltf with its own, intact buffer
    bin_name = None
    if blob:
        bin_name = f"{dst.stem}.{hashlib.sha1(blob).hexdigest()[:12]}.meshtool.bin"
        if not (dst.parent / bin_name).is_file():
            atomic_write_bytes(dst.parent / bin_name, blob)
        js["buffers"] = [{"byteLength": len(blob), "uri": quote(bin_name)}]
    else:
        js.pop("buffers", None)
    text = json.dumps(js, separators=(",", ":"), allow_nan=False).encode("utf-8")
    atomic_write_bytes(dst, text)
    files.append((str(dst), len(text)))
    if bin_name:
        files.append((str(dst.parent / bin_name), len(blob)))
    files += more
    stale = re.compile(re.escape(dst.stem) + r"\.[0-9a-f]{12}\.meshtool\.bin$")
    for p in dst.parent.iterdir():
        if p.name != bin_name and stale.fullmatch(p.name):
            try:
                p.unlink()
            except OSError:
                pass
    return files, warnings


def ply_dropped(asset: Asset) -> list:
    """What a PLY output of a glTF asset cannot hold, one line each."""
    doc = asset.provenance.document
    if doc is None:
        return []
    js = doc.json
    out = []
    for key, what in (("skins", "skins (skeletons)"), ("animations", "animations"),
                      ("cameras", "cameras")):
        n = len(js.get(key) or [])
        if n:
            out.append(f"glTF {what}: {n} (PLY has none)")
    morph = sum(1 for p in asset.primitives if p.targets)
    if morph:
        out.append(f"morph targets of {morph} primitives (the base pose is written)")
    n_prims = sum(len((m or {}).get("primitives") or []) for m in js.get("meshes") or []
                  if isinstance(m, dict))
    other = n_prims - len(asset.primitives)
    if other:
        out.append(f"{other} glTF primitives that are not triangles of the default scene")
    lights = ((js.get("extensions") or {}).get("KHR_lights_punctual") or {}).get("lights")
    if lights:
        out.append(f"glTF lights (KHR_lights_punctual): {len(lights)}")
    if len(js.get("nodes") or []) > 1 or any(not inst.similarity or
                                             not np.allclose(inst.matrix, np.eye(4))
                                             for inst in asset.instances):
        out.append("the node hierarchy (instances are written expanded to world space)")
    return out
