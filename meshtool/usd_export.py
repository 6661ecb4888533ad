"""From a baked :class:`~meshtool.mesh.Mesh` to the USD writer's input (:class:`StageInput`).

``stage_input_from_bake(mesh, result)`` is the only place that knows both today's bake records
and the USD adapter (:mod:`meshtool.io.usd_stage`); the adapter never sees a Mesh. Usage::

    mesh = meshtool.load("chair.gltf")
    result = meshtool.bake(mesh)
    write_usd("chair.usd", stage_input_from_bake(mesh, result))

What it builds (docs/schema.md, "OpenUSD"):

* **PLY, OBJ, STL, OFF** (and any Mesh without a glTF source): the default prim (named after
  the file) holding one mesh ``mesh`` with the file's vertices and faces, the normals the flags
  were computed from (``vertex``; crease-split corner normals ``faceVarying``, no vertex
  split needed), colours, texture coordinates and other vertex arrays as primvars.
* **glTF / GLB**: the default scene's node hierarchy with each node's own transform; a node
  with a mesh gets a child Mesh with the canonical faces of its glTF mesh
  (:mod:`meshtool.asset`: mesh space, which is the node's own space), their points, the
  bake's normals and the bake's flags, in the file's winding. Materials (base colour,
  metallic, roughness, base-colour texture) become UsdPreviewSurface materials bound per
  materialBind GeomSubset.

The normals stored are the normals the flags were computed from (mesh space, float32), so
nothing is decided here: the bake decided each canonical face over every instance, and a mesh
under a transform that is not a rotation times a uniform scale normalizes everywhere
(docs/schema.md, "Transforms"), as in glTF. Only a placeholder for an undefined normal
differs; eta and bound are recomputed from the stored normals there.
"""

from __future__ import annotations

import base64
import os
import re
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from .errors import BadParameterError
from .io.usd_stage import StageInput, UsdMaterial, UsdMesh, UsdPrimvar, UsdTexture, UsdXform
from .gltf.nodes import local_matrix, world_matrices
from .mesh import Mesh
from .bake import BakeResult, criteria_from_stored
from .bake import bake_record as _record

__all__ = ["stage_input_from_bake", "vertex_primvars"]

#: glTF sampler wrap modes -> UsdUVTexture wrapS / wrapT.
_WRAP = {33071: "clamp", 33648: "mirror", 10497: "repeat"}
_IMAGE_EXT = {"image/png": ".png", "image/jpeg": ".jpg", "image/webp": ".webp",
              "image/ktx2": ".ktx2"}
_COLOR_CHANNELS = (("red", "green", "blue", "alpha"), ("r", "g", "b", "a"),
                   ("diffuse_red", "diffuse_green", "diffuse_blue", "diffuse_alpha"))
_UV_CHANNELS = (("s", "t"), ("u", "v"), ("texture_u", "texture_v"),
                ("texture_s", "texture_t"))
_UV_NAMES = ("texcoord", "uv", "texcoord_0", "st")
_COLOR_NAMES = ("color", "colors", "rgba", "rgb", "vertex_colors", "color_0")
_PLACEHOLDER = np.array([0.0, 0.0, 1.0], dtype=np.float32)


def stage_input_from_bake(mesh: Mesh, result: BakeResult, *, source=None,
                          scene=None) -> StageInput:
    """The USD writer's input for a baked mesh (see the module docstring).

    Parameters
    ----------
    mesh : Mesh
        As loaded (``meshtool.load``); a glTF file's node hierarchy comes from its asset
        (``mesh.asset``: the document as read).
    result : BakeResult
        ``meshtool.bake(mesh, ...)``.
    source : path, optional
        The input file recorded (name, size, mtime); default ``mesh.path``.
    scene : Scene, optional
        Accepted for compatibility and not needed: the flags are the bake's (its normals are
        stored as they are, in mesh space).

    Returns
    -------
    StageInput
    """
    src = mesh.path if source is None else source
    record = _record(result, src)
    name = Path(str(mesh.path)).stem if mesh.path else "mesh"
    asset = result.mesh.asset
    if (asset is not None and asset.instances and asset.provenance.document is not None
            and asset.n_faces == result.mesh.n_faces):
        return _from_gltf(result.mesh, result, name, record)
    return _from_mesh(result.mesh, result, name, record)


# ----------------------------------------------------------------------------- flags
def _stored_normals(result: BakeResult, faces_sel=None, vertices_sel=None):
    """(normals (N, 3) float32, per-corner?) of the bake for some faces / vertices."""
    if result.vertex_normals is not None:
        vn = result.vertex_normals if vertices_sel is None else result.vertex_normals[vertices_sel]
        return np.array(vn, dtype=np.float32), False
    cn = result.corner_normals if faces_sel is None else result.corner_normals[faces_sel]
    return np.array(cn, dtype=np.float32).reshape(-1, 3), True


def _flags(result: BakeResult, sel, faces, stored32, per_corner):
    """eta, bound, normalize, highlight of the faces ``sel`` for the normals as stored, and
    how many normals were replaced by a placeholder.

    The stored normals are the bake's, except non-finite ones (a vertex without a defined
    normal), which USD gets as (0, 0, 1) (:func:`_placeholders`, in place): eta and bound are
    then recomputed from the stored normals so that a reader recomputing them agrees; the
    flags stay the bake's (the faces touching such a vertex normalize already).
    """
    n_fixed = _placeholders(stored32)
    highlight = None if result.highlight is None else result.highlight[sel]
    if not n_fixed:
        return result.eta[sel], result.bound[sel], result.normalize[sel].copy(), highlight, 0
    criterion = result.params.criterion
    if per_corner:
        crit = criteria_from_stored(faces, None, stored32.reshape(-1, 3, 3), criterion=criterion)
    else:
        crit = criteria_from_stored(faces, stored32, None, criterion=criterion)
    return crit.eta, crit.bound, result.normalize[sel].copy(), highlight, n_fixed


def _tiers(result: BakeResult, sel) -> dict:
    """The classes of the faces ``sel`` as UsdMesh takes them (none without classes)."""
    if result.tier is None:
        return {}
    return {"face_tier": result.tier[sel], "tier_names": result.tier_methods}


def _placeholders(normals32: np.ndarray) -> int:
    """Replace non-finite normal rows by (0, 0, 1) in place; how many (their faces are
    degenerate, so they normalize anyway; USD readers need finite normals)."""
    bad = ~np.isfinite(normals32).all(axis=1)
    normals32[bad] = _PLACEHOLDER
    return int(bad.sum())


# ----------------------------------------------------------------------------- primvars
def _identifier(name: str) -> str:
    out = re.sub(r"[^A-Za-z0-9_]", "_", str(name)) or "_"
    return "_" + out if out[0].isdigit() else out


def _unit_colors(a: np.ndarray) -> np.ndarray:
    """Colours as floats in [0, 1]: integers divided by their type's maximum."""
    if a.dtype.kind in "iu":
        return a.astype(np.float64) / float(np.iinfo(a.dtype).max)
    if a.dtype.kind == "b":
        return a.astype(np.float64)
    return a.astype(np.float64)


def vertex_primvars(vertex_attributes: dict, n_vertices: int, *, gltf: bool = False,
                    vertices=None) -> tuple[list, list]:
    """A Mesh's ``vertex_attributes`` as USD primvars, and notes on what was left out.

    * colours (PLY ``red green blue [alpha]``, OBJ/OFF ``color``, glTF ``COLOR_0``) ->
      ``displayColor`` (color3f, integers scaled to [0, 1]) and ``displayOpacity`` from
      alpha; further glTF sets ``COLOR_n`` -> ``colorN`` (color3f / color4f);
    * texture coordinates (PLY ``s t`` / ``u v``, OBJ/OFF ``texcoord``, glTF ``TEXCOORD_0``)
      -> ``st`` (texCoord2f; glTF's ``v`` flipped to ``1 - v``: USD's origin is bottom left),
      glTF ``TEXCOORD_n`` -> ``stN``;
    * any other numeric (V,) or (V, k) array -> a primvar of its (identifier) name.

    All ``vertex`` interpolation. ``vertices`` selects rows (a glTF node's vertices).
    """
    attrs = {str(k): np.asarray(v) for k, v in (vertex_attributes or {}).items()}
    if vertices is not None:
        attrs = {k: v[vertices] if v.ndim >= 1 and len(v) == n_vertices else v
                 for k, v in attrs.items()}
        n_vertices = len(vertices)
    out: list = []
    notes: list = []
    used = set()

    def add(name, values, role=None):
        out.append(UsdPrimvar(name, values, "vertex", role))

    lower = {k.lower(): k for k in attrs}
    for chans in _COLOR_CHANNELS:
        if all(c in lower for c in chans[:3]):
            keys = [lower[c] for c in chans if c in lower]
            cols = np.stack([attrs[k] for k in keys], axis=1)
            add("displayColor", _unit_colors(cols[:, :3]), "color")
            if cols.shape[1] == 4:
                add("displayOpacity", _unit_colors(cols[:, 3]))
            used.update(keys)
            break
    for chans in _UV_CHANNELS:
        if "st" not in [p.name for p in out] and all(c in lower for c in chans):
            keys = [lower[c] for c in chans]
            add("st", np.stack([attrs[k] for k in keys], axis=1).astype(np.float64), "texcoord")
            used.update(keys)
    names = {p.name for p in out}
    for key, a in attrs.items():
        if key in used:
            continue
        if a.ndim not in (1, 2) or len(a) != n_vertices or a.dtype.kind not in "biuf":
            notes.append(f"vertex attribute {key} (shape {a.shape}, {a.dtype}) not written")
            continue
        lk = key.lower()
        width = 1 if a.ndim == 1 else a.shape[1]
        m = re.fullmatch(r"(texcoord|color)_(\d+)", lk) if gltf else None
        if m and m.group(1) == "texcoord" and width == 2:
            uv = a.astype(np.float64)
            uv = np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1)      # glTF top-left origin
            name, values, role = ("st" if m.group(2) == "0" else f"st{m.group(2)}"), uv, \
                "texcoord"
        elif m and m.group(1) == "color" and width in (3, 4):
            cols = _unit_colors(a)
            if m.group(2) == "0":
                add("displayColor", cols[:, :3], "color")
                if width == 4:
                    add("displayOpacity", cols[:, 3])
                names.update({"displayColor", "displayOpacity"})
                continue
            name, values, role = f"color{m.group(2)}", cols, "color"
        elif not gltf and lk in _UV_NAMES and width in (2, 3) and "st" not in names:
            name, values, role = "st", a.astype(np.float64), "texcoord"
        elif not gltf and lk in _COLOR_NAMES and width in (3, 4) and "displayColor" not in names:
            cols = _unit_colors(a)
            add("displayColor", cols[:, :3], "color")
            if width == 4:
                add("displayOpacity", cols[:, 3])
            names.update({"displayColor", "displayOpacity"})
            continue
        else:
            name, values, role = _identifier(key), a, None
            if name in ("normals", "st", "displayColor", "displayOpacity") or name in names:
                name = "attr_" + name
        names.add(name)
        out.append(UsdPrimvar(name, values, "vertex", role))
    return out, notes


# ----------------------------------------------------------------------------- meshes
def _from_mesh(mesh: Mesh, result: BakeResult, name: str, record: dict) -> StageInput:
    normals, per_corner = _stored_normals(result)
    faces = mesh.faces
    eta, bound, normalize, highlight, n_fixed = _flags(result, slice(None), faces, normals,
                                                       per_corner)
    primvars, notes = vertex_primvars(mesh.vertex_attributes, mesh.n_vertices)
    usd_mesh = UsdMesh(
        name="mesh", points=mesh.vertices, face_vertex_counts=np.full(len(faces), 3),
        face_vertex_indices=faces.reshape(-1), normals=normals,
        normals_interpolation="faceVarying" if per_corner else "vertex",
        face_eta=eta, face_bound=bound, face_normalize=normalize, face_highlight=highlight,
        **_tiers(result, slice(None)), primvars=tuple(primvars),
        record={"source": {"file": record.get("input", {}).get("name", name)},
                **({"normal_placeholders": n_fixed} if n_fixed else {})})
    return StageInput(name=name, children=(usd_mesh,),
                      record=_stage_record(record),
                      dropped=tuple(notes))


def _stage_record(record: dict) -> dict:
    """The bake record of the stage: the flags written are the bake's, so are its statistics."""
    return {**record, "layout": "usd"}


# ----------------------------------------------------------------------------- glTF
def _from_gltf(mesh: Mesh, result: BakeResult, name: str, record: dict) -> StageInput:
    """The default scene's nodes as Xforms; each mesh instance a UsdMesh of its canonical
    (mesh-space) faces, which are in the node's own space already."""
    asset = mesh.asset
    js = asset.provenance.document.json
    nodes = js.get("nodes") or []
    world = world_matrices(js, mesh.path)
    fs = mesh.face_source
    dropped = _gltf_dropped(js, world, mesh)
    mat_map: dict = {}
    materials: list = []
    order = np.argsort(fs.face_mesh, kind="stable")
    starts = np.searchsorted(fs.face_mesh[order], np.arange(len(js.get("meshes") or []) + 1))
    instance_of = {inst.node: inst for inst in asset.instances}
    built: dict = {}
    for n in world:
        children = []
        inst = instance_of.get(n)
        sel = order[starts[inst.mesh]:starts[inst.mesh + 1]] if inst is not None else ()
        if len(sel):
            children.append(_node_mesh(mesh, result, js, inst, sel, mat_map, materials,
                                       dropped))
        built[n] = children
    n_unused = int(np.count_nonzero(np.bincount(mesh.faces.reshape(-1),
                                                minlength=mesh.n_vertices) == 0))
    if n_unused:
        dropped.append(f"{n_unused} vertices used by no triangle")

    def xform(n):
        node = nodes[n]
        kids = built[n] + [xform(c) for c in (node.get("children") or []) if c in built]
        return UsdXform(name=node.get("name") or f"node{n}",
                        matrix=local_matrix(node, n, mesh.path), children=tuple(kids))

    children_of = {c for n in built for c in (nodes[n].get("children") or [])}
    roots = [xform(n) for n in built if n not in children_of]
    return StageInput(name=name, children=tuple(roots), materials=tuple(materials),
                      record=_stage_record(record),
                      dropped=tuple(dropped))


def _compact(faces: np.ndarray):
    """(vertices used, faces renumbered into them), vertices in their original order."""
    flat = faces.reshape(-1)
    lo, hi = int(flat.min()), int(flat.max())
    mask = np.zeros(hi - lo + 1, dtype=bool)
    mask[flat - lo] = True
    remap = np.cumsum(mask) - 1
    return lo + np.flatnonzero(mask), remap[flat - lo].reshape(faces.shape)


def _node_mesh(mesh, result, js, inst, sel, mat_map, materials, dropped):
    """The UsdMesh of one mesh instance: the canonical faces ``sel`` of its glTF mesh, in mesh
    (= node) space, with the bake's normals and flags (decided per canonical face over every
    instance, all normalizing under a non-similarity transform)."""
    fs = mesh.face_source
    used, faces = _compact(mesh.faces[sel])
    normals, per_corner = _stored_normals(result, sel, used)
    eta, bound, normalize, highlight, n_fixed = _flags(result, sel, faces, normals, per_corner)
    mi = int(inst.mesh)
    gmesh = (js.get("meshes") or [])[mi]
    primvars, notes = vertex_primvars(mesh.vertex_attributes, mesh.n_vertices, gltf=True,
                                      vertices=used)
    dropped.extend(x for x in notes if x not in dropped)
    gltf_mats, which = np.unique(fs.face_material[sel], return_inverse=True)
    usd_mats = np.array([_material(k, js, mat_map, materials, mesh, dropped)
                         for k in gltf_mats])
    double = [bool((js.get("materials") or [])[k].get("doubleSided", False))
              for k in gltf_mats if k >= 0]
    node = (js.get("nodes") or [])[inst.node]
    rec = {"source": {"node": int(inst.node), "node_name": node.get("name") or "", "mesh": mi,
                      "mesh_name": gmesh.get("name") or ""},
           "transform_warning": not inst.similarity}
    if n_fixed:
        rec["normal_placeholders"] = n_fixed
    return UsdMesh(
        name=gmesh.get("name") or "mesh", points=mesh.vertices[used],
        face_vertex_counts=np.full(len(faces), 3), face_vertex_indices=faces.reshape(-1),
        normals=normals, normals_interpolation="faceVarying" if per_corner else "vertex",
        face_eta=eta, face_bound=bound, face_normalize=normalize, face_highlight=highlight,
        **_tiers(result, sel), primvars=tuple(primvars),
        face_material=usd_mats[which.reshape(-1)],
        double_sided=any(double), record=rec)


def _material(k: int, js, mat_map, materials, mesh, dropped) -> int:
    """USD material index of glTF material ``k`` (-1 stays -1), made on first use."""
    k = int(k)
    if k < 0:
        return -1
    if k not in mat_map:
        info = mesh.face_source.materials[k]
        raw = (js.get("materials") or [])[k]
        base = info["base_color"]
        alpha_mode = raw.get("alphaMode", "OPAQUE")
        if alpha_mode == "MASK":
            dropped.append(f"material {info['name'] or k}: alphaMode MASK (written as opaque)")
        materials.append(UsdMaterial(
            name=info["name"] or f"material{k}", diffuse_color=tuple(base[:3]),
            opacity=float(base[3]) if alpha_mode == "BLEND" else 1.0,
            roughness=info["roughness"], metallic=info["metallic"],
            diffuse_texture=_base_texture(raw, base, js, mesh, dropped)))
        mat_map[k] = len(materials) - 1
    return mat_map[k]


def _base_texture(raw_material, base, js, mesh, dropped):
    """The material's baseColorTexture as a UsdTexture (None, with a note, where it cannot be).

    The image is the asset's (:attr:`meshtool.asset.Asset.images`): embedded bytes, or the
    file the reader resolved inside the asset root (a reference outside it never got here).
    """
    ref = (raw_material.get("pbrMetallicRoughness") or {}).get("baseColorTexture")
    if not isinstance(ref, dict):
        return None
    label = raw_material.get("name") or "material"
    coord = int(ref.get("texCoord", 0))
    if f"TEXCOORD_{coord}" not in mesh.vertex_attributes:
        dropped.append(f"material {label}: base colour texture (TEXCOORD_{coord} was not kept)")
        return None
    try:
        tex = js["textures"][ref["index"]]
        image_index = int(tex["source"])
        image = mesh.asset.images[image_index]
    except (KeyError, IndexError, TypeError, ValueError):
        dropped.append(f"material {label}: base colour texture without an image")
        return None
    sampler = (js.get("samplers") or [])[tex["sampler"]] if "sampler" in tex else {}
    kw = {"st": "st" if coord == 0 else f"st{coord}",
          "wrap_s": _WRAP.get(sampler.get("wrapS", 10497), "repeat"),
          "wrap_t": _WRAP.get(sampler.get("wrapT", 10497), "repeat"),
          "scale": (base[0], base[1], base[2], 1.0)}
    ext = _IMAGE_EXT.get(image.mime, ".png")
    generated = f"{Path(mesh.path).stem}_image{image_index}{ext}"
    if image.data is not None:                              # a bufferView or a data URI
        return UsdTexture(file_name=generated, data=bytes(image.data), **kw)
    if image.path is None or not Path(image.path).is_file():
        dropped.append(f"material {label}: base colour image {image.name} is missing")
        return None
    rel = unquote(image.name)
    if ".." in rel.replace("\\", "/").split("/") or os.path.isabs(rel):
        # inside --asset-root but not below the input's folder: written under a plain name
        return UsdTexture(file_name=generated, source=str(image.path), **kw)
    return UsdTexture(file_name=rel, source=str(image.path), **kw)


def _gltf_dropped(doc: dict, world: dict, mesh: Mesh) -> list:
    """What a glTF document holds that the USD stage does not (counted)."""
    out = []
    for key, what in (("animations", "animations"), ("skins", "skins"),
                      ("cameras", "cameras")):
        if doc.get(key):
            out.append(f"{len(doc[key])} {what}")
    if len(doc.get("scenes") or []) > 1:
        out.append(f"{len(doc['scenes']) - 1} scenes other than the default one")
    nodes = doc.get("nodes") or []
    if len(nodes) > len(world):
        out.append(f"{len(nodes) - len(world)} nodes outside the default scene")
    n_targets = sum(1 for m in doc.get("meshes") or [] for p in m.get("primitives") or []
                    if p.get("targets"))
    if n_targets:
        out.append(f"morph targets of {n_targets} primitives (applied at the default weights)")
    kinds = set()
    for m in doc.get("meshes") or []:
        for p in m.get("primitives") or []:
            for a in p.get("attributes") or {}:
                if a not in ("POSITION", "NORMAL") and a not in mesh.vertex_attributes:
                    kinds.add(a)
    if kinds:
        out.append("vertex attributes " + ", ".join(sorted(kinds)))
    for w in mesh.warnings:
        if w.startswith("skipped non-triangle primitives"):
            out.append(w)
    instanced: dict = {}
    for n in world:
        if "mesh" in nodes[n]:
            instanced[nodes[n]["mesh"]] = instanced.get(nodes[n]["mesh"], 0) + 1
    shared = sum(1 for c in instanced.values() if c > 1)
    if shared:
        out.append(f"instancing: {shared} meshes used by several nodes are written once per "
                   "node")
    texture_slots = ("normalTexture", "occlusionTexture", "emissiveTexture")
    for i, m in enumerate(doc.get("materials") or []):
        label = m.get("name") or f"material{i}"
        lost = [s for s in texture_slots if s in m]
        if "metallicRoughnessTexture" in (m.get("pbrMetallicRoughness") or {}):
            lost.append("metallicRoughnessTexture")
        if any(m.get("emissiveFactor", [0, 0, 0])):
            lost.append("emissiveFactor")
        lost += sorted(m.get("extensions") or {})
        if lost:
            out.append(f"material {label}: " + ", ".join(lost))
    used_ext = sorted(set(doc.get("extensionsUsed") or []) - {"KHR_mesh_quantization"})
    if used_ext:
        out.append("extensions " + ", ".join(used_ext))
    n_extras = sum(1 for key in ("nodes", "meshes", "materials") for x in doc.get(key) or []
                   if isinstance(x, dict) and x.get("extras"))
    if n_extras or (doc.get("asset") or {}).get("extras"):
        out.append(f"extras of {n_extras} nodes, meshes and materials"
                   + (" and of the asset" if (doc.get("asset") or {}).get("extras") else ""))
    return out
