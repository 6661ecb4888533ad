"""Baked meshes -> OpenUSD (meshtool.usd_export + io.usd_write), read back with usd-core itself.

Each output is opened with ``Usd.Stage.Open`` and the ``UsdGeom`` API (not meshtool's reader)
and compared with the Mesh and BakeResult it came from: the same faces in file order, the
normals the flags were computed from (bit for bit where the node is not rotated), the flags,
one subset per flag, the node transforms; usd-core's validators report no error on every
output of data/default.ply and of every glTF asset of the shared set.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import meshtool
from conftest import shared_mesh_files
from meshtool.errors import BadParameterError
from meshtool.guard import skip_allowed
from meshtool.io.usd_write import write_usd
from meshtool.mesh import Mesh
from meshtool.pipeline import criteria_from_stored
from meshtool.usd_export import stage_input_from_bake, vertex_primvars
from test_io_gltf import Asset
from usd_checks import assert_usd_clean, require_usd

REPO = __import__("pathlib").Path(__file__).resolve().parent.parent
GLTF_INPUTS = [p for p in shared_mesh_files() if p.suffix.lower() in (".gltf", ".glb")]


@pytest.fixture(scope="module")
def pxr():
    return require_usd()


def export(path, tmp_path, name="out.usdc", **bake_kw):
    mesh = meshtool.load(path, **{k: v for k, v in bake_kw.items() if k == "crease_angle_deg"})
    result = meshtool.bake(mesh, **{k: v for k, v in bake_kw.items() if k != "crease_angle_deg"})
    si = stage_input_from_bake(mesh, result)
    report = write_usd(tmp_path / name, si)
    return mesh, result, si, report


def usd_meshes(path, pxr):
    """(stage, [(UsdGeom.Mesh, arrays dict)]) read with usd-core's API only."""
    Usd, UsdGeom = pxr[:2]
    s = Usd.Stage.Open(str(path))
    out = []
    for prim in s.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        m = UsdGeom.Mesh(prim)
        api = UsdGeom.PrimvarsAPI(m)
        d = {"points": np.array(m.GetPointsAttr().Get(), dtype=np.float32),
             "counts": np.array(m.GetFaceVertexCountsAttr().Get()),
             "indices": np.array(m.GetFaceVertexIndicesAttr().Get()),
             "normals": np.array(m.GetNormalsAttr().Get(), dtype=np.float32),
             "interp": m.GetNormalsInterpolation(),
             "world": np.array(UsdGeom.Xformable(m).ComputeLocalToWorldTransform(0)).T,
             "record": dict(prim.GetCustomDataByKey("meshtool"))}
        for k in ("eta", "bound", "normalize", "highlight"):
            pv = api.GetPrimvar("meshtool:" + k)
            d[k] = np.array(pv.Get()) if pv and pv.HasAuthoredValue() else None
            if pv:
                assert pv.GetInterpolation() == "uniform"
        d["subsets"] = {x.GetPrim().GetName(): np.array(x.GetIndicesAttr().Get(), dtype=int)
                        for x in UsdGeom.Subset.GetGeomSubsets(m, "face", "meshtool:normalize")}
        d["valid"] = UsdGeom.Subset.ValidateFamily(m, "face", "meshtool:normalize")
        d["material_faces"] = sorted(
            len(x.GetIndicesAttr().Get())
            for x in UsdGeom.Subset.GetGeomSubsets(m, "face", "materialBind"))
        d["primvars"] = sorted(p.GetPrimvarName() for p in api.GetAuthoredPrimvars())
        out.append((m, d))
    return s, out


def check_flags_hold_for_stored_normals(d, params):
    """The file's promise: eta and bound recomputed from the stored float32 normals are the
    stored values, and every skip face passes the criterion on them."""
    faces = d["indices"].reshape(-1, 3)
    if d["interp"] == "vertex":
        crit = criteria_from_stored(faces, d["normals"], None, criterion=params.criterion)
    else:
        crit = criteria_from_stored(faces, None, d["normals"].reshape(-1, 3, 3),
                                    criterion=params.criterion)
    np.testing.assert_array_equal(crit.eta.astype(np.float32), d["eta"])
    np.testing.assert_array_equal(crit.bound.astype(np.float32), d["bound"])
    skip = d["normalize"] == 0
    assert skip_allowed(crit.get(params.criterion), params.threshold)[skip].all()


def check_subsets(d):
    n = len(d["counts"])
    assert d["valid"] == (True, "")
    np.testing.assert_array_equal(d["subsets"]["normalize"], np.flatnonzero(d["normalize"]))
    np.testing.assert_array_equal(d["subsets"]["skip"], np.flatnonzero(d["normalize"] == 0))
    assert len(d["subsets"]["normalize"]) + len(d["subsets"]["skip"]) == n
    assert (d["record"]["faces"], d["record"]["faces_normalize"]) == (n, int(d["normalize"].sum()))


# ---------------------------------------------------------------------------- one mesh

def test_ply_mesh_is_the_bake(tmp_path, pxr):
    """default.ply: one mesh; positions, faces, normals and flags are the Mesh's and the
    BakeResult's (normals bit for bit, eta/bound as float32). Smooth normals (no crease
    split) are per vertex."""
    mesh, result, si, report = export(REPO / "data" / "default.ply", tmp_path,
                                      crease_angle_deg=None)
    s, [(m, d)] = usd_meshes(report.path, pxr)
    assert str(m.GetPath()) == "/default/mesh"
    np.testing.assert_array_equal(d["points"], mesh.vertices.astype(np.float32))
    assert (d["counts"] == 3).all()
    np.testing.assert_array_equal(d["indices"], mesh.faces.reshape(-1))
    assert d["interp"] == "vertex"
    np.testing.assert_array_equal(d["normals"], result.vertex_normals)
    np.testing.assert_array_equal(d["normalize"], result.normalize.astype(int))
    np.testing.assert_array_equal(d["eta"], result.eta.astype(np.float32))
    np.testing.assert_array_equal(d["bound"], result.bound.astype(np.float32))
    assert d["highlight"] is None
    assert d["subsets"]["normalize"].size == result.stats.faces_normalize > 0
    check_subsets(d)
    check_flags_hold_for_stored_normals(d, result.params)
    rec = dict(s.GetRootLayer().customLayerData["meshtool"])
    assert rec["schema"] == "meshtool/1" and rec["layout"] == "usd"
    assert dict(rec["parameters"])["threshold"] == 0.005
    assert dict(rec["stats"])["faces_normalize"] == result.stats.faces_normalize
    assert dict(rec["input"])["name"] == "default.ply"
    assert_usd_clean(report.path)


def test_crease_split_normals_are_face_varying(tmp_path, pxr):
    mesh, result, si, report = export(REPO / "data" / "default.ply", tmp_path,
                                      crease_angle_deg=10.0)
    assert result.vertex_normals is None
    s, [(m, d)] = usd_meshes(report.path, pxr)
    assert d["interp"] == "faceVarying"
    np.testing.assert_array_equal(d["normals"], result.corner_normals.reshape(-1, 3))
    np.testing.assert_array_equal(d["indices"], mesh.faces.reshape(-1))    # no vertex split
    np.testing.assert_array_equal(d["normalize"], result.normalize.astype(int))
    check_flags_hold_for_stored_normals(d, result.params)
    assert_usd_clean(report.path)


def test_colours_and_texture_coordinates(tmp_path, pxr, shared_meshes):
    """PLY red green blue alpha (uchar) -> displayColor / displayOpacity scaled to [0, 1];
    PLY s t and OBJ texcoord -> st (texCoord2f, not flipped)."""
    Usd, UsdGeom = pxr[:2]
    cases = {"ply/trimesh/cycloidal.ply": ("displayColor", "displayOpacity"),
             "ply/trimesh/suzanne.ply": ("st",), "obj/trimesh/capsule/capsule.obj": ("st",)}
    for rel, names in cases.items():
        mesh, result, si, report = export(shared_meshes / rel, tmp_path,
                                          name=rel.replace("/", "_") + ".usda")
        s, [(m, d)] = usd_meshes(report.path, pxr)
        api = UsdGeom.PrimvarsAPI(m)
        got = {n: np.array(api.GetPrimvar(n).Get()) for n in names}
        va = mesh.vertex_attributes
        if "displayColor" in names:
            rgb = np.stack([va["red"], va["green"], va["blue"]], axis=1) / 255.0
            np.testing.assert_array_equal(got["displayColor"], rgb.astype(np.float32))
            np.testing.assert_array_equal(got["displayOpacity"],
                                          (va["alpha"] / 255.0).astype(np.float32))
            assert str(api.GetPrimvar("displayColor").GetTypeName()) == "color3f[]"
        else:
            uv = np.stack([va["s"], va["t"]], axis=1) if "s" in va else va["texcoord"]
            np.testing.assert_array_equal(got["st"], uv.astype(np.float32))
            assert str(api.GetPrimvar("st").GetTypeName()) == "texCoord2f[]"
        assert api.GetPrimvar(names[0]).GetInterpolation() == "vertex"
        assert_usd_clean(report.path)


def test_other_vertex_arrays_become_primvars():
    rng = np.random.default_rng(1)
    attrs = {"temperature": rng.random(5), "weights": rng.random((5, 6)),
             "label": np.arange(5, dtype=np.int64), "normals": rng.random((5, 3)),
             "bad": np.zeros((4, 2))}
    pvs, notes = vertex_primvars(attrs, 5)
    by_name = {p.name: p for p in pvs}
    assert set(by_name) == {"temperature", "weights", "label", "attr_normals"}
    np.testing.assert_array_equal(by_name["weights"].values, attrs["weights"])
    assert notes == ["vertex attribute bad (shape (4, 2), float64) not written"]
    gl, _ = vertex_primvars({"TEXCOORD_0": np.array([[0.25, 0.0], [1.0, 0.75]]),
                             "TEXCOORD_1": np.zeros((2, 2)), "COLOR_0": np.ones((2, 4)),
                             "COLOR_1": np.ones((2, 3))}, 2, gltf=True)
    by_name = {p.name: p for p in gl}
    np.testing.assert_array_equal(by_name["st"].values, [[0.25, 1.0], [1.0, 0.25]])  # v flipped
    assert set(by_name) == {"st", "st1", "displayColor", "displayOpacity", "color1"}


def test_undefined_normals_get_a_placeholder_and_stay_consistent(tmp_path, pxr):
    """A vertex used only by a degenerate face has no normal (NaN): USD gets (0, 0, 1) there,
    eta/bound are those of the stored normals, and the degenerate face normalizes."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 2, 0], [2, 2, 0], [2, 2, 0]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    vn = np.array([[0, 0, 1]] * 3 + [[np.nan] * 3] * 3)
    mesh = Mesh(vertices=v, faces=f, corner_normals=vn[f], vertex_normals=vn)
    result = meshtool.bake(mesh)
    report = write_usd(tmp_path / "d.usda", stage_input_from_bake(mesh, result))
    s, [(m, d)] = usd_meshes(report.path, pxr)
    np.testing.assert_array_equal(d["normals"][3:], [[0, 0, 1]] * 3)
    assert d["normalize"].tolist() == [0, 1]
    assert d["record"]["normal_placeholders"] == 3
    check_flags_hold_for_stored_normals(d, result.params)


# ---------------------------------------------------------------------------- glTF scenes

def _instance(mesh, node):
    (inst,) = [i for i in mesh.asset.instances if i.node == node]
    return inst


def _source_faces(mesh, node):
    """The canonical (mesh-space) faces of the glTF mesh that ``node`` instances."""
    return np.flatnonzero(mesh.face_source.face_mesh == _instance(mesh, node).mesh)


def _document(path):
    from meshtool.gltf import read_json
    return read_json(path)


@pytest.mark.parametrize("path", GLTF_INPUTS, ids=[p.name for p in GLTF_INPUTS])
def test_gltf_scene_keeps_nodes_faces_normals_and_flags(tmp_path, pxr, path):
    """Every glTF asset of the shared set: one USD mesh per node instance, under the node's
    transform, holding the canonical mesh-space faces of its glTF mesh in file order, with the
    bake's points, normals (bit for bit) and flags (all normalize under a non-similarity
    transform); placed in the world, its faces are the world view's; subsets partition the
    faces; usd-core's validators report no error."""
    from meshtool.asset import world_view
    from meshtool.gltf.nodes import world_matrices
    mesh, result, si, report = export(path, tmp_path)
    world = world_matrices(_document(path), path)
    wv = world_view(mesh.asset, morph=False)
    s, meshes = usd_meshes(report.path, pxr)
    seen = 0
    for m, d in meshes:
        node = d["record"]["source"]["node"]
        k = [i.node for i in mesh.asset.instances].index(node)
        inst = mesh.asset.instances[k]
        sel = _source_faces(mesh, node)
        np.testing.assert_allclose(d["world"], world[node], rtol=0, atol=1e-12)
        faces = d["indices"].reshape(-1, 3)
        corners = mesh.vertices[mesh.faces[sel]]
        np.testing.assert_array_equal(d["points"][faces], corners.astype(np.float32))
        m3 = d["world"][:3, :3]
        pts_world = d["points"].astype(np.float64) @ m3.T + d["world"][:3, 3]
        want = wv.faces[wv.face_instance == k]
        if inst.mirrored:                # the world view swaps corners to keep the winding
            want = want[:, [0, 2, 1]]
        scale = max(1.0, float(np.abs(wv.vertices[want]).max()))
        np.testing.assert_allclose(pts_world[faces], wv.vertices[want], rtol=0,
                                   atol=2e-6 * scale)
        if result.vertex_normals is not None:
            stored = result.vertex_normals[mesh.faces[sel]]
        else:
            stored = result.corner_normals[sel]
        got = d["normals"][faces] if d["interp"] == "vertex" else d["normals"].reshape(-1, 3, 3)
        ok = np.isfinite(stored).all(axis=2)
        np.testing.assert_array_equal(got[ok], stored[ok])
        np.testing.assert_array_equal(d["normalize"], result.normalize[sel].astype(int))
        assert d["record"]["transform_warning"] is (not inst.similarity)
        if not inst.similarity:
            assert d["normalize"].all()
        check_subsets(d)
        check_flags_hold_for_stored_normals(d, result.params)
        seen += len(sel)
    assert seen == wv.n_faces == sum(len(d["counts"]) for _, d in meshes)
    from usd_flags import skip_faces_of_file       # the docs' usd-core snippet
    assert skip_faces_of_file(report.path) == {
        m.GetPath().pathString: np.flatnonzero(d["normalize"] == 0).tolist() for m, d in meshes}
    rec = dict(s.GetRootLayer().customLayerData["meshtool"])
    stats = dict(rec["stats"])
    assert stats["faces"] == mesh.n_faces
    assert stats["faces_normalize"] == int(result.normalize.sum())
    assert_usd_clean(report.path)


def test_gltf_node_hierarchy(tmp_path, pxr, shared_meshes):
    """simple_pole.glb (23 nodes, 11 meshes): every node of the default scene is an Xform at
    its place in the hierarchy, with its own local matrix; a node's mesh is its child."""
    from meshtool.gltf.nodes import local_matrix, world_matrices
    Usd, UsdGeom = pxr[:2]
    path = shared_meshes / "gltf" / "trimesh" / "simple_pole.glb"
    mesh, result, si, report = export(path, tmp_path)
    js = _document(path)
    nodes = js["nodes"]
    world = world_matrices(js, path)
    s = Usd.Stage.Open(str(report.path))
    xforms = [p for p in s.Traverse() if p.IsA(UsdGeom.Xform)]
    assert len(xforms) == len(world) + 1                     # + the default prim
    by_node = {}
    for _, d in usd_meshes(report.path, pxr)[1]:
        by_node[d["record"]["source"]["node"]] = d
    assert len(by_node) == 11
    parents = {c: p for p, nd in enumerate(nodes) for c in (nd.get("children") or [])}
    for prim in s.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        n = dict(prim.GetCustomDataByKey("meshtool"))["source"]["node"]
        parent = UsdGeom.Xformable(prim.GetParent())
        local = np.array(parent.GetLocalTransformation()).T
        np.testing.assert_allclose(local, local_matrix(nodes[n], n, path), atol=1e-12)
        # the Xform above a node's Xform is its glTF parent's
        if n in parents:
            grand = prim.GetParent().GetParent()
            assert grand.GetDisplayName() or grand.GetName()
            np.testing.assert_allclose(
                np.array(UsdGeom.Xformable(grand).ComputeLocalToWorldTransform(0)).T,
                world[parents[n]], atol=1e-12)


def _two_node_asset(tmp_path):
    """One smooth patch (4 triangles, authored normals) under two nodes: rotated 30 degrees
    about z and translated, and mirrored (scale -1 in x)."""
    a = Asset()
    pts = np.array([[0, 0, 0], [1, 0, 0.1], [0, 1, 0.1], [1, 1, 0.3], [2, 0, 0.2]], np.float32)
    nrm = np.array([[0, 0, 1], [-0.1, 0, 1], [0, -0.1, 1], [-0.2, -0.2, 1], [-0.15, 0, 1]],
                   np.float32)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    idx = np.array([0, 1, 2, 1, 3, 2, 1, 4, 3, 0, 4, 1], np.uint16)
    pos = a.add(pts, 5126, "VEC3", min=pts.min(0).tolist(), max=pts.max(0).tolist())
    nr = a.add(nrm, 5126, "VEC3")
    ix = a.add(idx, 5123, "SCALAR")
    a.mesh({"attributes": {"POSITION": pos, "NORMAL": nr}, "indices": ix}, name="patch")
    c, s_ = math.cos(math.pi / 12), math.sin(math.pi / 12)
    a.node(mesh=0, name="turned", rotation=[0, 0, s_, c], translation=[5, 0, 0])
    a.node(mesh=0, name="mirror", scale=[-1, 1, 1])
    return a.write(tmp_path / "two.gltf")


def test_rotated_and_mirrored_nodes(tmp_path, pxr):
    """One glTF mesh under a rotated and a mirrored node: both USD meshes hold its four
    canonical faces in the file's winding, with the file's (mesh-space) normals as the bake
    stored them and the bake's flags, decided once for both instances (rotation and mirror are
    similarities)."""
    path = _two_node_asset(tmp_path)
    mesh, result, si, report = export(path, tmp_path, threshold=0.02)
    s, meshes = usd_meshes(report.path, pxr)
    assert [m.GetPath().pathString for m, _ in meshes] == ["/two/turned/patch",
                                                           "/two/mirror/patch"]
    assert mesh.n_faces == 4
    file_faces = [[0, 1, 2], [1, 3, 2], [1, 4, 3], [0, 4, 1]]
    for m, d in meshes:
        assert d["indices"].reshape(-1, 3).tolist() == file_faces
        check_flags_hold_for_stored_normals(d, result.params)
        np.testing.assert_array_equal(d["normalize"], result.normalize.astype(int))
        np.testing.assert_array_equal(d["normals"], result.vertex_normals)
        np.testing.assert_array_equal(d["eta"], result.eta.astype(np.float32))
    assert 0 < int(result.normalize.sum()) < mesh.n_faces                    # both kinds
    assert_usd_clean(report.path)


def test_a_scene_bake_exports_the_bakes_flags_without_the_scene(tmp_path):
    """The stored normals are the bake's (mesh space): nothing is decided again, so the
    export needs no scene, and every instance carries the bake's flags."""
    from meshtool.scene import Scene
    path = _two_node_asset(tmp_path)
    mesh = meshtool.load(path)
    result = meshtool.bake(mesh, scene=Scene())
    for kw in ({}, {"scene": Scene()}):
        si = stage_input_from_bake(mesh, result, **kw)
        got = np.concatenate([m.face_normalize for m in si.meshes()])
        np.testing.assert_array_equal(got, np.tile(result.normalize, 2))


def test_textures_are_copied_and_resolve(tmp_path, pxr, shared_meshes):
    """SheenChair (external PNGs) and MultiUVTest (an image in the GLB): the base colour
    texture is written next to the output, byte for byte, and referenced relatively; it is
    read with the st set of its texCoord. Lantern's base colour image is missing from the data
    set: the material has no texture and the output says so in ``dropped``."""
    Usd, UsdGeom, UsdShade = pxr[:3]
    chair = shared_meshes / "gltf" / "SheenChair-glTF" / "SheenChair.gltf"
    _, _, _, report = export(chair, tmp_path / "chair")
    s = Usd.Stage.Open(str(report.path))
    files = set()
    for prim in s.Traverse():
        if prim.IsA(UsdShade.Shader) and UsdShade.Shader(prim).GetIdAttr().Get() == "UsdUVTexture":
            asset = UsdShade.Shader(prim).GetInput("file").Get()
            assert asset.path.startswith("./") and asset.resolvedPath
            files.add(asset.path[2:])
    assert files == {"chair_fabric_albedo.png", "chair_label.png", "chair_wood_albedo.png"}
    for name in files:
        assert (tmp_path / "chair" / name).read_bytes() == (chair.parent / name).read_bytes()
    assert_usd_clean(report.path)

    glb = shared_meshes / "gltf" / "MultiUVTest-glTF-Binary" / "MultiUVTest.glb"
    _, _, si, report = export(glb, tmp_path / "uv")
    (tex,) = [m.diffuse_texture for m in si.materials if m.diffuse_texture]
    from pygltflib import GLTF2
    g = GLTF2().load(str(glb))
    image = g.images[g.textures[0].source]
    view = g.bufferViews[image.bufferView]
    blob = g.binary_blob()[view.byteOffset or 0:(view.byteOffset or 0) + view.byteLength]
    assert (report.path.parent / tex.file_name).read_bytes() == blob
    assert_usd_clean(report.path)

    lantern = shared_meshes / "gltf" / "Lantern-glTF-Quantized" / "Lantern.gltf"
    _, _, si, report = export(lantern, tmp_path / "lantern")
    assert not any(m.diffuse_texture for m in si.materials)
    assert any("Lantern_baseColor.png is missing" in d for d in report.dropped)
    assert_usd_clean(report.path)


def test_dropped_lists_what_usd_does_not_hold(tmp_path, shared_meshes):
    fox = shared_meshes / "gltf" / "Fox-glTF-Binary" / "Fox.glb"
    mesh = meshtool.load(fox)
    si = stage_input_from_bake(mesh, meshtool.bake(mesh))
    assert {"3 animations", "1 skins"} <= set(si.dropped)
    # the skin's vertex data is kept (the reader keeps every attribute): plain primvars
    (fox_mesh,) = si.meshes()
    assert {"JOINTS_0", "WEIGHTS_0"} <= {p.name for p in fox_mesh.primvars}
    modes = shared_meshes / "gltf" / "MeshPrimitiveModes-glTF" / "MeshPrimitiveModes.gltf"
    mesh = meshtool.load(modes)
    si = stage_input_from_bake(mesh, meshtool.bake(mesh))
    assert any(d.startswith("skipped non-triangle primitives: 1 LINES") for d in si.dropped)
    unused = int((np.bincount(mesh.faces.ravel(), minlength=mesh.n_vertices) == 0).sum())
    assert (f"{unused} vertices used by no triangle" in si.dropped) is (unused > 0)
