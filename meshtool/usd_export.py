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
  with a mesh gets a child Mesh with the faces that node instance contributed to the flattened
  Mesh (``face_source``), brought back to the node's space: points by the inverse world
  matrix, normals by ``M3^T`` (the inverse of the normal matrix), corners swapped back under a
  mirroring node. Materials (base colour, metallic, roughness, base-colour texture) become
  UsdPreviewSurface materials bound per materialBind GeomSubset.

The normals stored are the normals the flags hold for: where they differ from the bake's (a
rotated or mirrored node; a placeholder for an undefined normal) eta and bound are recomputed
from the stored float32 normals, and a face that skipped in the bake keeps skipping only where
the stored normals pass the same test (criterion within the threshold; where a highlight is
possible, a bound no larger than the bake's). A mesh under a transform that is not a rotation
times a uniform scale normalizes everywhere (docs/schema.md, "Transforms"), as in glTF.
"""

from __future__ import annotations

import base64
import os
import re
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from .errors import BadParameterError
from .guard import decide_normalize
from .io.usd_stage import StageInput, UsdMaterial, UsdMesh, UsdPrimvar, UsdTexture, UsdXform
from .mesh import FaceSource, Mesh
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
        As loaded (``meshtool.load``); a glTF file's node hierarchy is read again from
        ``mesh.path`` when it still exists.
    result : BakeResult
        ``meshtool.bake(mesh, ...)``.
    source : path, optional
        The input file recorded (name, size, mtime); default ``mesh.path``.
    scene : Scene, optional
        The scene of the bake, when it had one: needed where the stored normals differ from
        the bake's (a rotated glTF node), to decide the flags again for them.

    Returns
    -------
    StageInput
    """
    src = mesh.path if source is None else source
    record = _record(result, src)
    name = Path(str(mesh.path)).stem if mesh.path else "mesh"
    if (mesh.face_source is not None and mesh.format in ("gltf", "glb") and mesh.path
            and os.path.isfile(mesh.path)):
        return _from_gltf(result.mesh, result, name, record, scene)
    return _from_mesh(result.mesh, result, name, record, scene)


# ----------------------------------------------------------------------------- flags
def _stored_normals(result: BakeResult, faces_sel=None, vertices_sel=None):
    """(normals (N, 3) float32, per-corner?) of the bake for some faces / vertices."""
    if result.vertex_normals is not None:
        vn = result.vertex_normals if vertices_sel is None else result.vertex_normals[vertices_sel]
        return np.array(vn, dtype=np.float32), False
    cn = result.corner_normals if faces_sel is None else result.corner_normals[faces_sel]
    return np.array(cn, dtype=np.float32).reshape(-1, 3), True


def _flags(result: BakeResult, sel, faces, stored32, per_corner, changed: bool, guard_mesh,
           scene):
    """eta, bound, normalize, highlight of the faces ``sel`` for the normals as stored.

    ``changed``: the stored normals (``stored32``, per vertex of ``faces`` or per corner, in
    the corner order of ``guard_mesh.faces``) differ from the bake's, so the criteria are
    recomputed from them and the guard decides again with them: the same rule, the same
    materials, and with a scene the highlight test in world space on ``guard_mesh`` (the
    bake's positions and normals).
    """
    if not changed:
        highlight = None if result.highlight is None else result.highlight[sel]
        return result.eta[sel], result.bound[sel], result.normalize[sel].copy(), highlight
    params = result.params
    if params.scene is not None and scene is None:
        raise BadParameterError("the bake used a scene: pass scene= to stage_input_from_bake "
                                "(the flags are decided again for the stored normals)",
                                result.mesh.path)
    if per_corner:
        crit = criteria_from_stored(faces, None, stored32.reshape(-1, 3, 3),
                                    criterion=params.criterion)
    else:
        crit = criteria_from_stored(faces, stored32, None, criterion=params.criterion)
    decision = decide_normalize(crit, criterion=params.criterion, threshold=params.threshold,
                                face_degenerate=guard_mesh.face_degenerate, scene=scene,
                                mesh=guard_mesh, corner_normals=guard_mesh.corner_normals)
    normalize = np.asarray(decision.normalize, dtype=bool)
    highlight = None if decision.highlight is None else np.asarray(decision.highlight, bool)
    return crit.eta, crit.bound, normalize, highlight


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
def _from_mesh(mesh: Mesh, result: BakeResult, name: str, record: dict, scene) -> StageInput:
    normals, per_corner = _stored_normals(result)
    n_fixed = _placeholders(normals)
    faces = mesh.faces
    guard_mesh = mesh
    if n_fixed:
        cn = normals.reshape(-1, 3, 3) if per_corner else normals[faces]
        guard_mesh = mesh.replace(corner_normals=cn.astype(np.float64), vertex_normals=None)
    eta, bound, normalize, highlight = _flags(result, slice(None), faces, normals, per_corner,
                                              n_fixed > 0, guard_mesh, scene)
    primvars, notes = vertex_primvars(mesh.vertex_attributes, mesh.n_vertices)
    usd_mesh = UsdMesh(
        name="mesh", points=mesh.vertices, face_vertex_counts=np.full(len(faces), 3),
        face_vertex_indices=faces.reshape(-1), normals=normals,
        normals_interpolation="faceVarying" if per_corner else "vertex",
        face_eta=eta, face_bound=bound, face_normalize=normalize, face_highlight=highlight,
        primvars=tuple(primvars),
        record={"source": {"file": record.get("input", {}).get("name", name)},
                **({"normal_placeholders": n_fixed} if n_fixed else {})})
    return StageInput(name=name, children=(usd_mesh,),
                      record=_stage_record(record, mesh, result, normalize),
                      dropped=tuple(notes))


def _stage_record(record: dict, mesh: Mesh, result: BakeResult, written: np.ndarray) -> dict:
    """The bake record with the statistics of the flags as written (``written``: (F,) bool in
    the Mesh's face order), where they differ from the bake's."""
    rec = dict(record)
    stats = dict(rec.get("stats") or {})
    if not np.array_equal(written, result.normalize):
        n = len(written)
        n_norm = int(np.count_nonzero(written))
        areas = mesh.face_areas()
        total = float(areas.sum())
        stats.update(faces=n, faces_normalize=n_norm, faces_skip=n - n_norm,
                     skip_rate=(n - n_norm) / n if n else 0.0,
                     skip_rate_area=float(areas[~written].sum()) / total if total > 0 else 0.0)
    rec["stats"] = stats
    rec["layout"] = "usd"
    return rec


# ----------------------------------------------------------------------------- glTF
def _from_gltf(mesh: Mesh, result: BakeResult, name: str, record: dict, scene) -> StageInput:
    from .io.gltf_read import _local_matrix, node_world_matrices, open_gltf
    gltf = open_gltf(mesh.path)      # the glTF layer decodes the nodes (no second decoder)
    doc = gltf._meshtool_json
    world = node_world_matrices(gltf)
    fs = mesh.face_source
    dropped = _gltf_dropped(doc, world, mesh)
    mat_map: dict = {}
    materials: list = []
    # the faces of each node instance (read_gltf emits them node by node)
    order = np.argsort(fs.face_node, kind="stable")
    starts = np.searchsorted(fs.face_node[order], np.arange(len(gltf.nodes) + 1))
    built: dict = {}
    written = result.normalize.copy()
    for n, w in world.items():
        node = gltf.nodes[n]
        sel = order[starts[n]:starts[n + 1]]
        children = []
        if node.mesh is not None and len(sel):
            usd_mesh = _node_mesh(mesh, result, gltf, doc, n, w, sel, mat_map, materials,
                                  dropped, scene)
            written[sel] = usd_mesh.face_normalize
            children.append(usd_mesh)
        built[n] = (node, children)
    n_unused = int(np.count_nonzero(np.bincount(mesh.faces.reshape(-1),
                                                minlength=mesh.n_vertices) == 0))
    if n_unused:
        dropped.append(f"{n_unused} vertices used by no triangle")

    def xform(n):
        node, children = built[n]
        kids = children + [xform(c) for c in (node.children or []) if c in built]
        return UsdXform(name=node.name or f"node{n}", matrix=_local_matrix(node, n, mesh.path),
                        children=tuple(kids))

    children_of = {c for n in built for c in (gltf.nodes[n].children or [])}
    roots = [xform(n) for n in built if n not in children_of]
    return StageInput(name=name, children=tuple(roots), materials=tuple(materials),
                      record=_stage_record(record, mesh, result, written),
                      dropped=tuple(dropped))


def _compact(faces: np.ndarray):
    """(vertices used, faces renumbered into them), vertices in their original order."""
    flat = faces.reshape(-1)
    lo, hi = int(flat.min()), int(flat.max())
    mask = np.zeros(hi - lo + 1, dtype=bool)
    mask[flat - lo] = True
    remap = np.cumsum(mask) - 1
    return lo + np.flatnonzero(mask), remap[flat - lo].reshape(faces.shape)


def _node_source(fs: FaceSource, sel) -> FaceSource:
    return FaceSource(face_node=fs.face_node[sel], face_mesh=fs.face_mesh[sel],
                      face_primitive=fs.face_primitive[sel], face_local=fs.face_local[sel],
                      face_material=fs.face_material[sel], node_similarity=fs.node_similarity,
                      materials=fs.materials, mesh_names=fs.mesh_names)


def _node_mesh(mesh, result, gltf, doc, n, world, sel, mat_map, materials, dropped, scene):
    """The UsdMesh of glTF node ``n``: its faces ``sel`` of the flattened mesh, in node space."""
    fs = mesh.face_source
    similar = bool(fs.node_similarity.get(n, False))
    used, faces = _compact(mesh.faces[sel])          # world winding (mirrors swapped)
    m3 = world[:3, :3]
    det = float(np.linalg.det(m3))
    if not (np.isfinite(det) and det != 0):
        dropped.append(f"node {gltf.nodes[n].name or n}: a singular transform; its points are "
                       "a least-squares inverse of the flattened ones")
    points = (mesh.vertices[used] - world[:3, 3]) @ np.linalg.pinv(m3).T
    normals_world, per_corner = _stored_normals(result, sel, used)
    normals = normals_world
    changed = not (np.count_nonzero(m3 - np.diag(np.diag(m3))) == 0 and
                   np.all(np.diag(m3) == m3[0, 0]) and m3[0, 0] > 0)   # not a pure scale
    if changed:                            # n_local ~ M3^T n_world, unit, float32
        with np.errstate(invalid="ignore", divide="ignore"):
            nl = normals_world.astype(np.float64) @ m3
            nl /= np.linalg.norm(nl, axis=1, keepdims=True)
        normals = nl.astype(np.float32)
    else:
        normals = normals_world.copy()
    n_fixed = _placeholders(normals)
    guard_mesh = None
    if changed or n_fixed:
        wn = (normals_world.reshape(-1, 3, 3) if per_corner else normals_world[faces])
        guard_mesh = Mesh(vertices=mesh.vertices[used], faces=faces,
                          corner_normals=wn.astype(np.float64),
                          face_degenerate=mesh.face_degenerate[sel],
                          face_source=_node_source(fs, sel), path=mesh.path, format=mesh.format)
    eta, bound, normalize, highlight = _flags(result, sel, faces, normals, per_corner,
                                              guard_mesh is not None, guard_mesh, scene)
    if not similar:                        # docs/schema.md "Transforms": all faces normalize
        normalize[:] = True
    if det < 0:                            # the reader swapped corners 1 and 2: swap back
        faces = faces[:, [0, 2, 1]]
        if per_corner:
            normals = normals.reshape(-1, 3, 3)[:, [0, 2, 1]].reshape(-1, 3)
    mi = int(fs.face_mesh[sel[0]])
    gmesh = gltf.meshes[mi]
    primvars, notes = vertex_primvars(mesh.vertex_attributes, mesh.n_vertices, gltf=True,
                                      vertices=used)
    dropped.extend(x for x in notes if x not in dropped)
    gltf_mats, which = np.unique(fs.face_material[sel], return_inverse=True)
    usd_mats = np.array([_material(k, gltf, doc, mat_map, materials, mesh, dropped)
                         for k in gltf_mats])
    double = [bool((doc.get("materials") or [])[k].get("doubleSided", False))
              for k in gltf_mats if k >= 0]
    rec = {"source": {"node": int(n), "node_name": gltf.nodes[n].name or "", "mesh": mi,
                      "mesh_name": gmesh.name or ""},
           "transform_warning": not similar}
    if n_fixed:
        rec["normal_placeholders"] = n_fixed
    return UsdMesh(
        name=gmesh.name or "mesh", points=points, face_vertex_counts=np.full(len(faces), 3),
        face_vertex_indices=faces.reshape(-1), normals=normals,
        normals_interpolation="faceVarying" if per_corner else "vertex",
        face_eta=eta, face_bound=bound, face_normalize=normalize, face_highlight=highlight,
        primvars=tuple(primvars), face_material=usd_mats[which.reshape(-1)],
        double_sided=any(double), record=rec)


def _material(k: int, gltf, doc, mat_map, materials, mesh, dropped) -> int:
    """USD material index of glTF material ``k`` (-1 stays -1), made on first use."""
    k = int(k)
    if k < 0:
        return -1
    if k not in mat_map:
        info = mesh.face_source.materials[k]
        raw = (doc.get("materials") or [])[k]
        base = info["base_color"]
        alpha_mode = raw.get("alphaMode", "OPAQUE")
        if alpha_mode == "MASK":
            dropped.append(f"material {info['name'] or k}: alphaMode MASK (written as opaque)")
        materials.append(UsdMaterial(
            name=info["name"] or f"material{k}", diffuse_color=tuple(base[:3]),
            opacity=float(base[3]) if alpha_mode == "BLEND" else 1.0,
            roughness=info["roughness"], metallic=info["metallic"],
            diffuse_texture=_base_texture(raw, base, gltf, doc, mesh, dropped)))
        mat_map[k] = len(materials) - 1
    return mat_map[k]


def _base_texture(raw_material, base, gltf, doc, mesh, dropped):
    """The material's baseColorTexture as a UsdTexture (None, with a note, where it cannot be)."""
    ref = (raw_material.get("pbrMetallicRoughness") or {}).get("baseColorTexture")
    if not isinstance(ref, dict):
        return None
    label = raw_material.get("name") or "material"
    coord = int(ref.get("texCoord", 0))
    if f"TEXCOORD_{coord}" not in mesh.vertex_attributes:
        dropped.append(f"material {label}: base colour texture (TEXCOORD_{coord} was not kept)")
        return None
    if "KHR_texture_transform" in (ref.get("extensions") or {}):
        dropped.append(f"material {label}: KHR_texture_transform of the base colour texture")
    try:
        tex = doc["textures"][ref["index"]]
        image_index = tex["source"]
        image = doc["images"][image_index]
    except (KeyError, IndexError, TypeError):
        dropped.append(f"material {label}: base colour texture without an image")
        return None
    sampler = (doc.get("samplers") or [])[tex["sampler"]] if "sampler" in tex else {}
    kw = {"st": "st" if coord == 0 else f"st{coord}",
          "wrap_s": _WRAP.get(sampler.get("wrapS", 10497), "repeat"),
          "wrap_t": _WRAP.get(sampler.get("wrapT", 10497), "repeat"),
          "scale": (base[0], base[1], base[2], 1.0)}
    stem = Path(mesh.path).stem
    uri = image.get("uri")
    if uri is None:                                         # embedded in a bufferView
        from .io.gltf_read import buffer_bytes
        try:
            view = doc["bufferViews"][image["bufferView"]]
            data = buffer_bytes(gltf, view["buffer"])
            off = view.get("byteOffset", 0)
            blob = data[off:off + view["byteLength"]]
        except (KeyError, IndexError, TypeError):
            dropped.append(f"material {label}: base colour image {image_index} unreadable")
            return None
        ext = _IMAGE_EXT.get(image.get("mimeType"), ".png")
        return UsdTexture(file_name=f"{stem}_image{image_index}{ext}", data=bytes(blob), **kw)
    if uri.startswith("data:"):
        head, _, payload = uri.partition(",")
        ext = _IMAGE_EXT.get(head[5:].split(";")[0], ".png")
        return UsdTexture(file_name=f"{stem}_image{image_index}{ext}",
                          data=base64.b64decode(payload), **kw)
    rel = unquote(uri)
    folder = os.path.realpath(os.path.dirname(mesh.path))
    full = os.path.realpath(os.path.join(folder, rel))
    if os.path.commonpath([folder, full]) != folder or ".." in rel.replace("\\", "/").split("/"):
        dropped.append(f"material {label}: base colour image {uri} outside the input's folder")
        return None
    if not os.path.isfile(full):
        dropped.append(f"material {label}: base colour image {uri} is missing")
        return None
    return UsdTexture(file_name=rel, source=full, **kw)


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
