"""The simulator's ``tiered`` method (issue 16 item 3): each face shaded by its class's method,
the per-class bound check, and the classes read from baked files (PLY ``tier``, split glTF
``extras.meshtool.tier``), written here directly with plyfile and pygltflib.

Hand-made faces (tests/tiered_assets.py): corner normals tilted by theta from +z at
azimuths 0/120/240 degrees have the exact bound 1 - cos(theta). At the budget 0.005:
- b = 0.004: none (error b <= 0.005);
- b = 0.05: newton (b^2 (3 + b) / 2 = 0.0038; none's 0.05 does not fit);
- b = 0.1: taylor (b^3 (20 + 15 b + 3 b^2) / 8 = 0.0027; newton's 0.0155 does not fit);
- b = 0.3: exact (taylor's 0.085 does not fit).
(The errors with x = b, the excess side; the unit corner normals' excess is 0, which the
classes must not depend on here: every bound is far from a class boundary.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import meshtool
from meshtool.errors import BadFileError, BadParameterError
from meshtool.kernels.tiers import method_error
from meshtool.render import render_views
from meshtool.render.core import shading_params, rasterize_mesh
from meshtool.render.metrics import check_bound
from meshtool.render.shade import diffuse_pair
from meshtool.render.tiers import (FaceTiers, face_tiers, proven_error, read_baked_tiers,
                                   read_gltf_tiers, read_ply_tiers)
from meshtool.scene import DEFAULT_SCENE, Camera

from tiered_assets import cone_face_mesh, write_tier_glb, write_tier_ply

REPO = Path(__file__).resolve().parents[1]
BOUNDS = (0.004, 0.05, 0.1, 0.3)
METHODS = ("none", "newton", "taylor", "exact")
SIZE = (200, 40)
#: Looking straight down at the row of cone faces (x 0 .. 4.6, y 0 .. 0.9): ~700 pixels each.
CAM = Camera(position=(2.3, 0.45, 5.0), target=(2.3, 0.45, 0.0), projection="orthographic",
             ortho_height=1.0)


@pytest.fixture(scope="module")
def cones():
    return cone_face_mesh(BOUNDS)


def test_hand_made_faces_get_their_class(cones):
    assert face_tiers(cones).tier.tolist() == [0, 1, 2, 3]
    assert face_tiers(cones, threshold=0.005).methods == METHODS
    # other ordered subsets: the cheapest that fits, else exact
    t = face_tiers(cones, methods=("none", "newton", "exact"))
    assert t.tier.tolist() == [0, 1, 2, 2] and t.methods == ("none", "newton", "exact")
    assert face_tiers(cones, methods=("none", "exact")).tier.tolist() == [0, 1, 1, 1]
    assert face_tiers(cones, methods=("newton", "exact")).tier.tolist() == [0, 0, 1, 1]
    # a larger budget moves faces to cheaper classes, never to costlier ones
    assert face_tiers(cones, threshold=0.06).tier.tolist() == [0, 0, 1, 2]


def test_tiered_shades_each_face_with_its_class(cones):
    # the classes the bake gives with the render's criterion: the bound, as the face values
    rr = render_views(cones, size=SIZE, camera=CAM, criterion="bound",
                      methods=("exact", "none", "newton", "taylor", "tiered"))
    assert rr.tiers.tier.tolist() == [0, 1, 2, 3]
    seen = 0
    for k, m in enumerate(METHODS):
        px = rr.face_id == k
        assert px.sum() > 100, m                     # every face is drawn
        # bit for bit the class's method: the same arithmetic
        assert np.array_equal(rr.intensity["tiered"][px], rr.intensity[m][px]), m
        seen += px.sum()
    assert seen == rr.covered.sum()
    # the classes differ in what they do on these faces
    for m in ("none", "newton", "taylor"):
        px = rr.face_id == METHODS.index("exact")
        assert np.abs(rr.intensity[m][px] - rr.intensity["exact"][px]).max() > 1e-4, m
    met = rr.metrics["tiered"]
    assert met["tier_methods"] == list(METHODS)
    assert met["tier_shares"] == {m: 0.25 for m in METHODS}
    assert met["tier_shares_visible"] == {m: 0.25 for m in METHODS}
    frag = met["tier_shares_fragments"]
    assert sum(frag.values()) == pytest.approx(1.0)
    assert frag["none"] == pytest.approx((rr.face_id == 0).sum() / rr.covered.sum())
    assert met["bound_violations"] == 0
    # the class picture: each face in its class's colour, lit
    img = rr.images["tiers"]
    assert img.shape == SIZE[::-1] + (3,)
    r, c = np.argwhere(rr.face_id == 1)[0]          # a newton face is green-ish
    assert img[r, c, 1] > img[r, c, 0] and img[r, c, 1] > img[r, c, 2]


def test_per_class_bound_check(cones):
    rr = render_views(cones, size=SIZE, camera=CAM, methods=("exact", "tiered"),
                      criterion="bound")
    tc = rr.tier_check
    assert tc.ok and tc.n_checked == rr.covered.sum()
    b = np.array(BOUNDS)
    # the checked bound of each face is its class's proven error
    assert tc.face_bound[0] == pytest.approx(b[0], rel=1e-5)
    assert tc.face_bound[1] == pytest.approx(b[1] ** 2 * (3 - b[1]) / 2, rel=1e-4)
    assert tc.face_bound[2] == pytest.approx(b[2] ** 3 * (20 - 15 * b[2] + 3 * b[2] ** 2) / 8,
                                             rel=1e-4)
    assert tc.face_bound[3] == 0 and tc.face_max_error[3] == 0
    # the measured errors are real and approach the proven ones (the centroid is covered)
    for k in range(3):
        assert 0.5 * tc.face_bound[k] < tc.face_max_error[k] <= tc.face_bound[k] + tc.tolerance


def test_the_check_catches_a_renderer_that_skips_where_the_class_says_otherwise(cones):
    """The per-class check is not vacuous: the unnormalized diffuse term against the proven
    errors of newton and taylor breaks them on faces 1 and 2."""
    face_id, bary, _, proj, _ = rasterize_mesh(cones, size=SIZE, camera=CAM)
    cn = np.asarray(cones.corner_normals, np.float32)
    v = np.asarray(cones.vertices, np.float32)
    params = shading_params(cones, DEFAULT_SCENE, proj, np.float32)
    de, dn, da = diffuse_pair((face_id, bary), cn, v, cones.faces, params, "none")
    tiers = FaceTiers(tier=np.array([0, 1, 2, 3], np.int8), methods=METHODS)
    proven = proven_error(tiers, np.array(BOUNDS), np.zeros(4))
    bad = check_bound(face_id, de, dn, da, proven, eps=float(np.finfo(np.float32).eps))
    assert set(bad.violations[:, 2].astype(int)) == {1, 2, 3}
    # and the newton arithmetic stays within newton's proven error
    de, dm, da = diffuse_pair((face_id, bary), cn, v, cones.faces, params, "newton")
    ok = check_bound(face_id, de, dm, da, np.full(4, method_error("newton", 0.3)),
                     eps=float(np.finfo(np.float32).eps))
    assert ok.ok


def test_given_tiers_are_used_and_checked(cones):
    tiers = FaceTiers(tier=np.array([3, 2, 1, 0], np.int8), methods=METHODS)
    rr = render_views(cones, size=SIZE, camera=CAM, methods=("exact", "none", "tiered"),
                      tiers=tiers)
    assert rr.tiers.tier.tolist() == [3, 2, 1, 0]
    px = rr.face_id == 3
    assert np.array_equal(rr.intensity["tiered"][px], rr.intensity["none"][px])
    px = rr.face_id == 0
    assert np.array_equal(rr.intensity["tiered"][px], rr.intensity["exact"][px])
    assert rr.tier_check.ok           # a costlier class than needed still holds its bound
    # an array with the methods, and the default methods
    rr2 = render_views(cones, size=SIZE, camera=CAM, methods=("tiered",), tiers=[0, 0, 1, 1],
                       tier_methods=("none", "exact"))
    assert rr2.tiers.methods == ("none", "exact") and rr2.tier_check.ok
    rr3 = render_views(cones, size=SIZE, camera=CAM, methods=("tiered",),
                       tiers=np.array([0, 1, 2, 3]),
                       check=False)
    assert rr3.tiers.methods == METHODS and rr3.tier_check is None


@pytest.mark.parametrize("tiers, methods, text", [
    (np.zeros(3, int), None, "tiers must have shape (4,), got (3,)"),
    (np.array([0, 1, 2, 4]), None, "tiers must be class indices 0..3 into none, newton"),
    (np.array([0, -1, 2, 3]), None, "tiers must be class indices 0..3"),
    (np.array([0.0, 0.5, 1, 1]), None, "tiers must be integer class indices"),
    (np.zeros(4, int), ("none", "newton"), "the last method must be 'exact'"),
    (np.zeros(4, int), ("exact", "none"), "cheapest first"),
    (np.zeros(4, int), ("none", "nosuch", "exact"), "unknown normalization methods"),
])
def test_bad_tiers(cones, tiers, methods, text):
    with pytest.raises(BadParameterError, match=None) as info:
        render_views(cones, size=SIZE, camera=CAM, methods=("tiered",), tiers=tiers,
                     tier_methods=methods)
    assert text in str(info.value)


def test_tiered_never_breaks_its_per_class_bound_on_the_bundled_input():
    m = meshtool.load(REPO / "data" / "default.ply")
    for t in (0.0005, 0.005):
        rr = render_views(m, size=(96, 96), methods=("exact", "tiered"), threshold=t)
        assert rr.tier_check.n_checked > 3000
        assert rr.tier_check.ok, rr.tier_check.summary()
        assert rr.metrics["tiered"]["max_rel_error"] <= t + 1e-5


@pytest.mark.parametrize("rel", ["obj/common-3d-test-models/spot.obj",
                                 "obj/odedstein/nefertiti-lowres.obj",
                                 "obj/odedstein/koala.obj"])
def test_tiered_never_breaks_its_per_class_bound_on_shared_meshes(shared_meshes, rel):
    m = meshtool.load(shared_meshes / rel)
    for t in (0.001, 0.005, 0.02):
        rr = render_views(m, size=(128, 128), methods=("exact", "tiered"), threshold=t)
        tc = rr.tier_check
        assert tc.n_checked > 2000 and tc.ok, (t, tc.summary())
        shares = rr.metrics["tiered"]["tier_shares"]
        assert shares["none"] > 0 and shares["newton"] > 0, shares   # more than one class
        # every class's proven error is within the budget (degenerate faces: exact, 0)
        assert np.nanmax(tc.face_bound) <= t
        assert rr.metrics["tiered"]["max_rel_error"] <= t + 1e-5


# ------------------------------------------------------------------------------ files
def test_ply_tier_property(cones, tmp_path):
    tier = np.array([0, 1, 2, 3])
    for dtype in ("f4", "i4", "u1"):
        p = write_tier_ply(tmp_path / f"t_{dtype}.ply", cones, tier, METHODS, dtype=dtype)
        t = read_ply_tiers(p)
        assert t.methods == METHODS and t.tier.dtype == np.int8 and t.tier.tolist() == [0, 1, 2, 3]
        m = meshtool.load(p, normals="file")
        assert read_baked_tiers(p, m).tier.tolist() == [0, 1, 2, 3]
    # the subset of the record, and values that are not a class: exact (the last)
    p = write_tier_ply(tmp_path / "odd.ply", cones, np.array([0, np.nan, 7, 1.5]),
                       ("none", "newton", "exact"), normalize=False)
    t = read_ply_tiers(p)
    assert t.methods == ("none", "newton", "exact") and t.tier.tolist() == [0, 2, 2, 2]
    # a PLY without the property, and not a PLY
    write_tier_ply(tmp_path / "plain.ply", cones, tier, METHODS)
    assert read_ply_tiers(REPO / "data" / "default.ply") is None
    assert read_ply_tiers(tmp_path / "x.obj") is None


def test_ply_tier_errors(cones, tmp_path):
    p = write_tier_ply(tmp_path / "norec.ply", cones, np.zeros(4), METHODS, record=False)
    with pytest.raises(BadFileError, match="names no methods"):
        read_ply_tiers(p)
    p = write_tier_ply(tmp_path / "badrec.ply", cones, np.zeros(4), ("exact", "none"))
    with pytest.raises(BadFileError, match="tier methods are invalid"):
        read_ply_tiers(p)
    p = write_tier_ply(tmp_path / "ok.ply", cones, np.zeros(4), METHODS)
    other = cone_face_mesh(BOUNDS[:3])
    with pytest.raises(BadFileError, match="tier property has 4 values for 3 faces"):
        read_baked_tiers(p, other)


def test_split_gltf_tiers(cones, tmp_path):
    tier = np.array([2, 0, 1, 0])                    # no exact face: exact still last
    p = write_tier_glb(tmp_path / "t.glb", cones, tier, METHODS)
    m = meshtool.load(p, normals="file")
    t = read_gltf_tiers(p, m)
    assert t.methods == ("none", "newton", "taylor", "exact")
    # meshtool.load's face order is the file's primitive order (costliest class first)
    src = np.array([0, 2, 1, 3])                     # taylor face, newton face, none faces
    assert t.tier.tolist() == tier[src].tolist()
    assert np.allclose(m.corner_normals, cones.corner_normals[src], atol=1e-6)
    rr = render_views(m, tiers=read_baked_tiers(p, m), size=SIZE, camera=CAM,
                      methods=("exact", "tiered"))
    assert rr.tier_check.ok and rr.tiers.tier.tolist() == t.tier.tolist()
    # only the methods in use (and exact)
    p2 = write_tier_glb(tmp_path / "t2.glb", cones, np.array([0, 1, 0, 1]), ("none", "exact"))
    m2 = meshtool.load(p2, normals="file")
    assert read_gltf_tiers(p2, m2).methods == ("none", "exact")


def test_split_gltf_bad_tier_name(cones, tmp_path):
    import pygltflib

    p = write_tier_glb(tmp_path / "t.glb", cones, np.array([0, 1, 0, 1]), ("none", "exact"))
    g = pygltflib.GLTF2().load(str(p))
    g.meshes[0].primitives[0].extras["meshtool"]["tier"] = "fast"
    g.save(str(tmp_path / "bad.glb"))
    m = meshtool.load(tmp_path / "bad.glb", normals="file")
    with pytest.raises(BadFileError, match="extras.meshtool.tier must be one of"):
        read_gltf_tiers(tmp_path / "bad.glb", m)
    # a bake without tiers has none
    base = tmp_path / "base"
    meshtool.bake_files([str(REPO / "data" / "default.ply")], base, format="glb")
    (glb,) = base.glob("*.glb")
    assert read_gltf_tiers(glb, meshtool.load(glb, normals="file")) is None


# ------------------------------------------------------------------------------ CLI
def test_cli_render_tiered(cones, tmp_path, capsys):
    import json

    from meshtool.cli import main

    p = write_tier_ply(tmp_path / "c.ply", cones, np.array([3, 2, 1, 0]), METHODS)
    out = tmp_path / "t.png"
    assert main(["render", str(p), "-o", str(out), "--method", "tiered", "--compare",
                 "--size", "96x48"]) == 0
    text = capsys.readouterr().out
    assert "per-class bound check:" in text and "within its class's proven error" in text
    rep = json.loads(out.with_suffix(".json").read_text())
    assert rep["tiers"] == "file" and rep["tier_check"]["n_violations"] == 0
    assert rep["metrics"]["tier_shares"] == {m: 0.25 for m in METHODS}
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # computed classes of a file without them, with --tiers
    q = tmp_path / "plain.ply"
    meshtool.save(cones, meshtool.bake(cones), q)
    assert main(["render", str(q), "-o", str(tmp_path / "u.png"), "--method", "tiered",
                 "--compare", "--size", "96x48", "--tiers", "none,newton,exact"]) == 0
    rep = json.loads((tmp_path / "u.json").read_text())
    assert rep["tiers"] == ("computed (none, newton, exact within 0.005; none where eta "
                            "skips, as bake --tiers)")
    assert rep["metrics"]["tier_methods"] == ["none", "newton", "exact"]
    capsys.readouterr()
    assert main(["render", str(q), "-o", str(tmp_path / "v.png"), "--method", "tiered",
                 "--flags", "file"]) == 1
    assert "no tier classes in the file" in capsys.readouterr().err
    assert main(["render", str(q), "-o", str(tmp_path / "v.png"), "--method", "tiered",
                 "--tiers", "none,newton"]) == 2
    assert "the last method must be 'exact'" in capsys.readouterr().err


def test_cli_render_tiered_reports_pixels_breaking_the_class_bound(cones, tmp_path, capsys,
                                                                   monkeypatch):
    """If a class's proven error were wrong (here: a third), the command names the pixels
    and exits 1."""
    import meshtool.render.core as core
    from meshtool.cli import main

    real = core.proven_error
    monkeypatch.setattr(core, "proven_error", lambda *a, **k: real(*a, **k) / 3)
    p = write_tier_ply(tmp_path / "c.ply", cones, np.array([0, 1, 2, 3]), METHODS)
    assert main(["render", str(p), "-o", str(tmp_path / "x.png"), "--method", "tiered",
                 "--size", "96x48"]) == 1
    err = capsys.readouterr().err
    assert "per-class bound check FAILED" in err and "> bound" in err
