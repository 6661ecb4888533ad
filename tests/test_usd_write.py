"""The OpenUSD adapter on hand-drawn stages: records, writer, reader.

Every file written here is read back with usd-core's own API (``Usd.Stage.Open``,
``UsdGeom.Mesh``, ``UsdGeom.Subset``), not with meshtool's reader, except where the reader is
under test; usd-core's validators must report no error on each.

The two-triangle mesh used throughout::

    2 ----- 3        face 0 = (0, 1, 2)  eta 0.1, bound 0.05, normalize 1, material "red"
    | \\  1  |        face 1 = (1, 3, 2)  eta +inf, bound +inf, normalize 0, material "tex"
    |  0 \\  |
    0 ----- 1
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from meshtool.errors import BadFileError, BadMeshError, BadParameterError, MeshtoolError
from meshtool.io.usd_stage import (StageInput, UsdMaterial, UsdMesh, UsdPrimvar, UsdTexture,
                                   UsdXform, geometry_checksum)
from usd_checks import assert_usd_clean, require_usd

POINTS = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=np.float64)
NORMALS = np.array([[0, 0, 1], [0.1, 0, 0.995], [0, 0.1, 0.995], [0, 0, 1]])
PNG = b"\x89PNG\r\n\x1a\n meshtool test image"


def quad(**kw) -> UsdMesh:
    args = dict(name="quad mesh", points=POINTS, face_vertex_counts=[3, 3],
                face_vertex_indices=[0, 1, 2, 1, 3, 2], normals=NORMALS,
                face_eta=[0.1, math.inf], face_bound=[0.05, math.inf],
                face_normalize=[True, False],
                primvars=(UsdPrimvar("st", POINTS[:, :2], "vertex", "texcoord"),
                          UsdPrimvar("displayColor", np.full((4, 3), 0.5), "vertex", "color"),
                          UsdPrimvar("temperature", np.array([1.5, 2.5]), "uniform")),
                face_material=[0, 1], record={"source": {"node": 3}})
    args.update(kw)
    return UsdMesh(**args)


def stage(mesh=None, **kw) -> StageInput:
    args = dict(name="default", children=(
        UsdXform("node 1", np.diag([2.0, 2.0, 2.0, 1.0]) + np.eye(4)[:, [3]] @ [[0, 0, 0, 0]],
                 (mesh or quad(),)),),
        materials=(UsdMaterial("red", (1, 0, 0), roughness=0.5, metallic=0.25),
                   UsdMaterial("tex", diffuse_texture=UsdTexture("t.png", data=PNG))),
        record={"schema": "meshtool/1", "parameters": {"threshold": 0.005, "scene": None},
                "stats": {"faces": 2}},
        dropped=("2 animations",))
    args.update(kw)
    return StageInput(**args)


@pytest.fixture(scope="module")
def pxr():
    return require_usd()


def write(tmp_path, si=None, name="out.usda", **kw):
    from meshtool.io.usd_write import write_usd
    return write_usd(tmp_path / name, si or stage(), **kw)


_OPEN = []


def mesh_prim(stage_, UsdGeom):
    """The stage's one mesh (the stage is kept open: a prim of a closed stage is invalid)."""
    _OPEN[:] = [stage_]
    (prim,) = [p for p in stage_.Traverse() if p.IsA(UsdGeom.Mesh)]
    return UsdGeom.Mesh(prim)


# ---------------------------------------------------------------------------- the records

@pytest.mark.parametrize("indices, message", [
    ([0, 1, 2, 1, 3, -1], "1 face vertex indices out of range [0, 4)"),
    ([0, 1, 2, 1, 3, 4], "1 face vertex indices out of range [0, 4)"),
    ([0, 1, 2, 1, 3], "face vertex counts add up to 6, but there are 5 face vertex indices"),
])
def test_mesh_record_rejects_bad_indices(indices, message):
    with pytest.raises(BadMeshError, match=message.replace("[", r"\[").replace(")", r"\)")):
        quad(face_vertex_indices=indices)
    quad(face_vertex_indices=[0, 1, 2, 1, 3, 3])          # V - 1 is fine


def test_mesh_record_rejects_bad_arrays():
    with pytest.raises(BadMeshError, match="faces have fewer than 3 corners"):
        quad(face_vertex_counts=[2, 4])
    with pytest.raises(BadMeshError, match=r"face_normalize must have shape \(2,\)"):
        quad(face_normalize=[True])
    with pytest.raises(BadMeshError, match="face_normalize must hold only 0 and 1"):
        quad(face_normalize=[np.nan, 0.0])
    with pytest.raises(BadMeshError, match=r"normals must be \(V, 3\) = \(4, 3\) per vertex or "
                                           r"\(C, 3\) = \(6, 3\) per corner, got \(5, 3\)"):
        quad(normals=np.ones((5, 3)))
    with pytest.raises(BadMeshError, match="primvar st .vertex. needs 4 values, got 3"):
        quad(primvars=(UsdPrimvar("st", POINTS[:3, :2], "vertex", "texcoord"),))
    with pytest.raises(BadParameterError, match="repeated or reserved"):
        quad(primvars=(UsdPrimvar("meshtool:eta", np.zeros(2), "uniform"),))
    with pytest.raises(BadParameterError, match="interpolation 'varyingish'"):
        UsdPrimvar("x", np.zeros(4), "varyingish")
    with pytest.raises(BadMeshError, match="role color needs"):
        UsdPrimvar("displayColor", np.zeros((4, 3), dtype=np.int32), "vertex", "color")
    with pytest.raises(BadMeshError, match="face_tier values must index tier_names"):
        quad(face_tier=[0, 2], tier_names=("none", "exact"))


def test_stage_record_rejects_bad_references():
    with pytest.raises(BadParameterError, match="material index 2 is not one of the 2"):
        stage(quad(face_material=[0, 2]))
    with pytest.raises(BadParameterError, match="inside the output folder"):
        UsdTexture("../t.png", data=PNG)
    with pytest.raises(BadParameterError, match="exactly one of source and data"):
        UsdTexture("t.png")
    with pytest.raises(BadParameterError, match="matrix must be a finite 4 x 4"):
        UsdXform("n", np.eye(3))
    with pytest.raises(BadParameterError, match="up_axis"):
        stage(up_axis="X")


def test_geometry_checksum_covers_every_stored_bit():
    base = geometry_checksum(POINTS, [3, 3], [0, 1, 2, 1, 3, 2], NORMALS, "vertex")
    assert base == geometry_checksum(POINTS.astype(np.float32), np.array([3, 3], np.int64),
                                     [0, 1, 2, 1, 3, 2], NORMALS.astype(np.float32), "vertex")
    n = NORMALS.astype(np.float32)
    n.view(np.uint32)[1, 2] ^= 1                         # one bit of one float32 normal
    p = POINTS.astype(np.float32)
    p[3, 0] = np.nextafter(p[3, 0], np.float32(2))
    for other in (geometry_checksum(POINTS, [3, 3], [0, 1, 2, 1, 3, 2], n, "vertex"),
                  geometry_checksum(p, [3, 3], [0, 1, 2, 1, 3, 2], NORMALS, "vertex"),
                  geometry_checksum(POINTS, [3, 3], [0, 2, 1, 1, 3, 2], NORMALS, "vertex"),
                  geometry_checksum(POINTS, [3, 3], [0, 1, 2, 1, 3, 2], NORMALS, "faceVarying"),
                  geometry_checksum(POINTS, [3, 3], [0, 1, 2, 1, 3, 2])):
        assert other != base


# ---------------------------------------------------------------------------- the writer

@pytest.mark.parametrize("name, fmt, magic", [("out.usda", None, b"#usda 1.0"),
                                              ("out.usdc", None, b"PXR-USDC"),
                                              ("out.usd", None, b"PXR-USDC"),
                                              ("out.usd", "usda", b"#usda 1.0"),
                                              ("out.usd", "usd", b"PXR-USDC")])
def test_encoding_follows_format_and_extension(tmp_path, pxr, name, fmt, magic):
    report = write(tmp_path, name=name, fmt=fmt)
    assert report.path.read_bytes().startswith(magic)
    assert report.format == ("usda" if magic.startswith(b"#") else "usdc")


def test_format_must_match_extension(tmp_path, pxr):
    with pytest.raises(BadParameterError, match="format usdc does not match the extension .usda"):
        write(tmp_path, name="a.usda", fmt="usdc")
    with pytest.raises(BadParameterError, match="needs the extension .usd, .usda or .usdc"):
        write(tmp_path, name="a.ply")
    with pytest.raises(BadParameterError, match="unknown USD format 'usdz'"):
        write(tmp_path, name="a.usd", fmt="usdz")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("name", ["out.usda", "out.usdc"])
def test_usd_core_reads_back_everything(tmp_path, pxr, name):
    Usd, UsdGeom, UsdShade, Sdf, Vt = pxr
    report = write(tmp_path, name=name)
    assert (report.meshes, report.faces, report.dropped) == (1, 2, ("2 animations",))
    s = Usd.Stage.Open(str(report.path))
    assert UsdGeom.GetStageUpAxis(s) == "Y" and UsdGeom.GetStageMetersPerUnit(s) == 1.0
    assert s.GetDefaultPrim().GetPath() == "/default"
    mesh = mesh_prim(s, UsdGeom)
    assert str(mesh.GetPath()) == "/default/node_1/quad_mesh"
    assert mesh.GetPrim().GetDisplayName() == "quad mesh"
    np.testing.assert_array_equal(np.array(mesh.GetPointsAttr().Get()), POINTS)
    assert list(mesh.GetFaceVertexCountsAttr().Get()) == [3, 3]
    assert list(mesh.GetFaceVertexIndicesAttr().Get()) == [0, 1, 2, 1, 3, 2]
    np.testing.assert_array_equal(np.array(mesh.GetNormalsAttr().Get()),
                                  NORMALS.astype(np.float32))
    assert mesh.GetNormalsInterpolation() == "vertex"
    assert mesh.GetSubdivisionSchemeAttr().Get() == "none"
    np.testing.assert_array_equal(np.array(mesh.GetExtentAttr().Get()), [[0, 0, 0], [1, 1, 0]])
    world = np.array(UsdGeom.Xformable(mesh).ComputeLocalToWorldTransform(0)).T
    np.testing.assert_array_equal(world, np.diag([2.0, 2, 2, 1]))
    api = UsdGeom.PrimvarsAPI(mesh)
    expect = {"meshtool:eta": ("float[]", "uniform", [0.1, math.inf]),
              "meshtool:bound": ("float[]", "uniform", [0.05, math.inf]),
              "meshtool:normalize": ("int[]", "uniform", [1, 0]),
              "st": ("texCoord2f[]", "vertex", POINTS[:, :2]),
              "displayColor": ("color3f[]", "vertex", np.full((4, 3), 0.5)),
              "temperature": ("float[]", "uniform", [1.5, 2.5])}
    for pname, (type_name, interp, values) in expect.items():
        pv = api.GetPrimvar(pname)
        assert (str(pv.GetTypeName()), pv.GetInterpolation()) == (type_name, interp), pname
        np.testing.assert_allclose(np.array(pv.Get()), np.asarray(values, dtype=np.float32))
    subsets = {s_.GetPrim().GetName(): list(s_.GetIndicesAttr().Get())
               for s_ in UsdGeom.Subset.GetGeomSubsets(mesh, "face", "meshtool:normalize")}
    assert subsets == {"normalize": [0], "skip": [1]}
    assert UsdGeom.Subset.GetFamilyType(mesh, "meshtool:normalize") == "partition"
    assert UsdGeom.Subset.ValidateFamily(mesh, "face", "meshtool:normalize") == (True, "")
    bound = {}
    for sub in UsdShade.MaterialBindingAPI(mesh).GetMaterialBindSubsets():
        bound[sub.GetPrim().GetName()] = (
            list(sub.GetIndicesAttr().Get()),
            str(UsdShade.MaterialBindingAPI(sub.GetPrim()).ComputeBoundMaterial()[0].GetPath()))
    assert bound == {"red": ([0], "/default/Looks/red"), "tex": ([1], "/default/Looks/tex")}
    assert UsdGeom.Subset.ValidateFamily(mesh, "face", "materialBind") == (True, "")
    red = UsdShade.Shader(s.GetPrimAtPath("/default/Looks/red/PreviewSurface"))
    assert red.GetIdAttr().Get() == "UsdPreviewSurface"
    assert tuple(red.GetInput("diffuseColor").Get()) == (1, 0, 0)
    assert (red.GetInput("roughness").Get(), red.GetInput("metallic").Get()) == (0.5, 0.25)
    tex = UsdShade.Shader(s.GetPrimAtPath("/default/Looks/tex/diffuseTexture"))
    assert tex.GetInput("file").Get().path == "./t.png"
    assert (tmp_path / "t.png").read_bytes() == PNG
    reader = UsdShade.Shader(s.GetPrimAtPath("/default/Looks/tex/stReader"))
    assert reader.GetInput("varname").Get() == "st"
    layer_record = dict(s.GetRootLayer().customLayerData["meshtool"])
    assert layer_record["schema"] == "meshtool/1" and list(layer_record["dropped"]) == [
        "2 animations"]
    assert "scene" not in layer_record["parameters"]          # JSON null: listed in nulls
    assert list(layer_record["nulls"]) == ["parameters/scene"]
    rec = dict(mesh.GetPrim().GetCustomDataByKey("meshtool"))
    assert (rec["faces"], rec["faces_normalize"], rec["faces_skip"]) == (2, 1, 1)
    assert rec["source"] == {"node": 3}
    assert rec["checksum"] == geometry_checksum(POINTS, [3, 3], [0, 1, 2, 1, 3, 2], NORMALS,
                                                "vertex")
    assert_usd_clean(report.path)


def test_per_corner_normals_are_face_varying(tmp_path, pxr):
    Usd, UsdGeom = pxr[:2]
    corners = np.repeat(NORMALS[:2], 3, axis=0)
    report = write(tmp_path, stage(quad(normals=corners)))
    mesh = mesh_prim(Usd.Stage.Open(str(report.path)), UsdGeom)
    assert mesh.GetNormalsInterpolation() == "faceVarying"
    np.testing.assert_array_equal(np.array(mesh.GetNormalsAttr().Get()),
                                  corners.astype(np.float32))


def test_a_partition_with_an_empty_member_is_valid(tmp_path, pxr):
    """All faces skip: the "normalize" subset is written empty, and usd-core's ValidateFamily
    (and the SubsetFamilies validator) accept a partition with an empty member; readers find
    both subsets whatever the flags."""
    Usd, UsdGeom = pxr[:2]
    report = write(tmp_path, stage(quad(face_normalize=[False, False], face_material=None,
                                        material=0)))
    mesh = mesh_prim(Usd.Stage.Open(str(report.path)), UsdGeom)
    subsets = {s.GetPrim().GetName(): list(s.GetIndicesAttr().Get())
               for s in UsdGeom.Subset.GetGeomSubsets(mesh, "face", "meshtool:normalize")}
    assert subsets == {"normalize": [], "skip": [0, 1]}
    assert UsdGeom.Subset.ValidateFamily(mesh, "face", "meshtool:normalize") == (True, "")
    assert_usd_clean(report.path)


def test_tiers_highlight_and_extra_primvars(tmp_path, pxr):
    Usd, UsdGeom = pxr[:2]
    m = quad(face_highlight=[False, True], face_tier=[2, 0], tier_names=("none", "newton",
                                                                           "exact"),
             primvars=(UsdPrimvar("ids", np.array([7, 8, 9, 10], np.int64), "vertex"),
                       UsdPrimvar("wide", np.arange(12.0).reshape(2, 6), "uniform"),
                       UsdPrimvar("flag", np.array([True, False]), "uniform"),
                       UsdPrimvar("byte", np.array([1, 2, 3, 4, 5, 6], np.uint8),
                                  "faceVarying")))
    report = write(tmp_path, stage(m))
    mesh = mesh_prim(Usd.Stage.Open(str(report.path)), UsdGeom)
    api = UsdGeom.PrimvarsAPI(mesh)
    assert list(api.GetPrimvar("meshtool:highlight").Get()) == [0, 1]
    assert list(api.GetPrimvar("meshtool:tier").Get()) == [2, 0]
    tiers = {s.GetPrim().GetName(): list(s.GetIndicesAttr().Get())
             for s in UsdGeom.Subset.GetGeomSubsets(mesh, "face", "meshtool:tier")}
    assert tiers == {"none": [1], "exact": [0]}          # the classes in use (docs/schema.md)
    assert UsdGeom.Subset.ValidateFamily(mesh, "face", "meshtool:tier") == (True, "")
    assert str(api.GetPrimvar("ids").GetTypeName()) == "int64[]"
    wide = api.GetPrimvar("wide")
    assert (str(wide.GetTypeName()), wide.GetElementSize()) == ("float[]", 6)
    assert list(wide.Get()) == list(range(12))
    assert str(api.GetPrimvar("flag").GetTypeName()) == "bool[]"
    assert (str(api.GetPrimvar("byte").GetTypeName()), api.GetPrimvar("byte").GetInterpolation()
            ) == ("uchar[]", "faceVarying")
    assert_usd_clean(report.path)


def test_subset_and_prim_names_never_collide(tmp_path, pxr):
    """A material named like a flag subset, two siblings with one name, names that are not
    identifiers: every prim gets a valid unique name and keeps its own as displayName."""
    Usd, UsdGeom = pxr[:2]
    si = stage(quad(), children=(UsdXform("Looks", children=(quad(),)),
                                 UsdXform("2 nodes", children=(quad(name="m"),)),
                                 UsdXform("2 nodes", children=(quad(name="m"),))),
               materials=(UsdMaterial("normalize"), UsdMaterial("skip")))
    report = write(tmp_path, si)
    s = Usd.Stage.Open(str(report.path))
    paths = sorted(str(p.GetPath()) for p in s.Traverse() if p.IsA(UsdGeom.Mesh))
    assert paths == ["/default/Looks/quad_mesh", "/default/_2_nodes/m", "/default/_2_nodes_1/m"]
    assert s.GetPrimAtPath("/default/Looks_1/normalize").IsValid()
    mesh = UsdGeom.Mesh(s.GetPrimAtPath("/default/Looks/quad_mesh"))
    names = sorted(c.GetName() for c in mesh.GetPrim().GetChildren())
    assert names == ["normalize", "normalize_1", "skip", "skip_1"]
    assert UsdGeom.Subset.ValidateFamily(mesh, "face", "meshtool:normalize") == (True, "")
    assert s.GetPrimAtPath("/default/_2_nodes_1").GetDisplayName() == "2 nodes"
    assert_usd_clean(report.path)


def test_float32_overflow_is_infinity(tmp_path, pxr):
    Usd, UsdGeom = pxr[:2]
    report = write(tmp_path, stage(quad(face_eta=[1e300, 0.0])))
    mesh = mesh_prim(Usd.Stage.Open(str(report.path)), UsdGeom)
    assert list(UsdGeom.PrimvarsAPI(mesh).GetPrimvar("meshtool:eta").Get()) == [math.inf, 0.0]


# ---------------------------------------------------------------------------- writing safely

def test_the_file_names_no_temporary_path(tmp_path, pxr):
    """Exported from memory to a temporary name, then renamed: the text names neither."""
    report = write(tmp_path)
    text = report.path.read_text()
    assert "meshtool-tmp" not in text and "anon:" not in text and str(tmp_path) not in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.usda", "t.png"]


def test_failed_export_leaves_the_old_file_and_no_temporary(tmp_path, pxr, monkeypatch):
    from pxr import Sdf
    out = tmp_path / "out.usdc"
    out.write_bytes(b"old")
    monkeypatch.setattr(Sdf.Layer, "Export", lambda self, *a, **k: False)
    with pytest.raises(MeshtoolError, match="usd-core could not export the stage") as err:
        write(tmp_path, name="out.usdc")
    assert str(out) in str(err.value)
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.usdc", "t.png"]


def test_texture_files_never_overwrite_other_content(tmp_path, pxr):
    (tmp_path / "t.png").write_bytes(PNG)              # identical: fine
    write(tmp_path)
    (tmp_path / "t.png").write_bytes(b"another image")
    with pytest.raises(BadParameterError, match="t.png exists with other content"):
        write(tmp_path, name="second.usda")
    assert not (tmp_path / "second.usda").exists()
    assert (tmp_path / "t.png").read_bytes() == b"another image"


def test_texture_copied_from_its_source(tmp_path, pxr):
    src = tmp_path / "in"
    src.mkdir()
    (src / "img.png").write_bytes(PNG)
    mats = (UsdMaterial("red"), UsdMaterial("tex", diffuse_texture=UsdTexture(
        "textures/img.png", source=str(src / "img.png"), wrap_s="clamp", st="st")))
    report = write(tmp_path / "out", stage(materials=mats))
    assert (tmp_path / "out" / "textures" / "img.png").read_bytes() == PNG
    assert report.textures == (tmp_path / "out" / "textures" / "img.png",)
    assert_usd_clean(report.path)
    (src / "img.png").unlink()
    with pytest.raises(BadFileError, match="texture of material 'tex' cannot be read"):
        write(tmp_path / "again", stage(materials=mats))


def test_without_usd_core_the_error_says_what_to_install(tmp_path, monkeypatch):
    from meshtool.io import usd_read, usd_write
    monkeypatch.setitem(sys.modules, "pxr", None)
    with pytest.raises(MeshtoolError, match=r"install meshtool\[usd\]"):
        usd_write.write_usd(tmp_path / "a.usd", stage())
    (tmp_path / "b.usda").write_text("#usda 1.0\n")
    with pytest.raises(MeshtoolError, match=r"install meshtool\[usd\]"):
        usd_read.read_usd(tmp_path / "b.usda")
    assert not (tmp_path / "a.usd").exists()


def test_importing_the_adapter_does_not_import_usd_core():
    code = ("import sys, meshtool, meshtool.io.usd_write, meshtool.io.usd_read, "
            "meshtool.usd_export; print('PXR' if 'pxr' in sys.modules else 'NONE')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "NONE"


# ---------------------------------------------------------------------------- the reader

def test_read_usd_gives_the_stored_arrays(tmp_path, pxr):
    from meshtool.io.usd_read import read_usd
    report = write(tmp_path, name="out.usdc")
    usd = read_usd(report.path)
    assert (usd.up_axis, usd.meters_per_unit, usd.default_prim) == ("Y", 1.0, "/default")
    assert usd.record["schema"] == "meshtool/1" and usd.record["dropped"] == ["2 animations"]
    (m,) = usd.meshes
    assert m.path == "/default/node_1/quad_mesh"
    np.testing.assert_array_equal(m.points, POINTS.astype(np.float32))
    np.testing.assert_array_equal(m.normals, NORMALS.astype(np.float32))
    assert m.normals.dtype == np.float32 and m.normals_interpolation == "vertex"
    assert m.face_eta.tolist() == [np.float32(0.1), math.inf]
    assert m.face_normalize.tolist() == [1, 0] and m.face_highlight is None
    assert {k: v.tolist() for k, v in m.subset_faces().items()} == {"normalize": [0],
                                                                     "skip": [1]}
    assert m.subsets["meshtool:normalize"]["valid"] is True
    assert m.material_bindings == {"red": "/default/Looks/red", "tex": "/default/Looks/tex"}
    np.testing.assert_array_equal(m.world_matrix, np.diag([2.0, 2, 2, 1]))
    assert m.primvars["temperature"].interpolation == "uniform"
    assert m.record["faces_normalize"] == 1 and m.geometry_changed is False


def test_records_come_back_exactly(tmp_path, pxr):
    """Nulls, nested dicts, lists of strings and numbers: read_usd and read_usd_record give
    the record that was written (what a rerun compares with its parameters)."""
    from meshtool.io.usd_read import read_usd, read_usd_record
    record = {"schema": "meshtool/1", "parameters": {"criterion": "eta", "threshold": 0.005,
                                                     "crease_angle_deg": None, "scene": None},
              "stats": {"faces": 2, "eta_max": None, "effects": {"rule": "none"}},
              "input": {"name": "a.ply", "size": 10, "mtime_ns": 1765950000123456789},
              "list": [1, 2], "floats": [0.5, 1], "names": ["a", "b"]}
    report = write(tmp_path, stage(record=record, dropped=()))
    assert read_usd_record(report.path) == record
    assert read_usd(report.path).record == record
    assert read_usd_record(tmp_path / "t.png") is None
    assert read_usd_record(tmp_path / "missing.usd") is None


def test_read_usd_sees_a_changed_geometry(tmp_path, pxr):
    from meshtool.io.usd_read import read_usd
    Usd, UsdGeom = pxr[:2]
    report = write(tmp_path)
    s = Usd.Stage.Open(str(report.path))
    mesh = mesh_prim(s, UsdGeom)
    pts = np.array(mesh.GetPointsAttr().Get())
    pts[3, 2] = 1e-3
    mesh.GetPointsAttr().Set(pxr[4].Vec3fArray.FromNumpy(pts))
    s.GetRootLayer().Save()
    assert read_usd(report.path).meshes[0].geometry_changed is True


def test_read_usd_of_another_tools_file(tmp_path, pxr):
    """A file meshtool did not write: indexed primvars:normals (which win over normals), a
    quad, time-sampled points, no flags and no record."""
    from meshtool.io.usd_read import read_usd
    Usd, UsdGeom, UsdShade, Sdf, Vt = pxr
    path = tmp_path / "other.usda"
    s = Usd.Stage.CreateNew(str(path))
    mesh = UsdGeom.Mesh.Define(s, "/m")
    mesh.CreatePointsAttr().Set(Vt.Vec3fArray([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]), 1.0)
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateNormalsAttr([(1, 0, 0)] * 4)
    pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("normals", Sdf.ValueTypeNames.Normal3fArray,
                                                 "faceVarying")
    pv.Set([(0, 0, 1), (0, 0.6, 0.8)])
    pv.SetIndices(Vt.IntArray([0, 1, 1, 0]))
    s.GetRootLayer().Save()
    (m,) = read_usd(path).meshes
    assert m.face_vertex_counts.tolist() == [4]
    assert m.points[2].tolist() == [1, 1, 0]
    assert m.normals_interpolation == "faceVarying"
    np.testing.assert_allclose(m.normals, [[0, 0, 1], [0, 0.6, 0.8], [0, 0.6, 0.8], [0, 0, 1]],
                               rtol=1e-7)
    assert m.face_normalize is None and m.record is None and m.geometry_changed is None
    assert m.subsets == {} and read_usd(path).record is None


def test_read_usd_bad_input_names_the_file(tmp_path, pxr):
    from meshtool.io.usd_read import read_usd
    with pytest.raises(BadFileError, match="file not found"):
        read_usd(tmp_path / "missing.usd")
    with pytest.raises(BadFileError, match="is a directory"):
        read_usd(tmp_path)
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\ndef Mesh \"m\" { int[] faceVertexCounts = [3 }\n")
    with pytest.raises(BadFileError, match="cannot open USD file") as err:
        read_usd(bad)
    assert str(err.value).startswith(str(bad))
    bad.write_bytes(b"PXR-USDC" + b"\x00" * 40)
    with pytest.raises(BadFileError, match="cannot open USD file"):
        read_usd(bad)
