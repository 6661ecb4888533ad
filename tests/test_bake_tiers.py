"""``bake --tiers`` (issue 16 items 2 and 4): the per-face classes are decided in the bake
(:func:`meshtool.bake.core.decide_tiers`), written into every output (PLY ``tier``, split glTF
primitives per class, portable ``_TIER``, the ``meshtool_tier`` feature IDs, USD
``meshtool:tier``), read back with independent readers (plyfile, pygltflib, pxr), checked by
``meshtool verify``, compared on reruns, and reported per LOD level.

Hand-made faces (tests/tiered_assets.py): the corner normals of face k are tilted so that its
exact bound is ``BOUNDS[k]``; at the budget 0.005 with the criterion ``bound`` they are
none / newton / taylor / exact (the numbers in tests/test_render_tiers.py).
"""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import plyfile
import pygltflib
import pytest
from click.testing import CliRunner

import meshtool
from meshtool.bake import bake, save
from meshtool.bake.core import tiers_within
from meshtool.cli.bake import command as bake_command
from meshtool.errors import BadParameterError
from meshtool.kernels.tiers import method_error
from meshtool.render import render_views
from meshtool.render.tiers import face_tiers, read_baked_tiers
from meshtool.verify import verify

from tiered_assets import cone_face_mesh

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO / "data" / "default.ply"
JS = REPO / "tests" / "js"
BOUNDS = (0.004, 0.05, 0.1, 0.3)
THREE = ("none", "newton", "exact")
ALL = ("none", "newton", "taylor", "exact")


@pytest.fixture(scope="module")
def cones():
    return cone_face_mesh(BOUNDS)


@pytest.fixture(scope="module")
def default_bake():
    return bake(meshtool.load(DEFAULT), tiers=THREE)


# ----------------------------------------------------------------------------- deciding
def test_hand_made_faces_get_the_cheapest_class_that_fits(cones):
    r = bake(cones, criterion="bound", tiers=ALL)
    assert r.tier.tolist() == [0, 1, 2, 3] and r.tier_methods == ALL
    assert bake(cones, criterion="bound", tiers=THREE).tier.tolist() == [0, 1, 2, 2]
    assert bake(cones, criterion="bound", tiers=("newton", "exact")).tier.tolist() == [0, 0, 1, 1]
    # normalize = class other than none; without none every face normalizes
    np.testing.assert_array_equal(r.normalize, r.tier != 0)
    assert bake(cones, criterion="bound", tiers=("newton", "exact")).normalize.all()
    assert r.stats.faces_tier == {"none": 1, "newton": 1, "taylor": 1, "exact": 1}
    assert r.params.to_json()["tiers"] == list(ALL)
    assert "tiers" not in bake(cones).params.to_json()          # records before tiers: equal


def test_render_computes_the_bakes_classes(cones, default_bake):
    """One truth: render --method tiered --flags compute classes are the bake's, for the
    criterion the render is given."""
    for crit in ("eta", "bound"):
        want = bake(cones, criterion=crit, tiers=ALL).tier
        np.testing.assert_array_equal(face_tiers(cones, criterion=crit).tier, want)
    m = meshtool.load(DEFAULT)
    np.testing.assert_array_equal(face_tiers(m, methods=THREE, criterion="eta").tier,
                                  default_bake.tier)
    rr = render_views(cones, size=(64, 16), methods=("exact", "tiered"), criterion="bound")
    np.testing.assert_array_equal(rr.tiers.tier, bake(cones, criterion="bound", tiers=ALL).tier)


def test_classes_are_monotone_in_the_bound():
    rng = np.random.default_rng(16)
    b = np.sort(np.concatenate([rng.uniform(0, 0.4, 4000), [0.005, 0.0050001, 0.058, 1.0]]))
    for t in (0.001, 0.005, 0.02):
        for methods in (ALL, THREE, ("newton", "taylor", "exact")):
            tier = tiers_within(b, None, b > t, methods=methods, threshold=t)
            assert np.all(np.diff(tier.astype(int)) >= 0), (t, methods)
            # and each class's proven error is within the budget (none: where skipping)
            for k, m in enumerate(methods):
                sel = tier == k
                assert np.all(method_error(m, b[sel]) <= t + 1e-15), (t, m)


def test_bad_tiers_are_usage_errors(tmp_path):
    for bad in (("none", "bogus", "exact"), ("exact", "none"), ("none", "newton"), ()):
        with pytest.raises(BadParameterError):
            bake(cone_face_mesh((0.01,)), tiers=bad)
    for text, word in (("none,bogus,exact", "bogus"), ("exact,none", "cheapest first"),
                       ("none,newton", "exact")):
        res = CliRunner().invoke(bake_command, [str(DEFAULT), "-o", str(tmp_path / "o"),
                                                "--tiers", text, "-j", "1"])
        assert res.exit_code == 2 and "--tiers" in res.output and word in res.output, res.output
    assert not (tmp_path / "o").exists()


def test_none_exact_keeps_the_binary_flags_bit_for_bit(shared_meshes, tmp_path):
    files = [DEFAULT, shared_meshes / "gltf" / "Fox-glTF-Binary" / "Fox.glb",
             shared_meshes / "gltf" / "SheenChair-glTF" / "SheenChair.gltf"]
    files += sorted((shared_meshes / "ply").glob("*.ply"))[:1]
    for src in files:
        if not src.is_file():
            continue
        m = meshtool.load(src)
        plain, tiered = bake(m), bake(m, tiers=("none", "exact"))
        np.testing.assert_array_equal(tiered.normalize, plain.normalize, err_msg=src.name)
        np.testing.assert_array_equal(tiered.tier == 1, plain.normalize, err_msg=src.name)
        a = save(plain, tmp_path / f"{src.stem}_a.ply")
        b = save(tiered, tmp_path / f"{src.stem}_b.ply")
        assert a.flags_sha256 == b.flags_sha256, src.name       # the PLY's flags as written


# ----------------------------------------------------------------------------- writing
def _ply(path):
    ply = plyfile.PlyData.read(str(path))
    rec = json.loads("".join(c[len("meshtool "):] for c in ply.comments
                             if c.startswith("meshtool ")))
    return ply, rec


def test_ply_holds_the_class_as_uchar_with_the_method_names(default_bake, tmp_path):
    out = save(default_bake, tmp_path / "d.ply").path
    ply, rec = _ply(out)
    face = ply["face"].data
    assert face.dtype["tier"] == np.dtype("u1")
    np.testing.assert_array_equal(face["tier"], default_bake.tier)
    np.testing.assert_array_equal(face["normalize"] != 0, face["tier"] != 0)
    assert rec["tiers"] == list(THREE) and rec["parameters"]["tiers"] == list(THREE)
    assert rec["stats"]["faces_tier"] == default_bake.stats.faces_tier
    assert default_bake.stats.faces_tier["newton"] > 0      # the test sees every class
    back = read_baked_tiers(out, meshtool.load(out))
    np.testing.assert_array_equal(back.tier, default_bake.tier)


def _acc(g: pygltflib.GLTF2, i: int) -> np.ndarray:
    a = g.accessors[i]
    v = g.bufferViews[a.bufferView]
    blob = g.binary_blob()
    dt = {5126: "<f4", 5125: "<u4", 5123: "<u2", 5121: "u1"}[a.componentType]
    w = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[a.type]
    start = (v.byteOffset or 0) + (a.byteOffset or 0)
    stride = v.byteStride or np.dtype(dt).itemsize * w
    raw = np.frombuffer(blob, dtype=np.uint8, count=stride * (a.count - 1)
                        + np.dtype(dt).itemsize * w, offset=start)
    rows = np.lib.stride_tricks.as_strided(raw, (a.count, np.dtype(dt).itemsize * w),
                                           (stride, 1))
    return np.ascontiguousarray(rows).view(dt).reshape(a.count, w)


def _split_classes(path):
    """Source-order classes of every split primitive group, from the file alone: the mesh's
    face_order over the primitives in file order, each primitive's extras.meshtool.tier."""
    g = pygltflib.GLTF2().load(str(path))
    out = []
    for mesh in g.meshes:
        mt = mesh.extras["meshtool"]
        names = []
        for p in mesh.primitives:
            pm = p.extras["meshtool"]
            names += [pm["tier"]] * pm["faces"]
            assert pm["normalize"] == (pm["tier"] != "none")
            assert g.materials[p.material].extras.get("meshtool", {}).get(
                "tier") == (None if pm["tier"] == "none" else pm["tier"])
        (rec,) = mt["primitives"]
        order = np.frombuffer(base64.b64decode(rec["face_order"]), "<u4")
        cls = np.empty(len(order), dtype=object)
        cls[order] = names
        out.append(cls)
    return g, np.concatenate(out)


def test_split_glb_has_one_primitive_per_class(default_bake, tmp_path):
    out = save(default_bake, tmp_path / "d.glb").path
    g, cls = _split_classes(out)
    np.testing.assert_array_equal(cls, np.asarray(THREE, dtype=object)[default_bake.tier])
    prims = g.meshes[0].primitives
    assert [p.extras["meshtool"]["tier"] for p in prims] == ["exact", "newton", "none"]
    assert len({p.material for p in prims}) == 3             # a clone per normalize class


def test_portable_and_features_carry_the_class_per_face(default_bake, tmp_path):
    want = default_bake.tier
    g = pygltflib.GLTF2().load(str(save(default_bake, tmp_path / "p.glb",
                                        gltf_layout="portable").path))
    (p,) = g.meshes[0].primitives
    tier = _acc(g, p.attributes._TIER).reshape(-1, 3)
    assert (tier == tier[:, :1]).all()
    np.testing.assert_array_equal(tier[:, 0], want)
    assert p.extras["meshtool"]["tiers"] == list(THREE)
    g = pygltflib.GLTF2().load(str(save(default_bake, tmp_path / "f.glb",
                                        gltf_layout="features").path))
    (p,) = g.meshes[0].primitives
    sets = {s["label"]: s for s in p.extensions["EXT_mesh_features"]["featureIds"]}
    assert sets["meshtool_tier"]["featureCount"] == 3 and sets["meshtool_normalize"][
        "featureCount"] == 2
    ids = _acc(g, getattr(p.attributes, f"_FEATURE_ID_{sets['meshtool_tier']['attribute']}"))
    flag = _acc(g, getattr(p.attributes, f"_FEATURE_ID_{sets['meshtool_normalize']['attribute']}"))
    tris = _acc(g, p.indices).reshape(-1, 3)
    face_ids, face_flag = ids.ravel()[tris], flag.ravel()[tris]
    assert (face_ids == face_ids[:, :1]).all() and (face_flag == face_flag[:, :1]).all()
    # the file's faces are the source faces in order (one primitive, vertices split only)
    np.testing.assert_array_equal(face_ids[:, 0], want)
    np.testing.assert_array_equal(face_flag[:, 0], want != 0)


def test_gltf_asset_split_per_class_and_validator_clean(shared_meshes, tmp_path):
    from test_gltf_write import _codes, validate
    src = shared_meshes / "gltf" / "SheenChair-glTF" / "SheenChair.gltf"
    r = bake(meshtool.load(src), tiers=ALL, criterion="bound", threshold=0.005)
    assert len(set(r.tier.tolist())) >= 3, r.stats.faces_tier
    outs = {lay: save(r, tmp_path / lay / "c.glb", gltf_layout=lay).path
            for lay in ("split", "portable", "features")}
    outs["ply"] = save(r, tmp_path / "c.ply").path
    reports = validate([src] + [outs[k] for k in ("split", "portable", "features")])
    for lay in ("split", "portable", "features"):      # no error, no code the input lacks
        rep = reports[str(outs[lay])]
        assert rep["fatal"] is None and rep["numErrors"] == 0, (lay, rep["messages"][:5])
        assert _codes(rep) <= _codes(reports[str(src)]), (lay, rep["messages"][:5])
    _, cls = _split_classes(outs["split"])
    np.testing.assert_array_equal(cls, np.asarray(ALL, dtype=object)[r.tier])
    for path in outs.values():                   # verify reads the classes of every layout
        v = verify(path)
        assert v.safe and v.faces_tier == r.stats.faces_tier, (path, v)
    # every material of the input is kept, plus one clone per normalize class in use
    g = pygltflib.GLTF2().load(str(outs["split"]))
    src_mats = json.loads(src.read_text())["materials"]
    assert [m.name for m in g.materials[:len(src_mats)]] == [m["name"] for m in src_mats]


def test_usd_family_tier_is_a_valid_partition(default_bake, tmp_path):
    from usd_checks import assert_usd_clean, require_usd
    Usd, UsdGeom = require_usd()[:2]
    out = save(default_bake, tmp_path / "d.usda").path
    assert_usd_clean(out)
    stage = Usd.Stage.Open(str(out))
    (mesh,) = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    img = UsdGeom.Imageable(mesh)
    assert UsdGeom.Subset.ValidateFamily(img, "face", "meshtool:tier")[0]
    assert UsdGeom.Subset.ValidateFamily(img, "face", "meshtool:normalize")[0]
    subsets = {s.GetPrim().GetName(): np.asarray(s.GetIndicesAttr().Get(), dtype=int)
               for s in UsdGeom.Subset.GetGeomSubsets(img, "face", "meshtool:tier")}
    assert set(subsets) == set(THREE)            # classes in use, named by method
    for k, name in enumerate(THREE):
        np.testing.assert_array_equal(subsets[name], np.flatnonzero(default_bake.tier == k))
    pv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("meshtool:tier")
    assert pv.GetInterpolation() == "uniform"
    np.testing.assert_array_equal(np.asarray(pv.Get()), default_bake.tier)
    v = verify(out)
    assert v.safe and v.faces_tier == default_bake.stats.faces_tier


# ----------------------------------------------------------------------------- verify
def test_verify_finds_an_injected_wrong_class(default_bake, tmp_path):
    out = save(default_bake, tmp_path / "d.ply").path
    ply, rec = _ply(out)
    face = ply["face"].data
    b = np.asarray(default_bake.bound)
    # the worst newton face made none, the worst exact face made newton
    newton = np.flatnonzero(default_bake.tier == 1)
    exact = np.flatnonzero((default_bake.tier == 2) & np.isfinite(b))
    worst_n, worst_e = newton[np.argmax(b[newton])], exact[np.argmax(b[exact])]
    assert method_error("newton", b[worst_e]) > 0.005 and b[worst_n] > 0.005
    face["tier"][worst_n] = 0
    face["tier"][worst_e] = 1
    bad = tmp_path / "bad.ply"
    ply.write(str(bad))
    v = verify(bad)
    assert v.unsafe == 2 and not v.safe
    assert v.unsafe_tier == {"none": 1, "newton": 1, "exact": 0}
    assert v.to_json()["unsafe_tier"]["newton"] == 1
    assert verify(out).unsafe == 0


def test_verify_finds_a_wrong_class_in_a_split_glb(default_bake, tmp_path):
    out = save(default_bake, tmp_path / "d.glb").path
    g = pygltflib.GLTF2().load(str(out))
    for p in g.meshes[0].primitives:             # the exact faces claim newton
        if p.extras["meshtool"]["tier"] == "exact":
            p.extras["meshtool"]["tier"] = "newton"
    bad = tmp_path / "bad.glb"
    g.save(str(bad))
    v = verify(bad)
    n_exact = default_bake.stats.faces_tier["exact"]
    b = np.asarray(default_bake.bound)[default_bake.tier == 2]
    assert v.unsafe == int(np.count_nonzero(~(method_error("newton", b) <= 0.005)))
    assert v.unsafe >= 1 and v.faces_tier["newton"] == default_bake.stats.faces_tier[
        "newton"] + n_exact


def test_verify_reads_classes_after_gltfpack_ke(default_bake, tmp_path):
    """gltfpack -ke keeps the split primitives' extras: verify reads the classes there and
    rechecks each against gltfpack's 8-bit normals. A bake for those normals
    (normal_bits=8) stays safe; one for float32 normals does not, and verify says which
    classes break."""
    gltfpack = JS / "node_modules" / ".bin" / "gltfpack"
    if not gltfpack.exists():
        pytest.skip("gltfpack is not installed in tests/js/node_modules (cd tests/js && npm ci)")
    m = meshtool.load(DEFAULT)
    for bits, r in ((None, default_bake), (8, bake(m, tiers=THREE, normal_bits=8))):
        src = save(r, tmp_path / f"d{bits}.glb").path
        dst = tmp_path / f"packed{bits}.glb"
        run = subprocess.run([str(gltfpack), "-i", str(src), "-o", str(dst), "-ke"],
                             capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr
        v = verify(dst)
        assert v.layouts == ("split",) and v.missing == 0
        assert v.faces_tier == r.stats.faces_tier
        # none-class faces are the skip faces: each unsafe face is counted once
        assert v.unsafe == sum(v.unsafe_tier.values())
        if bits == 8:
            assert v.safe, v
        else:
            assert v.unsafe_tier["none"] > 0 and v.unsafe_tier["exact"] == 0


# ----------------------------------------------------------------------------- batch
def test_resume_tells_a_tiers_bake_from_a_binary_one(tmp_path):
    out = tmp_path / "out"
    (a,) = meshtool.bake_files([DEFAULT], out, jobs=1, tiers=THREE)
    assert a.status == "baked" and a.faces_tier["newton"] > 0
    (b,) = meshtool.bake_files([DEFAULT], out, jobs=1, tiers=THREE)
    assert b.status == "up to date" and b.faces_tier == a.faces_tier
    (c,) = meshtool.bake_files([DEFAULT], out, jobs=1)
    assert c.status == "baked" and "tiers" in c.reason and c.faces_tier is None
    (d,) = meshtool.bake_files([DEFAULT], out, jobs=1, tiers=THREE)
    assert d.status == "baked" and "tiers" in d.reason
    (e,) = meshtool.bake_files([DEFAULT], out, jobs=1, tiers=("none", "exact"))
    assert e.status == "baked"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["files"][0]["faces_tier"] == e.faces_tier


def test_cli_prints_the_class_shares(tmp_path):
    res = CliRunner().invoke(bake_command, [str(DEFAULT), "-o", str(tmp_path / "o"),
                                            "--tiers", "none,newton,exact", "-j", "1"])
    assert res.exit_code == 0, res.output
    r = bake(meshtool.load(DEFAULT), tiers=THREE)
    shares = "  ".join(f"{m} {100 * v:.1f}%" for m, v in r.stats.tier_shares.items())
    assert "classes" in res.output and shares.replace("  ", " ") in res.output, res.output
    ply, _ = _ply(tmp_path / "o" / "default.ply")
    np.testing.assert_array_equal(ply["face"]["tier"], r.tier)


def test_render_tiered_with_baked_classes_keeps_its_per_class_bound(shared_meshes, tmp_path):
    for src in [DEFAULT, shared_meshes / "gltf" / "SheenChair-glTF" / "SheenChair.gltf"]:
        if not src.is_file():
            continue
        r = bake(meshtool.load(src), tiers=ALL)
        out = save(r, tmp_path / f"{src.stem}.ply").path
        m = meshtool.load(out, normals="file")
        tiers = read_baked_tiers(out, m)
        rr = render_views(m, tiers=tiers, size=(96, 96), methods=("exact", "tiered"))
        assert rr.tier_check.ok and rr.tier_check.n_checked > 0, src.name


# ----------------------------------------------------------------------------- report
def test_lod_and_report_show_the_class_shares_per_level(default_bake, tmp_path):
    from meshtool.lod import lod_statistics
    from meshtool.report import write_report
    s = lod_statistics(DEFAULT, ratios=(0.25,), refine=(), thresholds=(0.005,),
                       criteria=("eta",), tiers=THREE)
    for lv in s.levels:
        r = lv.rate("eta", 0.005)
        assert set(r.tier_shares) == set(THREE)
        assert r.tier_shares["none"] == pytest.approx(r.skip_rate, abs=0)
        assert sum(r.tier_shares.values()) == pytest.approx(1.0)
    orig = next(lv for lv in s.levels if lv.kind == "original")
    assert orig.rate("eta", 0.005).tier_shares == default_bake.stats.tier_shares  # the bake's
    assert lod_statistics(DEFAULT, ratios=(), refine=(), thresholds=(0.005,),
                          criteria=("eta",)).levels[0].rates[0].tier_shares is None
    res = write_report([DEFAULT], tmp_path / "rep", ratios=(0.25,), refine=(),
                       thresholds=(0.005,), criteria=("eta", "bound"), pictures=False,
                       render=False, jobs=1, tiers=THREE)
    doc = json.loads(res.json_path.read_text())
    assert doc["parameters"]["tiers"] == list(THREE)
    page = res.html_path.read_text()
    for j, lv in enumerate(doc["meshes"][0]["levels"]):
        k = next(i for i, r in enumerate(lv["rates"]) if r["criterion"] == "eta")
        for name in THREE:
            ptr = f"/meshes/0/levels/{j}/rates/{k}/tier_shares/{name}"
            value = lv["rates"][k]["tier_shares"][name]
            assert f'data-path="{ptr}" data-scale="100" data-value="{value!r}"' in page
    assert "newton eta (%)" in page
