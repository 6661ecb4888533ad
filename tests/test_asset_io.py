"""The asset record on hand-made files, one feature each: what the readers keep, what the writers
put back (read with plyfile and pygltflib, not with meshtool), and what they list as dropped.

Files are written by tests/asset_fixtures.py (struct, text, numpy).
"""

from __future__ import annotations

import base64
import json
import struct

import numpy as np
import plyfile
import pytest

import meshtool
from asset_fixtures import (binary_ply_with_lists, meshlab_ply, obj_with_mtl, quantized_gltf)
from meshtool.bake import BakeParameters, bake_file
from meshtool.errors import BadFileError
from meshtool.io import read_asset


def _ply(path):
    return plyfile.PlyData.read(str(path))


def _bake(src, dst, **kw):
    return bake_file(src, dst, params=BakeParameters(), **kw)


# ----------------------------------------------------------------------------- PLY in
@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_meshlab_ply_wedge_texcoords_colours_and_comments_load(tmp_path, binary):
    """The issue's file: an ASCII PLY with a face list of floats (wedge texcoords) failed with
    "bad list length np.float64(0.599829)"."""
    src = tmp_path / "ml.ply"
    want = meshlab_ply(src, binary=binary)
    a = read_asset(src)
    assert a.faces.shape == (3, 3) and a.face_records == 2
    wedge = a.attribute("texcoord", "corner")
    assert wedge.values.shape == (3, 3, 2) and wedge.values.dtype == np.float32
    # every triangle corner carries the wedge value of its polygon corner
    corners = [list(want["polygons"][p]) for p in a.face_polygon]
    for t, poly_corners in enumerate(corners):
        w = want["wedge"][a.face_polygon[t]].reshape(-1, 2)
        for k in range(3):
            j = poly_corners.index(int(a.faces[t, k]))
            np.testing.assert_array_equal(wedge.values[t, k], w[j])
    np.testing.assert_array_equal(a.attribute("red", "face").values, want["color"][:, 0])
    assert a.attribute("quality", "vertex").values.dtype == np.float64
    assert ("comment", "VCGLIB generated") in a.comments
    assert ("obj_info", "made by hand") in a.comments
    assert [im.name for im in a.images] == ["tex.png"] and a.images[0].path.is_file()


@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_meshlab_ply_to_ply_keeps_every_property_bit_exact(tmp_path, binary):
    src = tmp_path / "in" / "ml.ply"
    src.parent.mkdir()
    want = meshlab_ply(src, binary=binary)
    fb = _bake(src, tmp_path / "out" / "ml.ply")
    assert fb.dropped == ()
    out = _ply(tmp_path / "out" / "ml.ply")
    face = out["face"]
    names = [p.name for p in face.properties]
    assert names == ["vertex_indices", "texcoord", "red", "green", "blue", "alpha", "texnumber",
                     "eta", "bound", "normalize", "quality"]
    a = read_asset(src)
    for t in range(3):                      # wedge texcoords, per triangle corner
        np.testing.assert_array_equal(np.asarray(face["texcoord"][t], np.float32),
                                      a.attribute("texcoord", "corner").values[t].reshape(-1))
    for c, name in enumerate(("red", "green", "blue", "alpha")):
        assert face[name].dtype == np.uint8
        np.testing.assert_array_equal(face[name], want["color"][a.face_polygon, c])
    assert face["texnumber"].dtype == np.int32
    v = out["vertex"]
    assert v["quality"].dtype == np.float64
    np.testing.assert_array_equal(v["quality"], want["quality"])
    comments = out.comments
    assert comments[:2] == ["VCGLIB generated", "TextureFile tex.png"]
    assert out.obj_info == ["made by hand"]
    assert (tmp_path / "out" / "tex.png").read_bytes() == (src.parent / "tex.png").read_bytes()
    assert list(fb.files) == [str(tmp_path / "out" / "ml.ply"), str(tmp_path / "out" / "tex.png")]


def test_ply_lists_of_every_kind_and_other_elements_round_trip(tmp_path):
    src = tmp_path / "l.ply"
    want = binary_ply_with_lists(src)
    a = read_asset(src)
    seg = a.attribute("segment_ids", "face")
    assert seg.counts.tolist() == [1, 3] and seg.values.tolist() == [7, 1, 2, 3]
    fb = _bake(src, tmp_path / "o.ply")
    out = _ply(tmp_path / "o.ply")
    face = out["face"]
    assert face["material_index"].dtype == np.int16
    np.testing.assert_array_equal(face["material_index"], want["material_index"])
    assert [list(x) for x in face["segment_ids"]] == want["segment_ids"]
    np.testing.assert_array_equal(face["weight"], want["weight"])
    assert face["vertex_indices"][0].dtype == np.uint32          # the input's index type
    assert [list(x) for x in out["vertex"]["flags"]] == want["flags"]
    edge = out["edge"]
    assert [p.name for p in out.elements] == ["vertex", "face", "edge"]
    assert [tuple(int(x) for x in e) for e in edge.data] == want["edges"]
    assert edge["crease"].dtype == np.uint8 and fb.dropped == ()


def test_ply_errors_name_the_row_and_the_property_without_numpy_reprs(tmp_path):
    src = tmp_path / "bad.ply"
    meshlab_ply(src)
    text = src.read_text().replace("255 0 0 255 0", "255 300 0 255 0")
    src.write_text(text)
    with pytest.raises(BadFileError) as exc:
        read_asset(src)
    msg = str(exc.value)
    assert "row 0 property 'green'" in msg and "300" in msg and "np." not in msg, msg
    text = src.read_text().replace("3 0 1 2 6 ", "3 0 1 2 6.5 ")
    src.write_text(text)
    with pytest.raises(BadFileError) as exc:
        read_asset(src)
    assert "row 0 property 'texcoord': bad list length 6.5" in str(exc.value)
    assert "np." not in str(exc.value)


# ----------------------------------------------------------------------------- OFF in
@pytest.mark.parametrize("text", [
    "OFF 4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n",
    "  OFF8 6 12 # counts glued to the keyword, as trimesh reads it\n",
    "OFF\n# comment\n\n   4 2 0\n  0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0\n1\n2\n3 0 2 3\n",
    "OFF\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0\n1\n2\n3 0.5 0.5 0.5\n3 0 1 3 1 0 0\n",
])
def test_off_is_a_token_stream(tmp_path, text):
    if text.lstrip().startswith("OFF8"):     # the cube: 8 vertices, 6 quads
        v = [f"{x} {y} {z}" for x in (0, 1) for y in (0, 1) for z in (0, 1)]
        quads = ["4 0 1 3 2", "4 4 6 7 5", "4 0 4 5 1", "4 2 3 7 6", "4 0 2 6 4", "4 1 5 7 3"]
        text = text + "\n".join(v + quads) + "\n"
    p = tmp_path / "t.off"
    p.write_text(text)
    a = read_asset(p)
    if "OFF8" in text:
        assert a.faces.shape == (12, 3) and a.n_vertices == 8
        assert ("comment", "counts glued to the keyword, as trimesh reads it") in a.comments
    elif "4 0\n1\n2\n3 0.5" in text:          # a quad spanning lines, with a face colour
        assert a.faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 1, 3]]
        np.testing.assert_array_equal(a.attribute("color", "face").values,
                                      [[0.5, 0.5, 0.5], [1, 0, 0]])
    else:
        assert a.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
        np.testing.assert_array_equal(a.vertices[:2], [[0, 0, 0], [1, 0, 0]])


def test_off_libigl_records_spanning_lines(tmp_path):
    """libigl's tutorial data writes face records over several lines: ``4 887`` / ``46`` /
    ``888`` / ``0``. meshtool said "OFF face 0 declares 4 corners but lists 1 values"."""
    rng = np.random.default_rng(0)
    v = rng.random((900, 3))
    lines = ["OFF", "900 2 0"] + [" ".join(repr(float(x)) for x in r) for r in v]
    lines += ["4 887", "46", "888", "0", "3 1 2 3"]
    p = tmp_path / "igl.off"
    p.write_text("\n".join(lines) + "\n")
    a = read_asset(p)
    assert a.face_records == 2 and a.n_faces == 3
    assert set(a.faces[:2].ravel()) == {887, 46, 888, 0} and a.faces[2].tolist() == [1, 2, 3]
    np.testing.assert_array_equal(a.vertices, v)


# ----------------------------------------------------------------------------- OBJ in / out
def test_obj_materials_groups_and_uvs(tmp_path):
    src = obj_with_mtl(tmp_path / "in")
    a = read_asset(src)
    assert [m.name for m in a.materials] == ["wood", "paint"]
    wood, paint = a.materials
    assert wood.base_color == (0.8, 0.6, 0.4, 1.0)
    assert wood.roughness == pytest.approx((2 / 52) ** 0.25)
    assert a.images[wood.textures["base_color"].image].path == (tmp_path / "in" / "wood.png")
    assert a.attribute("material", "face").values.tolist() == [0, 0, 1]
    g = a.attribute("group", "face")
    assert g.labels == ("top", "side") and g.values.tolist() == [0, 0, 1]
    assert a.attribute("smoothing", "face").values.tolist() == [0, 0, -1]
    assert a.attribute("object", "face").labels == ("thing",)
    assert ("comment", "made by hand") in a.comments


def test_obj_to_ply_keeps_uvs_materials_and_groups(tmp_path):
    src = obj_with_mtl(tmp_path / "in")
    fb = _bake(src, tmp_path / "out" / "model.ply")
    out = _ply(tmp_path / "out" / "model.ply")
    v, face = out["vertex"], out["face"]
    a = read_asset(src)
    np.testing.assert_array_equal(np.c_[v["s"], v["t"]], a.attribute("texcoord").values)
    assert v["x"].dtype == np.float64                 # text positions, as parsed
    np.testing.assert_array_equal(face["material"], [0, 0, 1])
    np.testing.assert_array_equal(face["group"], [0, 0, 1])
    assert {face[n].dtype for n in ("material", "group", "smoothing", "eta")} == \
        {np.dtype("float32")}
    assert "TextureFile wood.png" in out.comments
    rec = meshtool.io.ply_write.read_ply_record(tmp_path / "out" / "model.ply")
    assert [m["name"] for m in rec["materials"]] == ["wood", "paint"]
    assert rec["materials"][0]["texture"] == 0 and rec["labels"]["group"] == ["top", "side"]
    assert (tmp_path / "out" / "wood.png").is_file()
    assert not fb.dropped


def test_obj_to_glb_uvs_materials_textures_and_groups(tmp_path):
    from pygltflib import GLTF2
    src = obj_with_mtl(tmp_path / "in")
    fb = _bake(src, tmp_path / "out" / "model.glb")
    g = GLTF2().load(str(tmp_path / "out" / "model.glb"))
    assert [m.name for m in g.meshes] == ["top", "side"] and len(g.nodes) == 2
    names = [m.name for m in g.materials]
    assert names[:2] == ["wood", "paint"]
    wood = g.materials[0]
    assert wood.pbrMetallicRoughness.baseColorFactor == pytest.approx([0.8, 0.6, 0.4, 1.0])
    tex = wood.pbrMetallicRoughness.baseColorTexture.index
    img = g.images[g.textures[tex].source]
    blob = g.binary_blob()
    view = g.bufferViews[img.bufferView]
    data = blob[view.byteOffset or 0:(view.byteOffset or 0) + view.byteLength]
    assert data == (tmp_path / "in" / "wood.png").read_bytes()       # embedded in the GLB
    a = read_asset(src)
    uv = a.attribute("texcoord").values
    # every corner's TEXCOORD_0 is the OBJ vt with V flipped (glTF's top-left origin)
    for mesh in g.meshes:
        for prim in mesh.primitives:
            t = _indices(g, prim.indices)
            pos = _accessor(g, prim.attributes.POSITION)
            tc = _accessor(g, prim.attributes.TEXCOORD_0)
            for corner in t.reshape(-1):
                k = int(np.flatnonzero((np.abs(a.vertices - pos[corner]) < 1e-7).all(1))[0])
                np.testing.assert_allclose(tc[corner], [uv[k, 0], 1 - uv[k, 1]], atol=1e-7)
    assert fb.dropped == ("1 comments of the input (glTF has no place for them)",)


def _accessor(g, i):
    """A float32 / integer accessor of a pygltflib document, decoded here with numpy."""
    acc = g.accessors[i]
    view = g.bufferViews[acc.bufferView]
    dt = {5126: "<f4", 5125: "<u4", 5123: "<u2", 5121: "<u1", 5122: "<i2", 5120: "<i1"}[
        acc.componentType]
    n = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc.type]
    item = np.dtype(dt).itemsize * n
    stride = view.byteStride or item
    blob = g.binary_blob()
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    rows = [np.frombuffer(blob, dt, n, start + k * stride) for k in range(acc.count)]
    return np.array(rows)


def _indices(g, i):
    return _accessor(g, i).reshape(-1, 3).astype(np.int64)


# ----------------------------------------------------------------------------- glTF in
def test_quantized_uvs_to_ply_are_dequantized_with_the_texture_transform(tmp_path):
    src = tmp_path / "q.glb"
    want = quantized_gltf(src)
    fb = _bake(src, tmp_path / "q.ply")
    out = _ply(tmp_path / "q.ply")
    v = out["vertex"]
    uv = want["uv_raw"] * np.array(want["scale"]) + np.array(want["offset"])
    np.testing.assert_allclose(v["s"], uv[:, 0], atol=1e-7)
    np.testing.assert_allclose(v["t"], 1 - uv[:, 1], atol=1e-7)     # PLY's bottom-left origin
    np.testing.assert_array_equal(np.c_[v["tx"], v["ty"], v["tz"], v["tw"]], want["tangent"])
    assert v["red"].dtype == np.uint8
    np.testing.assert_array_equal(np.c_[v["red"], v["green"], v["blue"], v["alpha"]],
                                  want["color"])
    assert v["JOINTS_0_1"].dtype == np.uint8
    np.testing.assert_array_equal(np.c_[[v[f"WEIGHTS_0_{i}"] for i in range(4)]].T,
                                  want["weights"])
    text = " ".join(fb.dropped)
    assert "skins" in text and "animations" in text, fb.dropped
    assert "TextureFile q_image0.png" not in out.comments      # the image has a file: its name
    assert "TextureFile base.png" in out.comments


def test_quantized_gltf_to_glb_keeps_everything(tmp_path):
    src = tmp_path / "q.glb"
    quantized_gltf(src)
    fb = _bake(src, tmp_path / "o.glb")
    from pygltflib import GLTF2
    a, b = GLTF2().load(str(src)), GLTF2().load(str(tmp_path / "o.glb"))
    assert len(b.skins) == 1 and len(b.animations) == 1 and fb.dropped == ()
    src_attrs = a.meshes[0].primitives[0].attributes
    for prim in b.meshes[0].primitives:
        for name in ("TEXCOORD_0", "TANGENT", "COLOR_0", "JOINTS_0", "WEIGHTS_0"):
            assert getattr(prim.attributes, name) == getattr(src_attrs, name)
    assert b.extensionsRequired == ["KHR_mesh_quantization"]


def test_gltf_instances_expand_in_ply_with_both_counts(tmp_path):
    from asset_fixtures import GltfBuilder
    g = GltfBuilder()
    pos = g.add(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32), 5126, "VEC3",
                min=[0, 0, 0], max=[1, 1, 0])
    g.mesh({"attributes": {"POSITION": pos}})
    g.node(mesh=0)
    g.node(mesh=0, translation=[5, 0, 0])
    src = g.write(tmp_path / "two.gltf")
    fb = _bake(src, tmp_path / "two.ply")
    assert fb.stats["faces"] == 1 and fb.stats["world_faces"] == 2
    out = _ply(tmp_path / "two.ply")
    assert len(out["face"].data) == 2
    np.testing.assert_allclose(sorted(out["vertex"]["x"]), [0, 0, 1, 5, 5, 6])
    rec = meshtool.io.ply_write.read_ply_record(tmp_path / "two.ply")
    assert rec["stats"]["faces"] == 1 and rec["stats"]["world_faces"] == 2
    m = meshtool.load(src)
    assert m.n_faces == 1 and len(m.asset.instances) == 2     # load is mesh space, like bake


# ----------------------------------------------------------------------------- API
def test_save_writes_exactly_the_results_flags_with_a_scene(tmp_path):
    """The issue: save(mesh, bake(mesh, scene=s), "x.glb") of a glTF re-baked from the file
    without the scene (SheenChair: 32,341 faces to normalize in the result, 33,111 in the
    file). A shiny material under a light and a camera makes the scene's flags differ."""
    import trimesh

    from meshtool.gltf import read_document
    from meshtool.scene import Scene
    sphere = trimesh.creation.icosphere(3)
    sphere.visual = trimesh.visual.TextureVisuals(
        material=trimesh.visual.material.PBRMaterial(name="shiny", metallicFactor=0.0,
                                                     roughnessFactor=0.5))
    src = tmp_path / "ball.glb"
    sphere.export(str(src))
    m = meshtool.load(src)
    scene = Scene.from_dict({"lights": [{"type": "directional", "direction": [0, 0, -1]}],
                             "cameras": [{"position": [0, 0, 5], "target": [0, 0, 0]}],
                             "materials": {"shiny": {"kd": 0.5, "ks": 1.0, "shininess": 400}},
                             "budgets": {"diffuse": 0.02, "specular": 1e-4}})
    plain = meshtool.bake(m, threshold=0.02)
    with_scene = meshtool.bake(m, scene=scene)
    assert plain.normalize.sum() != with_scene.normalize.sum(), "the scene must matter here"
    rep = meshtool.save(with_scene, tmp_path / "x.glb")
    doc = read_document(rep.path).json
    prims = doc["meshes"][0]["extras"]["meshtool"]["primitives"]
    assert sum(p["faces_normalize"] for p in prims) == int(with_scene.normalize.sum())
    assert doc["asset"]["extras"]["meshtool"]["parameters"]["scene"] is not None
    got = np.zeros(m.n_faces, dtype=bool)              # face by face, through face_order
    for rec in prims:
        order = np.frombuffer(base64.b64decode(rec["face_order"]), "<u4")
        got[order[:rec["faces_normalize"]]] = True
    np.testing.assert_array_equal(got, with_scene.normalize)


def test_format_that_contradicts_the_extension_is_a_usage_error(tmp_path):
    m = meshtool.load(meshtool_default())
    r = meshtool.bake(m)
    with pytest.raises(meshtool.BadParameterError, match="contradicts the extension"):
        meshtool.save(r, tmp_path / "y.ply", format="glb")
    assert not (tmp_path / "y.ply").exists()
    with pytest.warns(DeprecationWarning, match="save\\(result, path\\)"):
        rep = meshtool.save(m, r, tmp_path / "z.ply")
    assert rep.path.is_file() and rep.files[0][1] == rep.path.stat().st_size


def meshtool_default():
    from pathlib import Path
    return Path(__file__).resolve().parent.parent / "data" / "default.ply"


@pytest.mark.parametrize("layout", ["split", "portable"])
def test_non_finite_positions_do_not_crash_and_json_stays_strict(tmp_path, layout):
    """The issue: --gltf-layout portable on a glTF with infinite positions ended in "internal
    error: ValueError: Out of range float values are not JSON compliant"."""
    from asset_fixtures import GltfBuilder
    g = GltfBuilder()
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.inf, 0, 0], [1, 1, 0]], np.float32)
    g.mesh({"attributes": {"POSITION": g.add(pos, 5126, "VEC3")},
            "indices": g.add(np.array([0, 1, 2, 1, 3, 2, 1, 4, 2], np.uint16), 5123, "SCALAR")})
    g.node(mesh=0)
    src = g.write(tmp_path / "inf.gltf")
    fb = _bake(src, tmp_path / "o.glb", layout=layout)
    data = (tmp_path / "o.glb").read_bytes()
    n = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + n], parse_constant=lambda c: pytest.fail(f"JSON has {c}"))
    assert fb.stats["faces"] == 3 and fb.stats["faces_normalize"] >= 1
    for acc in doc["accessors"]:
        for b in acc.get("min", []) + acc.get("max", []):
            assert np.isfinite(b)


def test_one_extension_policy_for_load_bake_and_the_memory_budget(tmp_path):
    """The issue: a file that requires an extension loaded, while a glb -> glb bake of it
    failed. Now both refuse it with the same message (and the budget does not crash)."""
    from asset_fixtures import GltfBuilder
    from meshtool.errors import UnsupportedFormatError
    from meshtool.resources import declared_counts
    g = GltfBuilder()
    pos = g.add(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32), 5126, "VEC3")
    g.mesh({"attributes": {"POSITION": pos}})
    g.node(mesh=0)
    g.doc["extensionsUsed"] = g.doc["extensionsRequired"] = ["KHR_materials_fancy_new_thing"]
    src = g.write(tmp_path / "x.glb", glb=True)
    with pytest.raises(UnsupportedFormatError) as a:
        meshtool.load(src)
    with pytest.raises(UnsupportedFormatError) as b:
        _bake(src, tmp_path / "o.glb")
    assert str(a.value) == str(b.value) == (f"{src}: the file requires glTF extension "
                                            "KHR_materials_fancy_new_thing, which meshtool "
                                            "cannot decode")
    assert declared_counts(src) is None
    g.doc["extensionsRequired"] = ["KHR_materials_sheen"]          # in the list: both read it
    src = g.write(tmp_path / "y.glb", glb=True)
    assert meshtool.load(src).n_faces == _bake(src, tmp_path / "y2.glb").stats["faces"] == 1


def test_load_info_and_bake_count_the_same_faces(shared_meshes):
    """SimpleMeshes.gltf: one mesh instanced by two nodes. load (and so info) and bake see
    the canonical mesh-space face once; the world view has both instances."""
    from meshtool.asset import world_view
    src = shared_meshes / "gltf" / "SimpleMeshes-glTF" / "SimpleMeshes.gltf"
    m = meshtool.load(src)
    r = meshtool.bake(m)
    assert m.n_faces == r.stats.faces == 1
    assert world_view(m.asset).n_faces == 2
