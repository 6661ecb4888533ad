"""The GL backend with tier classes (issue 16 item 3): one program per class (split) and a
class per gl_PrimitiveID (per-face), against the simulator's ``tiered`` on the same classes.

The comparison and its tolerances are tests/test_render_gl.py's (``_check``): intensities on
the pixels where both renderers drew the same triangle. Files with classes are written here
directly (tests/tiered_assets.py: plyfile, pygltflib). Skipped without an OpenGL 4.3 EGL
context.
"""

from __future__ import annotations

import numpy as np
import pytest

import meshtool
from meshtool.bench.shading import sphere_mesh
from meshtool.render import render_views
from meshtool.render.gl import (GL_METHOD_CODE, TIER, asset_from_mesh, read_gl_asset, render_gl,
                                shader_source)
from meshtool.render.tiers import FaceTiers, read_baked_tiers

from test_render_gl import RENDERER, SIZE, SPEC, _check
from tiered_assets import cone_face_mesh, write_tier_glb, write_tier_ply

pytestmark = pytest.mark.skipif(RENDERER is None, reason="no OpenGL 4.3 EGL context")

METHODS = ("none", "newton", "taylor", "exact")


def _cycled(mesh, methods=METHODS):
    """Every class on every fourth face (the classes need not fit any budget to be drawn)."""
    return FaceTiers(tier=(np.arange(mesh.n_faces) % len(methods)).astype(np.int8),
                     methods=tuple(methods))


def test_shader_source_per_class():
    src = shader_source("phong.frag", TIER, "newton")
    assert "#define MESHTOOL_MODE 3\n#define MESHTOOL_TIER 1\n" in src
    assert src.startswith("#version 430")
    # the shader shows each class's normalization
    for code in ("METHOD_NEWTON", "METHOD_TAYLOR", "METHOD_EXACT", "METHOD_RSQRT"):
        assert f"method == {code}" in src
    assert "n * ((3.0 - dot(n, n)) * 0.5)" in src
    assert GL_METHOD_CODE == {"none": 0, "newton": 1, "taylor": 2, "exact": 3, "rsqrt": 4}


@pytest.mark.parametrize("scene", [None, SPEC], ids=["default-scene", "specular-point"])
def test_gl_tiers_match_cpu_tiered(scene):
    """An icosphere with every class, one draw per class (split) or one draw (per-face).
    Level 1: shortfalls up to 0.07, so that even taylor's error (~2.5 b^3) is far above
    float32 rounding."""
    mesh = sphere_mesh(1)
    tiers = _cycled(mesh)
    rr = render_views(mesh, tiers=tiers, scene=scene, size=SIZE,
                      methods=("exact", "none", "newton", "taylor", "tiered"), check=False)
    asset = asset_from_mesh(mesh, None, scene=scene, tiers=tiers)
    assert asset.tier_methods == METHODS
    assert [d.tier for d in asset.draws] == ["exact", "taylor", "newton", "none"]
    assert [d.normalize for d in asset.draws] == [True, True, True, False]
    assert asset.faces_by_method() == {m: mesh.n_faces // 4 for m in METHODS}
    images = {}
    for variant in ("split", "per-face"):
        img = render_gl(asset, scene=scene, size=SIZE, variant=variant, face_ids=True)
        assert img.draw_calls == (4 if variant == "split" else 1)
        _check(img, rr, "tiered")
        images[variant] = img
    a, b = images["split"], images["per-face"]
    same = (a.face_id == b.face_id) & a.covered
    assert same.sum() >= 0.999 * a.covered.sum()
    assert np.array_equal(a.intensity[same], b.intensity[same])
    # the classes matter: the GL image is not the exact one on the newton/taylor/none faces
    ex = render_gl(asset, scene=scene, size=SIZE, force=True, face_ids=True)
    both = a.covered & ex.covered & (a.face_id == ex.face_id) & (a.face_id >= 0)
    cls = tiers.tier[np.where(both, a.face_id, 0)]
    for k in range(3):
        diff = np.abs(a.intensity - ex.intensity)[both & (cls == k)]
        cpu = np.abs(rr.intensity[METHODS[k]] - rr.intensity["exact"])[both & (cls == k)]
        assert diff.max() > 1e-5 and abs(diff.max() - cpu.max()) < 3e-4, METHODS[k]
    assert np.array_equal(a.intensity[both & (cls == 3)], ex.intensity[both & (cls == 3)])


def test_gl_reads_tiers_from_ply_and_split_glb(tmp_path):
    cones = cone_face_mesh((0.004, 0.05, 0.1, 0.3, 0.02, 0.2))
    tier = np.array([0, 1, 2, 3, 1, 0])
    paths = {"ply": write_tier_ply(tmp_path / "c.ply", cones, tier, METHODS),
             "glb": write_tier_glb(tmp_path / "c.glb", cones, tier, METHODS)}
    for kind, path in paths.items():
        m = meshtool.load(path, normals="file")
        tiers = read_baked_tiers(path, m)
        asset = read_gl_asset(path, scene=SPEC)
        assert asset.tier_methods == METHODS
        assert asset.faces_by_method() == {"none": 2, "newton": 2, "taylor": 1, "exact": 1}
        assert sorted(d.tier for d in asset.draws) == sorted(METHODS)
        if kind == "glb":                      # the four primitives share one vertex buffer
            assert len(asset.buffers) == 1 and {d.buffer for d in asset.draws} == {0}
        rr = render_views(m, tiers=tiers, scene=SPEC, size=SIZE, methods=("exact", "tiered"),
                          check=False)
        for variant in ("split", "per-face"):
            img = render_gl(asset, scene=SPEC, size=SIZE, variant=variant, face_ids=True)
            r = _check_small(img, rr)
            assert r["n_compared"] > 500, (kind, variant, r)


def _check_small(img, rr):
    """_check's tolerances for a small mesh (fewer pixels compared)."""
    from meshtool.render.gl import agreement
    from test_render_gl import MAX_COVERAGE_MISMATCH, TOL

    r = agreement(img, rr.intensity["tiered"], rr.face_id, tol=TOL)
    assert r["coverage_mismatch"] <= 5 * MAX_COVERAGE_MISMATCH, r
    assert r["max_abs"] <= TOL, r
    return r


def test_binary_assets_are_unchanged():
    """Without classes the draws, programs and images are those of the normalize flag."""
    mesh = sphere_mesh(2)
    flags = np.arange(mesh.n_faces) % 2 == 0
    asset = asset_from_mesh(mesh, flags)
    assert asset.tier_methods is None and [d.tier for d in asset.draws] == [None, None]
    two = asset_from_mesh(mesh, None, tiers=FaceTiers(tier=flags.astype(np.int8),
                                                      methods=("none", "exact")))
    for variant in ("split", "per-face"):
        a = render_gl(asset, size=SIZE, variant=variant, face_ids=True)
        b = render_gl(two, size=SIZE, variant=variant, face_ids=True)
        same = (a.face_id == b.face_id) & a.covered
        assert same.sum() >= 0.999 * a.covered.sum()
        assert np.array_equal(a.intensity[same], b.intensity[same]), variant


def test_cli_backend_gl_tiered(tmp_path):
    import json

    from meshtool.cli import main

    cones = cone_face_mesh((0.004, 0.05, 0.1, 0.3))
    p = write_tier_ply(tmp_path / "c.ply", cones, np.array([0, 1, 2, 3]), METHODS)
    for variant, calls in (("split", 4), ("per-face", 1)):
        out = tmp_path / f"{variant}.png"
        assert main(["render", str(p), "-o", str(out), "--backend", "gl", "--method", "tiered",
                     "--gl-variant", variant, "--compare", "--size", "96x48"]) == 0
        rep = json.loads(out.with_suffix(".json").read_text())
        assert rep["draw_calls"] == calls and rep["flags"] == "file"
    # a mesh without classes: computed with --tiers as the bake computes them, with the
    # criterion given (the bound here: face 0's eta is above 0.005), one draw per class in use
    obj = tmp_path / "c.obj"
    obj.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in cones.vertices)
                   + "".join(f"vn {x} {y} {z}\n" for x, y, z in cones.vertex_normals)
                   + "".join(f"f {a}//{a} {b}//{b} {c}//{c}\n" for a, b, c in cones.faces + 1))
    out = tmp_path / "obj.png"
    assert main(["render", str(obj), "-o", str(out), "--backend", "gl", "--method", "tiered",
                 "--compare", "--size", "96x48", "--tiers", "none,newton,exact",
                 "--criterion", "bound"]) == 0
    rep = json.loads(out.with_suffix(".json").read_text())
    assert rep["draw_calls"] == 3 and rep["flags"].startswith("computed (none, newton, exact")
