"""Scene files: parsing TOML / JSON, validation messages, materials per face."""

from __future__ import annotations

import json

import numpy as np
import pytest

from meshtool.errors import BadFileError, BadParameterError, UnsupportedFormatError
from meshtool.mesh import FaceSource, Mesh
from meshtool.scene import (DirectionalLight, Material, PointLight, Scene, face_materials,
                            load_scene, material_from_pbr, uniform_material)

SCENE_TOML = """
version = "meshtool-scene/1"
any_view = false
ambient = 0.05
gltf_materials = "derive"

[[lights]]
type = "directional"
direction = [0, 0, -2]
intensity = 0.8

[[lights]]
type = "point"
name = "lamp"
position = [1, 2, 3]

[[cameras]]
position = [0, 0, 5]
target = [0, 0, 0]
projection = "orthographic"
ortho_height = 2.5

[default_material]
kd = 0.7
ks = 0.3
shininess = 48

[materials.Steel]
ks = 0.9
shininess = 200

[budgets]
diffuse = 0.01
specular = 0.02
absolute_level = 0.001
"""


def _write(tmp_path, text, name="scene.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_toml_parses_every_field(tmp_path):
    s = load_scene(_write(tmp_path, SCENE_TOML))
    assert len(s.lights) == 2
    d, pt = s.lights
    assert isinstance(d, DirectionalLight) and isinstance(pt, PointLight)
    np.testing.assert_array_equal(d.direction, [0, 0, -1])      # made unit
    assert d.intensity == 0.8 and pt.intensity == 1.0
    np.testing.assert_array_equal(pt.position, [1, 2, 3])
    (c,) = s.cameras
    assert c.projection == "orthographic" and c.ortho_height == 2.5
    np.testing.assert_array_equal(c.view_direction, [0, 0, -1])
    assert s.default_material == Material(kd=0.7, ks=0.3, shininess=48.0, name="default")
    assert s.materials == {"Steel": Material(kd=0.8, ks=0.9, shininess=200.0, name="Steel")}
    assert (s.diffuse_budget, s.specular_budget, s.specular_abs_level) == (0.01, 0.02, 0.001)
    assert s.ambient == 0.05 and not s.any_view and not s.view_independent
    assert s.source == str(tmp_path / "scene.toml")


def test_json_and_toml_agree_and_round_trip(tmp_path):
    s = load_scene(_write(tmp_path, SCENE_TOML))
    pj = _write(tmp_path, json.dumps(s.to_dict()), "scene.json")
    s2 = load_scene(pj)
    assert s2.to_dict() == s.to_dict()


def test_defaults_of_an_empty_scene():
    s = Scene.from_dict({})
    assert s.lights == () and s.cameras == () and s.view_independent
    assert s.default_material.ks == 0.0
    assert s.specular_abs_level == 0.5 / 255
    assert s.diffuse_budget == 0.005 and s.specular_budget == 0.005


def test_camera_looking_straight_down_gets_a_usable_up():
    s = Scene.from_dict({"cameras": [{"position": [0, 5, 0], "target": [0, 0, 0]}]})
    np.testing.assert_array_equal(s.cameras[0].up, [0, 0, 1])


BAD = [
    ("unknown top key", {"lightz": []}, "lightz: unknown key"),
    ("unknown light key", {"lights": [{"type": "point", "position": [0, 0, 0], "colour": 1}]},
     "lights[0].colour: unknown key"),
    ("light without type", {"lights": [{"direction": [0, 0, 1]}]}, "lights[0].type: is required"),
    ("bad light type", {"lights": [{"type": "spot"}]}, "lights[0].type: must be one of"),
    ("zero direction", {"lights": [{"type": "directional", "direction": [0, 0, 0]}]},
     "lights[0].direction: must not have zero length"),
    ("missing direction", {"lights": [{"type": "directional"}]}, "lights[0].direction: is required"),
    ("nan position", {"lights": [{"type": "point", "position": [0, float("nan"), 0]}]},
     "lights[0].position: must be finite"),
    ("negative intensity", {"lights": [{"type": "point", "position": [0, 0, 0], "intensity": -1}]},
     "lights[0].intensity: must be >= 0"),
    ("negative shininess", {"default_material": {"shininess": -2}},
     "default_material.shininess: must be >= 0, got -2"),
    ("negative ks in named", {"materials": {"Gold": {"ks": -0.1}}}, "materials.Gold.ks: must be >= 0"),
    ("string kd", {"default_material": {"kd": "0.5"}}, "default_material.kd: must be a number, got a string"),
    ("bool ks", {"default_material": {"ks": True}}, "default_material.ks: must be a number, got a boolean"),
    ("unknown material key", {"default_material": {"n": 3}}, "default_material.n: unknown key"),
    ("camera at target", {"cameras": [{"position": [1, 2, 3], "target": [1, 2, 3]}]},
     "cameras[0].target: equals the camera position"),
    ("camera without target", {"cameras": [{"position": [1, 2, 3]}]}, "cameras[0].target: is required"),
    ("up parallel", {"cameras": [{"position": [0, 0, 1], "target": [0, 0, 0], "up": [0, 0, 2]}]},
     "cameras[0].up: is parallel"),
    ("bad projection", {"cameras": [{"position": [0, 0, 1], "target": [0, 0, 0], "projection": "fish"}]},
     "cameras[0].projection: must be one of"),
    ("fov 180", {"cameras": [{"position": [0, 0, 1], "target": [0, 0, 0], "fov_deg": 180}]},
     "cameras[0].fov_deg: must be < 180"),
    ("vector of 2", {"cameras": [{"position": [0, 1], "target": [0, 0, 0]}]},
     "cameras[0].position: must be a list of 3 numbers"),
    ("lights not a list", {"lights": {"type": "point"}}, "lights: must be a list"),
    ("any_view string", {"any_view": "yes"}, "any_view: must be true or false"),
    ("specular budget > 1", {"budgets": {"specular": 1.5}}, "budgets.specular: must be <= 1, got 1.5"),
    ("negative diffuse budget", {"budgets": {"diffuse": -0.1}}, "budgets.diffuse: must be >= 0"),
    ("level out of range", {"budgets": {"absolute_level": 2}}, "budgets.absolute_level: must be <= 1"),
    ("unknown budget", {"budgets": {"glossy": 0.1}}, "budgets.glossy: unknown key"),
    ("bad version", {"version": "2"}, "version: must be one of"),
    ("bad gltf_materials", {"gltf_materials": "guess"}, "gltf_materials: must be one of"),
]


@pytest.mark.parametrize("what,d,expected", BAD, ids=[b[0] for b in BAD])
def test_invalid_scene_files_name_the_file_and_field(tmp_path, what, d, expected):
    p = _write(tmp_path, json.dumps(d), "bad.json")
    with pytest.raises(BadParameterError) as ei:
        load_scene(p)
    assert str(ei.value).startswith(f"{p}: {expected}"), str(ei.value)


def test_invalid_toml_file_text(tmp_path):
    p = _write(tmp_path, "[default_material]\nshininess = -1\n")
    with pytest.raises(BadParameterError, match=r"scene\.toml: default_material\.shininess: must be >= 0"):
        load_scene(p)


def test_unreadable_files(tmp_path):
    with pytest.raises(BadFileError, match="cannot read scene file"):
        load_scene(tmp_path / "missing.toml")
    with pytest.raises(BadFileError, match=r"bad\.toml: invalid TOML"):
        load_scene(_write(tmp_path, "lights = [", "bad.toml"))
    with pytest.raises(BadFileError, match=r"bad\.json: invalid JSON"):
        load_scene(_write(tmp_path, "{", "bad.json"))
    with pytest.raises(UnsupportedFormatError, match="must end in .toml or .json"):
        load_scene(_write(tmp_path, "", "scene.yaml"))
    with pytest.raises(BadParameterError, match="must be a table"):
        load_scene(_write(tmp_path, "[1, 2]", "list.json"))


def test_material_from_pbr_mapping():
    # roughness 0.5 -> alpha 0.25 -> n = 2 / 0.0625 - 2 = 30; dielectric F0 = 0.04
    m = material_from_pbr(metallic=0.0, roughness=0.5, base_color=(0.5, 0.25, 1.0, 1.0))
    assert m.shininess == pytest.approx(30.0, rel=1e-15)
    assert m.ks == pytest.approx(0.04 * (30 + 8) / 8, rel=1e-15)
    assert m.kd == 1.0
    # fully metallic: F0 = baseColor, no diffuse; roughness 1 -> n = 0
    m = material_from_pbr(metallic=1.0, roughness=1.0, base_color=(0.9, 0.5, 0.2, 1.0))
    assert m.shininess == 0.0 and m.ks == pytest.approx(0.9) and m.kd == 0.0
    # roughness 0 is clamped (finite exponent)
    m = material_from_pbr(metallic=0.0, roughness=0.0)
    assert np.isfinite(m.shininess) and m.shininess == pytest.approx(2 / 0.045 ** 4 - 2)


def _tri_mesh(n_faces, face_source=None, path=None):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    f = np.zeros((n_faces, 3), dtype=np.int64) + [0, 1, 2]
    cn = np.tile([0, 0, 1.0], (n_faces, 3, 1))
    return Mesh(vertices=v, faces=f, corner_normals=cn, face_source=face_source, path=path)


def test_face_materials_assignment_order():
    fs = FaceSource(face_node=np.zeros(5), face_mesh=[0, 0, 1, 1, 1], face_primitive=np.zeros(5),
                    face_local=np.arange(5), face_material=[0, 1, 1, -1, 0],
                    materials=({"name": "Steel", "metallic": 1.0, "roughness": 0.5,
                                "base_color": (1, 1, 1, 1)},
                               {"name": "Plastic", "metallic": 0.0, "roughness": 1.0,
                                "base_color": (1, 1, 1, 1)}),
                    mesh_names=("body", "wheel"))
    mesh = _tri_mesh(5, fs)
    scene = Scene(materials={"Steel": Material(ks=0.7, shininess=90, name="Steel"),
                             "wheel": Material(ks=0.1, shininess=5, name="wheel")},
                  default_material=Material(ks=0.0))
    fm = face_materials(mesh, scene)
    # face 0: Steel by material name; 1: Plastic derived; 2-4: mesh "wheel" wins
    np.testing.assert_array_equal(fm.source, [2, 3, 1, 1, 1])
    np.testing.assert_array_equal(fm.ks[[0, 2, 3, 4]], [0.7, 0.1, 0.1, 0.1])
    assert fm.shininess[1] == 0.0 and fm.ks[1] == pytest.approx(0.04)
    # without a scene: every glTF face derived, the face without material gets glTF defaults
    fm0 = face_materials(mesh, None)
    np.testing.assert_array_equal(fm0.source, [3, 3, 3, 3, 3])
    assert fm0.shininess[0] == pytest.approx(30.0) and fm0.ks[0] == pytest.approx(38 / 8)
    # "default": names not in the scene get the default material
    fmd = face_materials(mesh, Scene(gltf_materials="default"))
    np.testing.assert_array_equal(fmd.source, [0] * 5)
    assert not fmd.has_specular


def test_face_materials_by_file_stem_for_non_gltf():
    mesh = _tri_mesh(2, path="/x/bunny.ply")
    s = Scene(materials={"bunny": Material(ks=0.4, shininess=16, name="bunny")})
    fm = face_materials(mesh, s)
    np.testing.assert_array_equal(fm.ks, [0.4, 0.4])
    np.testing.assert_array_equal(fm.source, [1, 1])
    assert not face_materials(mesh, None).has_specular
    assert not face_materials(_tri_mesh(2), s).has_specular


def test_uniform_material_is_what_face_materials_gives_every_face():
    """The one-material shortcut the guard takes for non-glTF meshes follows face_materials:
    the scene material named like the file, else the default; None for glTF (per primitive)."""
    named = _tri_mesh(3, path="/x/bunny.ply")
    other = _tri_mesh(3, path="/x/cube.ply")
    specular_default = Scene(materials={"bunny": Material(ks=0.0, name="bunny")},
                             default_material=Material(ks=0.3, shininess=12))
    for mesh, scene in ((named, None), (named, specular_default), (other, specular_default),
                        (_tri_mesh(3), None)):
        one = uniform_material(mesh, scene)
        fm = face_materials(mesh, scene)
        np.testing.assert_array_equal(fm.ks, one.ks)
        np.testing.assert_array_equal(fm.shininess, one.shininess)
    assert uniform_material(named, specular_default).ks == 0.0      # by name
    assert uniform_material(other, specular_default).ks == 0.3      # the default
    fs = FaceSource(face_node=np.zeros(1), face_mesh=[0], face_primitive=np.zeros(1),
                    face_local=np.arange(1), face_material=[0], materials=({"name": "m"},),
                    mesh_names=("m",))
    assert uniform_material(_tri_mesh(1, fs), None) is None


# --- the JSON Schema in meshtool/schema/scene.schema.json ---------------------------------
# Checks the schema cannot express; every other invalid case must be rejected by it as well.
BEYOND_SCHEMA = {"zero direction", "camera at target", "up parallel", "nan position"}


def _schema():
    from importlib.resources import files
    return json.loads((files("meshtool") / "schema" / "scene.schema.json").read_text())


def test_schema_agrees_with_the_parser(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    validator = jsonschema.Draft202012Validator(_schema())
    good = load_scene(_write(tmp_path, SCENE_TOML)).to_dict()
    assert list(validator.iter_errors(good)) == []
    assert list(validator.iter_errors({})) == []
    for what, d, _ in BAD:
        errors = list(validator.iter_errors(d))
        assert bool(errors) != (what in BEYOND_SCHEMA), what


def test_schema_lists_exactly_the_parsed_keys():
    from meshtool import scene as sc
    s = _schema()
    assert tuple(s["properties"]) == sc._TOP_KEYS
    assert tuple(s["properties"]["budgets"]["properties"]) == sc._BUDGET_KEYS
    assert tuple(s["$defs"]["material"]["properties"]) == sc._MATERIAL_KEYS
    assert set(s["$defs"]["camera"]["properties"]) == set(sc._CAMERA_KEYS)
    for alt in s["$defs"]["light"]["oneOf"]:
        kind = alt["properties"]["type"]["const"]
        assert set(alt["properties"]) == set(sc._LIGHT_KEYS[kind])


def test_the_example_in_docs_parses(tmp_path):
    from pathlib import Path
    doc = (Path(__file__).resolve().parent.parent / "docs" / "scene.md").read_text()
    block = doc.split("```toml\n", 1)[1].split("```", 1)[0]
    s = load_scene(_write(tmp_path, block))
    assert len(s.lights) == 2 and len(s.cameras) == 1
    assert s.default_material.ks == 0.3 and "Steel" in s.materials


def test_source_hash_follows_the_content(tmp_path):
    a = load_scene(_write(tmp_path, SCENE_TOML))
    b = Scene.from_dict(a.to_dict())
    assert a.source_hash == b.source_hash and len(a.source_hash) == 16
    c = Scene.from_dict({**a.to_dict(), "ambient": 0.2})
    assert c.source_hash != a.source_hash


def test_real_gltf_materials_follow_the_file(shared_meshes):
    """SheenChair: per-face materials agree with the file as pygltflib reads it."""
    import pygltflib

    import meshtool
    path = shared_meshes / "gltf" / "SheenChair-glTF" / "SheenChair.gltf"
    mesh = meshtool.load(path)
    fs = mesh.face_source
    doc = pygltflib.GLTF2().load(str(path))
    fm = face_materials(mesh)
    expected_n = np.empty(mesh.n_faces)
    for mi, gm in enumerate(doc.meshes):
        for pi, prim in enumerate(gm.primitives):
            sel = (fs.face_mesh == mi) & (fs.face_primitive == pi)
            mat = doc.materials[prim.material]
            pbr = mat.pbrMetallicRoughness
            rough = 1.0 if pbr.roughnessFactor is None else pbr.roughnessFactor
            expected_n[sel] = 2 / max(rough, 0.045) ** 4 - 2
    np.testing.assert_allclose(fm.shininess, expected_n, rtol=1e-6)
    assert np.all(fm.source == 3)
    # a scene naming one mesh and one material: those win, the rest is still derived
    scene = Scene(materials={"SheenChair_wood": Material(ks=0.0, name="SheenChair_wood"),
                             "metal": Material(ks=0.9, shininess=128, name="metal")})
    fm2 = face_materials(mesh, scene)
    wood = fs.face_mesh == fs.mesh_names.index("SheenChair_wood")
    metal = np.isin(fs.face_material, [i for i, m in enumerate(fs.materials) if m["name"] == "metal"])
    assert wood.any() and metal.any()
    assert np.all(fm2.ks[wood] == 0) and np.all(fm2.source[wood] == 1)
    assert np.all(fm2.shininess[metal & ~wood] == 128) and np.all(fm2.source[metal & ~wood] == 2)
    rest = ~wood & ~metal
    np.testing.assert_array_equal(fm2.shininess[rest], fm.shininess[rest])
