"""bake with a scene: the guard's highlight flags reach the PLY, glTF and summary.json."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import meshtool
from meshtool.mesh import Mesh
from meshtool.pipeline import bake
from meshtool.scene import Camera, DirectionalLight, Material, Scene

REPO = Path(__file__).resolve().parent.parent
SCENE_TOML = """
version = "meshtool-scene/1"
[[lights]]
type = "directional"
direction = [0.0, 0.0, -1.0]
[[cameras]]
position = [0.0, 0.0, 5.0]
target = [0.0, 0.0, 0.0]
[default_material]
ks = 0.5
shininess = 64.0
[budgets]
diffuse = 0.01
"""


def _sphere(subdiv=3):
    import trimesh
    s = trimesh.creation.icosphere(subdiv)
    vn = s.vertices / np.linalg.norm(s.vertices, axis=1, keepdims=True)
    return Mesh(vertices=s.vertices, faces=s.faces, corner_normals=vn[s.faces],
                vertex_normals=vn, normals_source="angle")


def _scene(ks):
    return Scene(lights=(DirectionalLight(direction=[0.0, 0.0, -1.0]),),
                 cameras=(Camera(position=[0, 0, 5.0], target=[0, 0, 0.0]),),
                 default_material=Material(ks=ks, shininess=64.0), diffuse_budget=0.01)


def test_highlight_vetoes_only_and_is_written(tmp_path):
    import plyfile
    m = _sphere()
    plain = bake(m, threshold=0.01)
    r = bake(m, scene=_scene(0.5))                    # threshold from the scene's budget
    assert r.params.threshold == 0.01
    assert r.highlight is not None and r.highlight.dtype == bool
    assert 0 < r.highlight.sum() < m.n_faces          # the lit cap only, not the far side
    assert np.all(r.normalize >= plain.normalize)     # the guard only vetoes skipping
    assert r.stats.faces_highlight == int(r.highlight.sum())
    assert r.stats.effects
    out = tmp_path / "s.ply"
    meshtool.save(r, out)
    f = plyfile.PlyData.read(str(out))["face"]
    assert [p.name for p in f.properties][-1] == "highlight"
    np.testing.assert_array_equal(f["highlight"], r.highlight.astype(np.float32))


def test_no_specular_material_no_highlight():
    m = _sphere(2)
    r = bake(m, scene=_scene(0.0))
    assert r.highlight is None
    np.testing.assert_array_equal(r.normalize, bake(m, threshold=0.01).normalize)


def test_cli_scene_summary(tmp_path):
    import trimesh
    trimesh.creation.icosphere(3).export(str(tmp_path / "s.ply"))
    (tmp_path / "scene.toml").write_text(SCENE_TOML)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    r = subprocess.run([sys.executable, "-m", "meshtool", "bake", str(tmp_path / "s.ply"), "-o",
                        str(tmp_path / "out"), "--scene", str(tmp_path / "scene.toml")],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    f = s["files"][0]
    assert s["parameters"]["threshold"] == 0.01 and s["parameters"]["scene"]
    assert f["faces_highlight"] and f["effects"]


def test_gltf_with_scene_writes_highlight(shared_meshes, tmp_path):
    import base64
    from meshtool.bake import BakeParameters, bake_file
    from meshtool.gltf import read_json
    src = shared_meshes / "gltf" / "Suzanne-glTF" / "Suzanne.gltf"
    scene = _scene(0.5)
    stats = bake_file(src, tmp_path / "o.glb", params=BakeParameters(threshold=0.01),
                      fmt="glb", scene=scene).stats
    plain = bake_file(src, tmp_path / "p.glb", params=BakeParameters(threshold=0.01),
                      fmt="glb").stats
    assert stats["faces_highlight"] and stats["faces_normalize"] >= 0
    info = read_json(tmp_path / "o.glb")["meshes"][0]["extras"]["meshtool"]["primitives"][0]
    hl = np.frombuffer(base64.b64decode(info["highlight"]), np.uint8)
    assert len(hl) == info["faces"] and hl.sum() == stats["faces_highlight"]
