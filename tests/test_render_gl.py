"""The OpenGL reference renderer (meshtool.render.gl) agrees with the software renderer.

Compared: the GL image of a baked file (split draws and the per-face variant) against the
software renderer's ``adaptive`` image of the same file, same camera, same size. The GL
face-id pass tells which triangle won each pixel; intensities are compared on the pixels
where both renderers drew the same triangle (pixel centres on a shared edge may go to either
neighbour), coverage separately. Tolerance: float32 rounding (module constants below).

Skipped where no OpenGL 4.3 EGL context can be created (no moderngl, no libEGL or driver).
"""

from __future__ import annotations

import numpy as np
import pytest

import meshtool
from meshtool.bench.shading import sphere_mesh
from meshtool.render import render_views
from meshtool.render.camera import fit_camera
from meshtool.render.flags import load_for_render
from meshtool.render.gl import agreement, asset_from_mesh, gl_available, read_gl_asset, render_gl
from meshtool.scene import Camera, DirectionalLight, Material, PointLight, Scene

from conftest import REPO  # noqa: F401  (tests/conftest.py: repository root)

RENDERER = gl_available()
pytestmark = pytest.mark.skipif(
    RENDERER is None, reason="no OpenGL 4.3 EGL context (moderngl + libEGL + a driver; without "
    "a GPU Mesa's libegl-mesa0 / libgl1-mesa-dri: scripts/setup.sh --test installs them as root)")

SIZE = (160, 120)
#: |GL - CPU| on pixels drawn from the same triangle (intensity 1 = white; 1/255 = 3.9e-3).
#: Both shade in float32 with the same formulas; they differ in how the barycentrics are
#: rounded (the software renderer computes them in float64 and rounds once, the GPU
#: interpolates in float32) and in pow / sqrt: a few ulp of the normal, times the
#: shininess through N.H^n. Measured max 1.7e-4 with shininess 40 (docs/gl.md).
TOL = 3e-4
#: Pixels covered by one renderer only (edge pixels whose centre is on or next to a
#: silhouette edge: the two rasterizers round the edge functions differently), as a
#: fraction of the covered pixels; and the least fraction of pixels covered by both where
#: both drew the same triangle.
MAX_COVERAGE_MISMATCH = 2e-3
MIN_SAME_FACE = 0.99

SPEC = Scene(lights=(DirectionalLight(direction=np.array([-0.3, -0.5, -0.8])),
                     PointLight(position=np.array([2.0, 3.0, 4.0]), intensity=0.6)),
             default_material=Material(kd=0.7, ks=0.4, shininess=40.0), ambient=0.05,
             gltf_materials="default")


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    """data/default.ply baked to PLY and to a split GLB with meshtool.bake_files."""
    out = tmp_path_factory.mktemp("gl")
    ply = meshtool.bake_files([str(REPO / "data" / "default.ply")], out / "ply")
    glb = meshtool.bake_files([str(REPO / "data" / "default.ply")], out / "glb", format="glb")
    assert [r.status for r in ply + glb] == ["baked", "baked"]
    # output names keep the input's extension unless it is the output's (default.ply.glb)
    (glb_path,) = (out / "glb").glob("*.glb")
    return {"ply": out / "ply" / "default.ply", "glb": glb_path}


def _cpu(path, scene, camera=None, methods=("exact", "adaptive", "none")):
    m, flags = load_for_render(path)
    assert flags is not None
    return m, flags, render_views(m, normalize=flags, scene=scene, size=SIZE, methods=methods,
                                  camera=camera, check=False)


def _check(img, rr, method="adaptive"):
    r = agreement(img, rr.intensity[method], rr.face_id, tol=TOL)
    assert r["coverage_mismatch"] <= MAX_COVERAGE_MISMATCH, r
    assert r["same_face"] >= MIN_SAME_FACE, r
    assert r["n_compared"] > 2000, r                 # a real comparison, not a few pixels
    assert r["max_abs"] <= TOL, r
    return r


@pytest.mark.parametrize("variant", ["split", "per-face"])
@pytest.mark.parametrize("scene", [None, SPEC], ids=["default-scene", "specular-point"])
@pytest.mark.parametrize("kind", ["ply", "glb"])
def test_gl_matches_cpu_adaptive_on_baked_files(baked, kind, scene, variant):
    path = baked[kind]
    asset = read_gl_asset(path, scene=scene)
    assert asset.source == {"ply": "ply", "glb": "gltf-split"}[kind]
    _m, flags, rr = _cpu(path, scene)
    # what the file says: two groups, the flags' counts
    assert asset.n_faces == len(flags) and asset.n_faces_normalize == int(flags.sum())
    assert 0 < flags.sum() < len(flags)
    img = render_gl(asset, scene=scene, size=SIZE, variant=variant, face_ids=True)
    assert img.draw_calls == (2 if variant == "split" else 1)
    _check(img, rr)
    # the shading is not trivially constant (the GLB's default glTF material is n = 0)
    if scene is SPEC or kind == "ply":
        assert np.ptp(rr.intensity["adaptive"][rr.covered]) > 0.3


def test_gl_forced_programs_match_cpu_exact_and_none(baked):
    asset = read_gl_asset(baked["ply"], scene=SPEC)
    _m, _f, rr = _cpu(baked["ply"], SPEC)
    for method, force in (("exact", True), ("none", False)):
        _check(render_gl(asset, scene=SPEC, size=SIZE, force=force, face_ids=True), rr, method)


def test_orthographic_camera(baked):
    m, _f, _ = _cpu(baked["ply"], None, methods=("exact",))
    cam = fit_camera(m.vertices, projection="orthographic", size=SIZE)
    _m, _f, rr = _cpu(baked["ply"], SPEC, camera=cam)
    img = render_gl(read_gl_asset(baked["ply"], scene=SPEC), scene=SPEC, camera=cam, size=SIZE,
                    face_ids=True)
    _check(img, rr)


def test_split_and_per_face_variants_agree(baked):
    """The same programs' arithmetic, the flag from the file's primitives or from the bit
    buffer by gl_PrimitiveID (reordered to the source order for the GLB): equal images."""
    for kind in ("ply", "glb"):
        asset = read_gl_asset(baked[kind], scene=SPEC)
        a = render_gl(asset, scene=SPEC, size=SIZE, variant="split", face_ids=True)
        b = render_gl(asset, scene=SPEC, size=SIZE, variant="per-face", face_ids=True)
        same = (a.face_id == b.face_id) & a.covered
        assert same.sum() >= 0.999 * a.covered.sum()
        assert np.array_equal(a.intensity[same], b.intensity[same]), kind


def test_flags_matter(baked):
    """All flags 0 differs from all flags 1 exactly where the software renderer's none
    differs from exact; the file's flags give an image between the two."""
    m, flags, rr = _cpu(baked["ply"], SPEC)
    ones = render_gl(asset_from_mesh(m, np.ones(m.n_faces, bool), scene=SPEC), scene=SPEC,
                     size=SIZE, face_ids=True)
    zeros = render_gl(asset_from_mesh(m, np.zeros(m.n_faces, bool), scene=SPEC), scene=SPEC,
                      size=SIZE, face_ids=True)
    _check(ones, rr, "exact")
    _check(zeros, rr, "none")
    both = rr.covered & ones.covered & (ones.face_id == rr.face_id) & (zeros.face_id == rr.face_id)
    cpu_diff = (rr.intensity["none"] - rr.intensity["exact"])[both]
    gl_diff = (zeros.intensity - ones.intensity)[both]
    assert np.count_nonzero(np.abs(cpu_diff) > 3 * TOL) > 300    # skipping changes pixels
    assert np.all(np.abs(gl_diff[np.abs(cpu_diff) > 3 * TOL]) > TOL)
    assert np.abs(gl_diff - cpu_diff).max() <= 2 * TOL           # by the same amount
    # mixed flags (every other face): exact on normalize = 1 faces, none on the others
    half = np.zeros(m.n_faces, bool)
    half[::2] = True
    ad = render_gl(asset_from_mesh(m, half, scene=SPEC), scene=SPEC, size=SIZE, face_ids=True)
    sel = both & (ad.face_id == rr.face_id)
    on = half[np.where(sel, rr.face_id, 0)] & sel
    off = ~half[np.where(sel, rr.face_id, 0)] & sel
    assert on.sum() > 1000 and off.sum() > 1000
    assert np.array_equal(ad.intensity[on], ones.intensity[on])
    assert np.array_equal(ad.intensity[off], zeros.intensity[off])
    assert np.abs(ad.intensity - ones.intensity)[off].max() > 3 * TOL


def test_meshes_built_here():
    """An icosphere with exact normals and alternating flags, and a faceted one (corner
    normals = face normals: neighbours differ, so only the same-face pixels agree)."""
    smooth = sphere_mesh(3)
    half = np.zeros(smooth.n_faces, bool)
    half[::2] = True
    s2 = sphere_mesh(1)
    fn = np.cross(s2.vertices[s2.faces[:, 1]] - s2.vertices[s2.faces[:, 0]],
                  s2.vertices[s2.faces[:, 2]] - s2.vertices[s2.faces[:, 0]])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    faceted = meshtool.Mesh(vertices=s2.vertices, faces=s2.faces,
                            corner_normals=np.repeat(fn[:, None], 3, axis=1),
                            face_degenerate=np.zeros(s2.n_faces, bool), path="faceted")
    for mesh, flags in ((smooth, half), (faceted, np.ones(faceted.n_faces, bool))):
        for scene in (None, SPEC):
            rr = render_views(mesh, normalize=flags, scene=scene, size=SIZE,
                              methods=("exact", "adaptive"), check=False)
            for variant in ("split", "per-face"):
                img = render_gl(asset_from_mesh(mesh, flags, scene=scene), scene=scene,
                                size=SIZE, variant=variant, face_ids=True)
                _check(img, rr)


def test_gl_split_reads_the_primitives_of_the_file(baked):
    """Two primitives sharing one vertex buffer, with their own index buffers, flags from
    extras.meshtool; the per-face order is the file's face_order (source order)."""
    asset = read_gl_asset(baked["glb"])
    assert len(asset.buffers) == 1 and [d.normalize for d in asset.draws] == [True, False]
    assert {d.buffer for d in asset.draws} == {0}
    order = np.concatenate([d.source_faces for d in asset.draws])
    assert np.array_equal(np.sort(order), np.arange(asset.n_faces))
    ply = read_gl_asset(baked["ply"])
    # the same faces: the GLB's normalize group in source order is the PLY's
    assert np.array_equal(np.sort(asset.draws[0].source_faces), ply.draws[0].source_faces)


def test_cli_backend_gl(baked, tmp_path):
    from meshtool.cli import main
    from meshtool.render.images import read_png

    out = tmp_path / "gl.png"
    assert main(["render", str(baked["ply"]), "-o", str(out), "--backend", "gl",
                 "--size", "96x64"]) == 0
    assert read_png(out).shape == (64, 96, 3)
    assert main(["render", str(baked["glb"]), "-o", str(tmp_path / "c.png"), "--backend", "gl",
                 "--gl-variant", "per-face", "--compare", "--method", "adaptive",
                 "--size", "96x64"]) == 0
    import json
    rep = json.loads((tmp_path / "c.json").read_text())
    assert rep["backend"] == "gl" and rep["gl_variant"] == "per-face" and rep["bound_check"] is None
    assert rep["gl_renderer"] == RENDERER


@pytest.mark.parametrize("args, text", [
    (["--method", "taylor"], "--backend gl draws the methods exact, none, adaptive"),
    (["--float64"], "the GL backend shades in float32"),
])
def test_cli_backend_gl_usage_errors(baked, tmp_path, capsys, args, text):
    from meshtool.cli import main

    rc = main(["render", str(baked["ply"]), "-o", str(tmp_path / "x.png"), "--backend", "gl",
               *args])
    assert rc == 2
    assert text in capsys.readouterr().err


def test_node_transform_rotation_and_uniform_scale(baked, tmp_path):
    """Under a node's rotation x uniform scale the flags hold (docs/schema.md); the GL
    normal matrix must keep unit normals unit for the skip group to match the simulator,
    which keeps the file's normal lengths in world space."""
    import pygltflib

    g = pygltflib.GLTF2().load(str(baked["glb"]))
    assert len(g.nodes) == 1
    g.nodes[0].scale = [2.5, 2.5, 2.5]
    g.nodes[0].rotation = [0.2, 0.3, 0.1, float(np.sqrt(1 - 0.14))]
    g.nodes[0].translation = [1.0, 2.0, 3.0]
    path = tmp_path / "scaled.glb"
    g.save(str(path))
    _m, flags, rr = _cpu(path, SPEC)
    assert 0 < flags.sum() < len(flags)
    asset = read_gl_asset(path, scene=SPEC)
    assert not np.allclose(asset.draws[0].model, np.eye(4))
    for variant in ("split", "per-face"):
        _check(render_gl(asset, scene=SPEC, size=SIZE, variant=variant, face_ids=True), rr)


@pytest.mark.parametrize("rel, scene", [
    ("OrientationTest-glTF-Binary/OrientationTest.glb", SPEC),   # 13 nodes, rotations
    ("SheenChair-glTF/SheenChair.gltf", None),                   # 4 materials, derived
    ("SheenChair-glTF/SheenChair.gltf", SPEC),
    ("Suzanne-glTF/Suzanne.gltf", SPEC),
], ids=["orientation-spec", "sheenchair-derived", "sheenchair-spec", "suzanne-spec"])
def test_shared_gltf_assets(shared_meshes, tmp_path, rel, scene):
    src = shared_meshes / "gltf" / rel
    mesh = meshtool.load(src)
    out = tmp_path / "baked.glb"
    meshtool.save(meshtool.bake(mesh), out)
    _m, _flags, rr = _cpu(out, scene, methods=("exact", "adaptive"))
    asset = read_gl_asset(out, scene=scene)
    assert asset.source == "gltf-split" and len(asset.draws) >= 2
    for variant in ("split", "per-face"):
        _check(render_gl(asset, scene=scene, size=SIZE, variant=variant, face_ids=True), rr)


@pytest.mark.parametrize("rel", ["gltf/SimpleMeshes-glTF/SimpleMeshes.gltf",
                                 "gltf/OrientationTest-glTF-Binary/OrientationTest.glb"])
def test_cli_backend_gl_computes_the_bakes_flags(shared_meshes, tmp_path, rel):
    """``--backend gl --flags compute`` draws the flags ``meshtool bake`` writes: decided once
    per canonical (mesh-space) face over every instance, the same digest as the bake's."""
    import json

    from meshtool.cli import main
    from meshtool.guard import flags_digest
    from meshtool.render.flags import bake_for_render

    path = shared_meshes / rel
    out = tmp_path / "c.png"
    assert main(["render", str(path), "-o", str(out), "--backend", "gl", "--flags", "compute",
                 "--compare", "--method", "adaptive", "--size", "48x32"]) == 0
    rep = json.loads(out.with_suffix(".json").read_text())
    world, world_flags, canonical = bake_for_render(path)
    result = meshtool.bake(meshtool.load(str(path)))
    assert rep["flags_sha256"] == flags_digest(result.normalize) == flags_digest(canonical)
    assert rep["flags"].startswith("computed")
