"""verify and the specular guard: with a scene (``--scene``, or the API's ``scene``), skip faces
on which a highlight is possible and whose specular error exceeds the scene's budget are
unsafe (``unsafe_specular``), by the bake's own decision (decide_flags) on the file's
geometry as stored."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from plyfile import PlyData, PlyElement

import meshtool
from meshtool.cli import main
from meshtool.scene import Camera, DirectionalLight, Material, Scene
# the bake tests' scene file (its diffuse budget is not verify's: the record's threshold is)
from test_bake_scene import SCENE_TOML


def _scene(ks=0.5):
    return Scene(lights=(DirectionalLight(direction=[0.0, 0.0, -1.0]),),
                 cameras=(Camera(position=[0, 0, 5.0], target=[0, 0, 0.0]),),
                 default_material=Material(ks=ks, shininess=64.0), diffuse_budget=0.005)


def _ply(path, corner_normals, positions, normalize):
    """Triangles with their own 3 vertices each: positions and normals per corner."""
    cn = np.asarray(corner_normals, np.float32).reshape(-1, 3)
    pos = np.asarray(positions, np.float32).reshape(-1, 3)
    v = np.empty(len(cn), dtype=[(k, "f4") for k in ("x", "y", "z", "nx", "ny", "nz")])
    for i, k in enumerate("xyz"):
        v[k] = pos[:, i]
        v["n" + k] = cn[:, i]
    f = np.empty(len(cn) // 3, dtype=[("vertex_indices", "i4", (3,)), ("normalize", "f4")])
    f["vertex_indices"] = np.arange(len(cn)).reshape(-1, 3)
    f["normalize"] = normalize
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(f, "face")]).write(str(path))
    return path


def _spread(a, flip=1.0):
    """Three unit normals at angle ``a`` around +z (or -z): bound well under 0.005 for small a."""
    th = np.array([0, 2 * np.pi / 3, 4 * np.pi / 3])
    n = np.stack([np.sin(a) * np.cos(th), np.sin(a) * np.sin(th), np.full(3, np.cos(a))], 1)
    return n * [1, 1, flip]


TRI = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float64)


def test_a_skip_face_under_the_highlight_is_unsafe(tmp_path):
    """Face 0 faces the light and the camera (a highlight), face 1 faces away (none); both
    are diffuse-safe skip faces. With the scene, face 0 is unsafe for its specular error
    (1 - (1 - bound)^64 over the 0.005 budget), face 1 is not; with ks = 0 none is."""
    a = np.radians(2.0)
    lit, dark = _spread(a), _spread(a, -1.0)
    from meshtool.criteria import face_criteria
    bound = face_criteria(np.stack([lit, dark]), criteria=("bound",)).bound
    assert (bound < 0.005).all() and 1 - (1 - bound[0]) ** 64 > 0.005     # the premise
    path = _ply(tmp_path / "two.ply", [lit, dark], [TRI, TRI + [3, 0, 0]], [0, 0])
    plain = meshtool.verify(path)
    assert plain.safe and plain.unsafe_specular == 0 and plain.scene is None
    r = meshtool.verify(path, scene=_scene())
    assert (r.unsafe, r.unsafe_specular, r.faces_skip) == (1, 1, 2) and not r.safe
    assert r.scene == _scene().source_hash
    assert meshtool.verify(path, scene=_scene(ks=0.0)).safe


def test_verify_counts_what_the_scene_bake_vetoes(tmp_path):
    """A sphere baked without a scene, verified with one: the unsafe faces are exactly those
    the bake with that scene normalizes and the plain bake lets skip (one decision: the
    bake's), and the CLI says so (exit 1, the reason on the line, the JSON's field)."""
    import json

    import trimesh
    s = trimesh.creation.icosphere(4)
    vn = s.vertices / np.linalg.norm(s.vertices, axis=1, keepdims=True)
    mesh = meshtool.Mesh(vertices=s.vertices, faces=s.faces, corner_normals=vn[s.faces],
                         vertex_normals=vn, normals_source="angle")
    plain = meshtool.bake(mesh, threshold=0.005)
    lit = meshtool.bake(mesh, scene=_scene())
    out = Path(meshtool.save(plain, tmp_path / "sphere.ply").path)
    vetoed = int(np.count_nonzero(lit.normalize & ~plain.normalize))
    assert 0 < vetoed < mesh.n_faces - int(plain.normalize.sum())
    (tmp_path / "scene.toml").write_text(SCENE_TOML)
    r = meshtool.verify(out, scene=tmp_path / "scene.toml")
    assert (r.unsafe, r.unsafe_specular) == (vetoed, vetoed)
    rc = main(["verify", str(out), "--scene", str(tmp_path / "scene.toml"), "--json",
               str(tmp_path / "v.json"), "-j", "1"])
    assert rc == 1
    (rec,) = json.loads((tmp_path / "v.json").read_text())["files"]
    assert rec["unsafe_specular"] == vetoed and rec["scene"] == r.scene
    # --fix with the scene: the re-baked file passes with it
    rc = main(["verify", str(out), "--scene", str(tmp_path / "scene.toml"), "--fix", "-o",
               str(tmp_path / "fixed"), "-j", "1", "-q"])
    assert rc == 0
    assert meshtool.verify(tmp_path / "fixed" / "sphere.ply", scene=_scene()).safe


def test_a_scene_bake_verified_without_its_scene_warns(tmp_path):
    import trimesh
    s = trimesh.creation.icosphere(4)
    vn = s.vertices / np.linalg.norm(s.vertices, axis=1, keepdims=True)
    mesh = meshtool.Mesh(vertices=s.vertices, faces=s.faces, corner_normals=vn[s.faces],
                         vertex_normals=vn, normals_source="angle")
    out = meshtool.save(meshtool.bake(mesh, scene=_scene()), tmp_path / "s.ply").path
    r = meshtool.verify(out)
    assert r.safe and any("give --scene" in w for w in r.warnings), r.warnings
    other = meshtool.verify(out, scene=_scene(ks=0.25))
    assert any("is not the bake's" in w for w in other.warnings)
    assert not any("not the bake's" in w for w in meshtool.verify(out, scene=_scene()).warnings)
