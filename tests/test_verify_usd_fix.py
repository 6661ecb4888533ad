"""meshtool verify --fix on OpenUSD files: the flags re-decided for the geometry as stored,
everything else of the stage kept (points, normals, primvars, other subsets, transforms,
materials, layer metadata), the same encoding; read back with usd-core (pxr)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import meshtool
from meshtool.cli import main
from usd_checks import assert_usd_clean, require_usd

REPO = Path(__file__).resolve().parent.parent
DEFAULT_PLY = REPO / "data" / "default.ply"


def _tampered(tmp_path, name):
    """default.ply baked to USD (``name``'s encoding), then edited as another tool would:
    the normals of 40 corners turned by 25 degrees (their faces' skip flags become wrong),
    a custom primvar, a custom GeomSubset family, a stale subset in the flag family, a transform on the mesh's parent, layer
    metadata. Returns (path, the mesh prim path, the turned corners)."""
    Usd, UsdGeom, _, Sdf, Vt = require_usd()
    from meshtool.io.usd_write import write_usd
    from meshtool.usd_export import stage_input_from_bake
    mesh = meshtool.load(DEFAULT_PLY)
    path = tmp_path / name
    write_usd(path, stage_input_from_bake(mesh, meshtool.bake(mesh)))
    stage = Usd.Stage.Open(str(path))
    prim = next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    m = UsdGeom.Mesh(prim)
    nrm = np.asarray(m.GetNormalsAttr().Get(), np.float64)
    assert m.GetNormalsInterpolation() == "faceVarying"     # the default crease split
    turned = np.arange(0, len(nrm), len(nrm) // 40)             # corners
    c, s = np.cos(np.radians(25)), np.sin(np.radians(25))
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    nrm[turned] = nrm[turned] @ rot.T
    m.GetNormalsAttr().Set(Vt.Vec3fArray.FromNumpy(nrm.astype(np.float32)))
    api = UsdGeom.PrimvarsAPI(m)
    api.CreatePrimvar("studio:weight", Sdf.ValueTypeNames.FloatArray,
                      UsdGeom.Tokens.vertex).Set(
        Vt.FloatArray.FromNumpy(np.linspace(0, 1, len(nrm)).astype(np.float32)))
    UsdGeom.Subset.CreateGeomSubset(m, "left", UsdGeom.Tokens.face,
                                    Vt.IntArray([0, 1, 2]), "studio:parts",
                                    UsdGeom.Tokens.nonOverlapping)
    UsdGeom.Subset.CreateGeomSubset(m, "stale", UsdGeom.Tokens.face, Vt.IntArray([0, 1]),
                                    "meshtool:normalize", UsdGeom.Tokens.partition)  # a tool's
    UsdGeom.Xformable(prim.GetParent()).AddTranslateOp().Set((1.0, 2.0, 3.0))
    layer = stage.GetRootLayer()
    layer.customLayerData = dict(layer.customLayerData, studio={"shot": "010"})
    layer.Save()
    return path, str(prim.GetPath()), turned


@pytest.mark.parametrize("name", ["d.usda", "d.usdc"])
def test_fix_rebakes_a_usd_file_keeping_the_rest(tmp_path, name):
    Usd, UsdGeom, _, Sdf, _ = require_usd()
    src, mesh_path, turned = _tampered(tmp_path, name)
    before = meshtool.verify(src)
    assert before.unsafe > 0 and before.geometry_changed is True
    src_bytes = src.read_bytes()
    rc = main(["verify", str(src), "--fix", "-o", str(tmp_path / "fixed"), "-j", "1", "-q"])
    assert rc == 0
    assert src.read_bytes() == src_bytes                     # the input is never modified
    out = tmp_path / "fixed" / name
    after = meshtool.verify(out)
    assert after.safe and after.geometry_changed is False and after.faces == before.faces
    assert after.layouts == ("usd primvar",)
    # the same encoding
    assert out.read_bytes().startswith(b"PXR-USDC") == (name.endswith("usdc"))
    a, b = Usd.Stage.Open(str(src)), Usd.Stage.Open(str(out))
    ma, mb = UsdGeom.Mesh(a.GetPrimAtPath(mesh_path)), UsdGeom.Mesh(b.GetPrimAtPath(mesh_path))
    for attr in ("GetPointsAttr", "GetNormalsAttr", "GetFaceVertexIndicesAttr",
                 "GetFaceVertexCountsAttr"):
        assert np.array_equal(np.asarray(getattr(ma, attr)().Get()),
                              np.asarray(getattr(mb, attr)().Get())), attr
    pa, pb = UsdGeom.PrimvarsAPI(ma), UsdGeom.PrimvarsAPI(mb)
    assert np.array_equal(pa.GetPrimvar("studio:weight").Get(),
                          pb.GetPrimvar("studio:weight").Get())
    assert sorted(p.GetName() for p in pa.GetPrimvars()) == \
        sorted(p.GetName() for p in pb.GetPrimvars())
    (left,) = UsdGeom.Subset.GetGeomSubsets(mb, UsdGeom.Tokens.face, "studio:parts")
    assert list(left.GetIndicesAttr().Get()) == [0, 1, 2]
    assert UsdGeom.Xformable(b.GetPrimAtPath(mesh_path).GetParent()).GetLocalTransformation() \
        == UsdGeom.Xformable(a.GetPrimAtPath(mesh_path).GetParent()).GetLocalTransformation()
    assert dict(b.GetRootLayer().customLayerData)["studio"] == {"shot": "010"}
    ok, why = UsdGeom.Subset.ValidateFamily(mb, UsdGeom.Tokens.face, "meshtool:normalize")
    assert ok, why
    assert_usd_clean(out)
    # the flags: faces touching a turned normal lost their skip where the bound says so;
    # every other face keeps the bake's flag
    old = np.asarray(pa.GetPrimvar("meshtool:normalize").Get())
    new = np.asarray(pb.GetPrimvar("meshtool:normalize").Get())
    touched = np.isin(np.arange(len(old)), turned // 3)          # triangles: 3 corners a face
    assert np.array_equal(new[~touched], old[~touched])
    assert (new[touched] >= old[touched]).all() and (new[touched] > old[touched]).sum() \
        == before.unsafe
    family = UsdGeom.Subset.GetGeomSubsets(mb, UsdGeom.Tokens.face, "meshtool:normalize")
    assert [x.GetPrim().GetName() for x in family] == ["normalize", "skip"]   # "stale" gone
    skip = family[1]
    assert sorted(skip.GetIndicesAttr().Get()) == list(np.flatnonzero(new == 0))


def test_fix_of_a_bad_usd_file_is_one_line_and_the_batch_goes_on(tmp_path, capsys):
    require_usd()
    from meshtool.verify import fix_files, verify_files
    (tmp_path / "bad.usda").write_text("#usda 1.0\n(\n")
    good, _, _ = _tampered(tmp_path, "good.usda")
    recs = verify_files([tmp_path / "bad.usda", good], jobs=1)
    res = fix_files(recs, tmp_path / "fixed", jobs=1)
    assert [r.status for r in res] == ["failed", "baked"]
    assert res[0].error.startswith(str(tmp_path / "bad.usda")) and "\n" not in res[0].error
    assert meshtool.verify(tmp_path / "fixed" / "good.usda").safe
