"""glTF/GLB output: Khronos glTF-Validator, trimesh, unchanged content, flags from stored normals."""

from __future__ import annotations

import base64
import copy
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import shared_mesh_files
from meshtool.criteria import face_criteria
from meshtool.guard import skip_allowed
from meshtool.bake import BakeParameters, bake_file
from meshtool.gltf import primitive_triangles, read_accessor, read_document, read_record
from meshtool.gltf.features import face_flags
from meshtool.gltf.materials import material_infos
from meshtool.kernels.geometry import face_degenerate

pytest.importorskip("meshtool.normals", reason="normals (compute_normals) not available yet")

JS = Path(__file__).resolve().parent / "js"
ASSETS = [p for p in shared_mesh_files() if p.suffix.lower() in (".gltf", ".glb")]
LAYOUTS = ("split", "portable", "features")
THRESHOLD = 0.005
#: Every asset in every layout, MetalRoughSpheres (1M faces) included: its unwelded output (3M
#: vertices, 107 MB) costs ~1.6 s to bake and ~2 s in the validator, and is the one case of the
#: portable layout at scale (vertex counts beyond 16-bit indices, 102 meshes).
CASES = [(p, lay) for p in ASSETS for lay in LAYOUTS]

#: Problems the INPUT files already have, which the output keeps (input codes, per asset):
#: Lantern references Lantern_baseColor.png, which is absent from the data set (IO_ERROR). The
#: output keeps the reference (meshtool never drops content) and warns; tangent-space warnings
#: (no TANGENT for a normal-mapped material) come from the inputs. Everything else must be clean.


def bake_gltf_file(src, dst, params, *, fmt, layout="split", scene=None, record_extra=None):
    """meshtool.bake.bake_file, as (statistics, warnings)."""
    fb = bake_file(src, dst, params=params, fmt=fmt, layout=layout, scene=scene,
                   record_extra=record_extra)
    return fb.stats, list(fb.warnings)


def _validator():
    node = shutil.which("node")
    if node is None:
        return None
    if not (JS / "node_modules" / "gltf-validator").is_dir():
        return None
    return node


def validate(paths):
    node = _validator()
    if node is None:
        msg = "node or the gltf-validator npm package is missing (cd tests/js && npm install)"
        if os.environ.get("CI"):     # scripts/setup.sh --test installs it: in CI a real failure
            pytest.fail(msg)
        pytest.skip(msg)
    out = subprocess.run([node, str(JS / "validate.mjs"), *map(str, paths)], capture_output=True,
                         text=True, timeout=300, cwd=JS)
    assert out.returncode == 0, out.stderr
    reports = [json.loads(line) for line in out.stdout.splitlines()]
    return {r["file"]: r for r in reports}


def _codes(report):
    return {m["code"] for m in report["messages"] if m["severity"] <= 1}


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    """Every glTF asset of the shared set, baked in both layouts (same format as the input)."""
    if not ASSETS:
        pytest.skip("shared mesh set not found")
    root = Path(str(ASSETS[0]).split("/gltf/")[0]) / "gltf"
    outdir = tmp_path_factory.mktemp("gltf_out")
    results = {}
    for src, layout in CASES:
        dst = outdir / layout / src.relative_to(root)
        stats, warnings = bake_gltf_file(src, dst, BakeParameters(threshold=THRESHOLD),
                                         fmt=src.suffix[1:].lower(), layout=layout)
        results[(src, layout)] = (dst, stats, warnings)
    return results


def _tampered_normals(glb: Path, dst: Path) -> Path:
    """A copy of a baked GLB whose first meshtool NORMAL accessor is scaled by 1.5 (not unit)."""
    import struct
    data = bytearray(glb.read_bytes())
    (jlen,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20:20 + jlen])
    bin0 = 20 + jlen + 8
    prim = next(p for m in doc["meshes"] for p in m["primitives"]
                if (p.get("extras") or {}).get("meshtool"))
    acc = doc["accessors"][prim["attributes"]["NORMAL"]]
    view = doc["bufferViews"][acc["bufferView"]]
    assert acc["componentType"] == 5126 and view.get("byteStride", 12) == 12
    at = bin0 + view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    n = np.frombuffer(bytes(data[at:at + 12 * acc["count"]]), "<f4")
    data[at:at + 12 * acc["count"]] = (n * np.float32(1.5)).astype("<f4").tobytes()
    dst.write_bytes(bytes(data))
    return dst


@pytest.fixture(scope="module")
def reports(baked, tmp_path_factory):
    paths = list(ASSETS) + [dst for dst, _, _ in baked.values()]
    box = [src for src, lay in baked if src.name == "Box.glb" and lay == "split"]
    tampered = None
    if box:   # one deliberately broken output, validated in the same run (the check can fail)
        tampered = _tampered_normals(baked[(box[0], "split")][0],
                                     tmp_path_factory.mktemp("tampered") / "Box.glb")
        paths.append(tampered)
    out = validate(paths)
    if tampered is not None:
        out["tampered Box.glb"] = out[str(tampered)]
    return out


def _new_problems(rin, rout) -> list:
    """Errors and warnings of an output beyond its input's own (empty = as clean as the input)."""
    if rout["fatal"] is not None:
        return [rout["fatal"]]
    new = _codes(rout) - _codes(rin)
    if new:
        return [m for m in rout["messages"] if m["code"] in new]
    if not _codes(rin) and (rout["numErrors"] or rout["numWarnings"]):
        return rout["messages"]
    return []


@pytest.mark.parametrize("src,layout", CASES, ids=lambda x: getattr(x, "name", x))
def test_validator_zero_errors_and_warnings(src, layout, baked, reports):
    dst = baked[(src, layout)][0]
    rin, rout = reports[str(src)], reports[str(dst)]
    assert rout["numErrors"] is not None        # the validator really read the output
    assert not _new_problems(rin, rout), _new_problems(rin, rout)[:5]
    if not _codes(rin):
        assert rout["numErrors"] == 0 and rout["numWarnings"] == 0, rout["messages"][:5]
    if src.name == "Lantern.gltf":      # the missing image: kept, reported, nothing else wrong
        assert _codes(rout) == {"IO_ERROR"}
        assert any("Lantern_baseColor.png" in w for w in baked[(src, layout)][2])


def test_validator_catches_a_new_problem(baked, reports):
    """The same check on a baked output with non-unit normals: the validator reports it."""
    src = _asset("Box.glb")
    rin, rout = reports[str(src)], reports["tampered Box.glb"]
    assert not _codes(rin) and not _new_problems(rin, reports[str(baked[(src, "split")][0])])
    problems = _new_problems(rin, rout)
    assert {m["code"] for m in problems} >= {"ACCESSOR_VECTOR3_NON_UNIT"}, problems[:3]


@pytest.mark.parametrize("src,layout", CASES, ids=lambda x: getattr(x, "name", x))
def test_trimesh_reads_output(src, layout, baked):
    import trimesh
    dst, stats, _ = baked[(src, layout)]
    scene = trimesh.load(str(dst), force="scene", process=False)
    assert len(scene.geometry) >= 1 or stats["faces"] == 0


def _split_groups(out, mesh):
    """(normalize flag, triangles, NORMAL values) of every meshtool primitive of a mesh."""
    groups = []
    for prim in mesh["primitives"]:
        mt = (prim.get("extras") or {}).get("meshtool")
        if mt is None:
            continue
        t = primitive_triangles(out, prim)
        groups.append((mt, t, read_accessor(out, prim["attributes"]["NORMAL"], raw=True),
                       read_accessor(out, prim["attributes"]["POSITION"]), prim))
    return groups


def recompute(doc_in, mi, mt, t, normals, positions):
    """Flags of one output primitive recomputed from what the file stores.

    The stored float32 NORMAL and positions, the source primitive's material (the guard derives
    a specular material from glTF metallic-roughness): diffuse criterion, then the guard.
    """
    from meshtool.guard import decide_normalize
    from meshtool.mesh import FaceSource, Mesh
    n64 = normals.astype(np.float64)
    crit = face_criteria(n64[t])
    mat = doc_in["meshes"][mi]["primitives"][mt["source_primitive"]].get("material", -1)
    k = len(t)
    fs = FaceSource(face_node=np.zeros(k), face_mesh=np.full(k, mi), face_primitive=np.zeros(k),
                    face_local=np.arange(k), face_material=np.full(k, mat),
                    materials=material_infos(doc_in))
    mesh = Mesh(vertices=positions, faces=t, corner_normals=n64[t], vertex_normals=n64,
                face_source=fs)
    return decide_normalize(crit, criterion="eta", threshold=THRESHOLD,
                            face_degenerate=face_degenerate(positions, t), mesh=mesh).normalize


def _outputs(baked, src, layout):
    """(output GltfSource, input document, bake statistics) of one baked case."""
    dst, stats, _ = baked[(src, layout)]
    return read_document(dst), read_document(src).json, stats


def _baked_meshes(out):
    """(mesh index, mesh, its extras.meshtool) of every mesh meshtool baked."""
    for mi, mesh in enumerate(out.json.get("meshes", [])):
        info = (mesh.get("extras") or {}).get("meshtool")
        if info is not None:
            yield mi, mesh, info


@pytest.mark.parametrize("src", ASSETS, ids=lambda p: p.name)
def test_split_flags_equal_recomputation_from_stored_normals(src, baked):
    out, doc_in, stats = _outputs(baked, src, "split")
    n_faces = n_norm = 0
    for mi, mesh, info in _baked_meshes(out):
        counted = [(p["faces"], p["faces_normalize"]) for p in info["primitives"] if p["faces"]]
        if mi >= 12:          # MetalRoughSpheres: 102 meshes; recompute the first 12, count all
            n_faces += sum(f for f, _ in counted)
            n_norm += sum(n for _, n in counted)
            continue
        for mt, t, normals, positions, prim in _split_groups(out, mesh):
            assert normals.dtype == np.float32
            assert np.allclose(np.linalg.norm(normals.astype(np.float64), axis=1), 1, atol=1e-6)
            expect = recompute(doc_in, mi, mt, t, normals, positions)
            if info["transform_warning"]:
                expect[:] = True
            assert np.all(expect == mt["normalize"]), (mesh.get("name"), mt)
            n_faces += len(t)
            n_norm += int(mt["normalize"]) * len(t)
        # per-face eta and source order in the mesh extras agree with the groups
        for rec in info["primitives"]:
            if "face_order" not in rec:
                continue
            order = np.frombuffer(base64.b64decode(rec["face_order"]), "<u4")
            eta = np.frombuffer(base64.b64decode(rec["eta"]), "<f4")
            assert sorted(order.tolist()) == list(range(rec["faces"]))
            assert len(eta) == rec["faces"]
    assert n_faces == stats["faces"] and n_norm == stats["faces_normalize"]


@pytest.mark.parametrize("src", ASSETS, ids=lambda p: p.name)
def test_split_keeps_everything_else(src, baked):
    dst = baked[(src, "split")][0]
    a, b = read_document(src).json, read_document(dst).json
    for key in ("nodes", "textures", "samplers", "skins", "animations", "scenes", "scene",
                "extensionsUsed", "extensionsRequired", "extensions", "cameras"):
        assert a.get(key) == b.get(key), key
    n_mat = len(a.get("materials", []))
    assert b.get("materials", [])[:n_mat] == a.get("materials", [])
    for clone in b.get("materials", [])[n_mat:]:
        assert clone["extras"]["meshtool"]["normalize"] is True
    imgs_a, imgs_b = a.get("images", []), b.get("images", [])
    assert [{k: v for k, v in i.items()} for i in imgs_a] == imgs_b    # same format: same URIs
    n_acc = len(a.get("accessors", []))
    for i, (x, y) in enumerate(zip(a["accessors"], b["accessors"][:n_acc])):
        assert x == y, i                                   # existing accessors untouched
    for ma, mb in zip(a.get("meshes", []), b.get("meshes", [])):
        for pi, pa in enumerate(ma["primitives"]):
            parts = [p for p in mb["primitives"]
                     if (p.get("extras") or {}).get("meshtool", {}).get("source_primitive") == pi]
            if not parts:                                   # points / lines: kept as they were
                assert pa in mb["primitives"]
                continue
            for pb in parts:
                attrs_a = {k: v for k, v in pa["attributes"].items() if k != "NORMAL"}
                attrs_b = {k: v for k, v in pb["attributes"].items() if k != "NORMAL"}
                assert attrs_a == attrs_b                  # vertex accessors shared
                assert pb.get("targets") == pa.get("targets")
            assert [p["extras"]["meshtool"]["normalize"] for p in parts] in ([True, False], [True],
                                                                             [False])


def test_split_preserves_attribute_values(baked):
    """Vertex data read back through the accessors equals the input's (merged buffers)."""
    for src in ASSETS:
        dst = baked[(src, "split")][0]
        a, b = read_document(src), read_document(dst)
        for i in range(len(a.json.get("accessors", []))):
            if a.json["accessors"][i].get("bufferView") is None and not a.json["accessors"][i].get("sparse"):
                continue
            np.testing.assert_array_equal(read_accessor(a, i, raw=True),
                                          read_accessor(b, i, raw=True))


def _asset(name) -> Path:
    """The shared asset of that file name (the test skips when the set lacks it)."""
    src = next((p for p in ASSETS if p.name == name), None)
    if src is None:
        pytest.skip(f"{name} not in the shared set")
    return src


def _with_node0(src, work: Path, **node0) -> Path:
    """A copy of a .gltf asset (buffers and images beside it) with node 0's fields changed."""
    doc = json.loads(src.read_text())
    doc["nodes"][0].update(node0)
    for item in doc["buffers"] + doc.get("images", []):
        if "uri" in item:
            shutil.copy(src.parent / item["uri"], work.parent / item["uri"])
    work.write_text(json.dumps(doc))
    return work


def test_non_uniform_scale_warns_and_sets_all_flags(tmp_path):
    src = _asset("SimpleMeshes.gltf")
    work = _with_node0(src, tmp_path / "scaled.gltf", scale=[1.0, 2.0, 0.5])
    # a flat mesh: without the warning every face would skip
    dst = tmp_path / "out" / "scaled.gltf"
    stats, warnings = bake_gltf_file(work, dst, BakeParameters(), fmt="gltf")
    assert any("not a rotation times a uniform scale" in w for w in warnings)
    assert stats["faces"] > 0 and stats["faces_normalize"] == stats["faces"]
    assert stats["meshes_transform_warning"] == 1
    ref, _ = bake_gltf_file(src, tmp_path / "ref" / "plain.gltf", BakeParameters(), fmt="gltf")
    assert ref["faces_normalize"] < ref["faces"]            # the flags really changed
    out = read_document(dst)
    assert out.json["meshes"][0]["extras"]["meshtool"]["transform_warning"] is True
    assert validate([dst])[str(dst)]["numErrors"] == 0


def test_rotation_and_uniform_scale_keep_flags(tmp_path):
    src = _asset("Suzanne.gltf")
    work = _with_node0(src, tmp_path / "rot.gltf",
                       rotation=[0.2, 0.3, 0.1, float(np.sqrt(1 - 0.14))], scale=[3.0, 3.0, 3.0])
    a, wa = bake_gltf_file(src, tmp_path / "a" / "a.gltf", BakeParameters(), fmt="gltf")
    b, wb = bake_gltf_file(work, tmp_path / "b" / "b.gltf", BakeParameters(), fmt="gltf")
    assert not [w for w in wb if "uniform scale" in w]
    assert a["faces_normalize"] == b["faces_normalize"] and 0 < a["faces_normalize"] < a["faces"]


def test_portable_layout_attributes(baked):
    src = next(p for p in ASSETS if p.name == "Suzanne.gltf")
    dst = baked[(src, "portable")][0]
    out = read_document(dst)
    prim = out.json["meshes"][0]["primitives"][0]
    assert "indices" not in prim
    eta = read_accessor(out, prim["attributes"]["_ETA"], raw=True).ravel()
    flag = read_accessor(out, prim["attributes"]["_NORMALIZE"], raw=True).ravel()
    normals = read_accessor(out, prim["attributes"]["NORMAL"], raw=True)
    assert eta.dtype == np.float32 and flag.dtype == np.float32
    n = len(eta) // 3
    assert np.all(eta.reshape(n, 3) == eta[::3, None]) and set(np.unique(flag)) <= {0.0, 1.0}
    t = np.arange(3 * n).reshape(n, 3)
    crit = face_criteria(normals.astype(np.float64)[t])
    np.testing.assert_array_equal(eta[::3], crit.eta.astype(np.float32))
    pos = read_accessor(out, prim["attributes"]["POSITION"])
    expect = recompute(read_document(src).json, 0, prim["extras"]["meshtool"], t, normals, pos)
    np.testing.assert_array_equal(flag[::3] == 1.0, expect)
    assert 0 < expect.sum() < n


@pytest.mark.parametrize("src", ASSETS, ids=lambda p: p.name)
def test_portable_flags_equal_recomputation_from_stored_normals(src, baked):
    """Unwelded layout: per corner NORMAL, _ETA constant over each face and equal to eq. (1)
    from the stored normals, _NORMALIZE equal to the guard's decision recomputed from them."""
    out, doc_in, stats = _outputs(baked, src, "portable")
    n_faces = n_norm = 0
    for mi, mesh, info in _baked_meshes(out):
        for prim in mesh["primitives"]:
            mt = (prim.get("extras") or {}).get("meshtool")
            if mt is None:
                continue
            assert mt["layout"] == "portable" and "indices" not in prim
            n_faces += mt["faces"]
            n_norm += mt["faces_normalize"]
            if mi >= 12:      # MetalRoughSpheres: 102 meshes; recompute the first 12, count all
                continue
            eta = read_accessor(out, prim["attributes"]["_ETA"], raw=True).ravel()
            flag = read_accessor(out, prim["attributes"]["_NORMALIZE"], raw=True).ravel()
            normals = read_accessor(out, prim["attributes"]["NORMAL"], raw=True)
            assert normals.dtype == np.float32 and len(eta) == len(flag) == 3 * mt["faces"]
            k = mt["faces"]
            assert np.all(eta.reshape(k, 3) == eta[::3, None])
            assert np.all(flag.reshape(k, 3) == flag[::3, None])
            t = np.arange(3 * k).reshape(k, 3)
            crit = face_criteria(normals.astype(np.float64)[t])
            np.testing.assert_array_equal(
                eta[::3], np.minimum(crit.eta, np.finfo(np.float32).max).astype(np.float32))
            pos = read_accessor(out, prim["attributes"]["POSITION"])
            expect = recompute(doc_in, mi, mt, t, normals, pos)
            if info["transform_warning"]:
                expect[:] = True
            np.testing.assert_array_equal(flag[::3] == 1.0, expect)
            assert int(expect.sum()) == mt["faces_normalize"]
    assert n_faces == stats["faces"] and n_norm == stats["faces_normalize"]


@pytest.mark.parametrize("src", ASSETS, ids=lambda p: p.name)
def test_features_flags_equal_recomputation_from_stored_normals(src, baked):
    """Features layout: one primitive per source primitive, the feature ID constant over each
    face and equal to the guard's decision recomputed from the stored normals; vertices are
    shared only by faces of one flag; _ETA / _BOUND per vertex are at least eq. (1) and the
    exact bound of every face using the vertex."""
    out, doc_in, stats = _outputs(baked, src, "features")
    n_faces = n_norm = 0
    for mi, mesh, info in _baked_meshes(out):
        assert info["layout"] == "features"
        for prim in mesh["primitives"]:
            mt = (prim.get("extras") or {}).get("meshtool")
            if mt is None:
                continue
            n_faces += mt["faces"]
            n_norm += mt["faces_normalize"]
            if mi >= 12:      # MetalRoughSpheres: 102 meshes; recompute the first 12, count all
                continue
            sets = prim["extensions"]["EXT_mesh_features"]["featureIds"]
            assert sets == [{"featureCount": 2, "attribute": 0, "label": "meshtool_normalize"}]
            t = primitive_triangles(out, prim)
            ids = read_accessor(out, prim["attributes"]["_FEATURE_ID_0"], raw=True).ravel()
            assert ids.dtype == np.float32 and set(np.unique(ids)) <= {0.0, 1.0}
            assert len(t) == mt["faces"]
            assert np.all(ids[t] == ids[t][:, :1])                 # constant over each face
            normals = read_accessor(out, prim["attributes"]["NORMAL"], raw=True)
            pos = read_accessor(out, prim["attributes"]["POSITION"])
            expect = recompute(doc_in, mi, mt, t, normals, pos)
            if info["transform_warning"]:
                expect[:] = True
            np.testing.assert_array_equal(ids[t[:, 0]] == 1, expect)
            np.testing.assert_array_equal(face_flags(out, prim), expect)
            crit = face_criteria(normals.astype(np.float64)[t])
            for key, face_value in (("_ETA", crit.eta), ("_BOUND", crit.bound)):
                v = read_accessor(out, prim["attributes"][key], raw=True).ravel()
                assert v.dtype == np.float32
                lo = np.minimum(face_value, np.finfo(np.float32).max).astype(np.float32)
                assert np.all(v[t].min(axis=1) >= lo)              # a bound of the face's own
    assert n_faces == stats["faces"] and n_norm == stats["faces_normalize"]
    meta = out.json["extensions"]["EXT_structural_metadata"]
    assert meta["schema"]["id"] == "meshtool" and "meshtool_face" in meta["schema"]["classes"]
    assert {"EXT_mesh_features", "EXT_structural_metadata"} <= set(out.json["extensionsUsed"])
    assert not {"EXT_mesh_features", "EXT_structural_metadata"} & \
        set(out.json.get("extensionsRequired") or [])


def test_record_and_glb_conversion(tmp_path):
    src = _asset("SheenChair.gltf")
    dst = tmp_path / "chair.glb"
    stats, _ = bake_gltf_file(src, dst, BakeParameters(), fmt="glb",
                              record_extra={"input": {"name": src.name}})
    rec = read_record(dst)
    assert rec["schema"] == "meshtool/1" and rec["stats"]["faces"] == stats["faces"]
    out = read_document(dst)
    assert all("uri" not in im and "bufferView" in im for im in out.json["images"])
    rep = validate([dst])[str(dst)]
    assert _codes(rep) <= {"MESH_PRIMITIVE_GENERATED_TANGENT_SPACE"} and rep["numErrors"] == 0


def test_mesh_to_glb_and_gltf_valid_and_flags_from_stored_normals(tmp_path):
    import trimesh
    from meshtool.mesh import Mesh
    from meshtool.pipeline import bake, save
    s = trimesh.creation.icosphere(3)
    rng = np.random.default_rng(1)
    vn = s.vertices + rng.normal(scale=0.03, size=s.vertices.shape)
    vn /= np.linalg.norm(vn, axis=1, keepdims=True)
    m = Mesh(vertices=s.vertices, faces=s.faces, corner_normals=vn[s.faces], vertex_normals=vn)
    r = bake(m)
    assert 0 < r.normalize.sum() < m.n_faces
    paths = [save(r, tmp_path / "s.glb").path, save(r, tmp_path / "s.gltf").path,
             save(r, tmp_path / "p.glb", gltf_layout="portable").path]
    reps = validate(paths)
    for p in paths:
        assert reps[str(p)]["numErrors"] == 0 and reps[str(p)]["numWarnings"] == 0, reps[str(p)]
    out = read_document(paths[0])
    got = np.zeros(m.n_faces, dtype=bool)
    info = out.json["meshes"][0]["extras"]["meshtool"]["primitives"][0]
    order = np.frombuffer(base64.b64decode(info["face_order"]), "<u4")
    k = 0
    for prim in out.json["meshes"][0]["primitives"]:
        t = primitive_triangles(out, prim)
        normals = read_accessor(out, prim["attributes"]["NORMAL"], raw=True)
        np.testing.assert_array_equal(t, m.faces[order[k:k + len(t)]])    # source order kept
        crit = face_criteria(normals.astype(np.float64)[t])
        assert np.all(~skip_allowed(crit.eta, THRESHOLD) == prim["extras"]["meshtool"]["normalize"])
        got[order[k:k + len(t)]] = prim["extras"]["meshtool"]["normalize"]
        k += len(t)
    np.testing.assert_array_equal(got, r.normalize)


def test_save_of_a_loaded_gltf_rewrites_the_file(tmp_path):
    import meshtool
    src = _asset("Box.glb")
    m = meshtool.load(src)
    r = meshtool.bake(m)
    out = meshtool.save(r, tmp_path / "box.glb")
    doc = read_document(out).json
    assert doc["meshes"][0]["extras"]["meshtool"]["primitives"][0]["faces"] == 12
    assert doc["asset"]["extras"]["meshtool"]["input"]["name"] == "Box.glb"


@pytest.mark.parametrize("layout", LAYOUTS)
def test_crease_split_normals_in_every_layout(tmp_path, layout):
    """Crease-split normals (one normal per corner): the split layout splits each primitive's
    vertices where its corner normals differ (new accessors for that primitive), the features
    layout where corner normals or flags differ, the portable layout unwelds; each holds the
    flags recomputed from what it stores."""
    src = _asset("pins.glb")      # welded CAD, no NORMAL
    params = BakeParameters(normals="angle", crease_angle_deg=30.0)
    dst = tmp_path / f"{layout}.glb"
    stats, _ = bake_gltf_file(src, dst, params, fmt="glb", layout=layout)
    plain, _ = bake_gltf_file(src, tmp_path / "q.glb", BakeParameters(normals="angle"),
                              fmt="glb", layout=layout)
    assert stats["faces"] == plain["faces"]
    assert stats["faces_normalize"] < plain["faces_normalize"]     # split at the hard edges
    out = read_document(dst)
    doc_in = read_document(src).json
    n_faces = 0
    for mi, mesh in enumerate(out.json["meshes"]):
        for prim in mesh["primitives"]:
            mt = prim["extras"]["meshtool"]
            normals = read_accessor(out, prim["attributes"]["NORMAL"], raw=True)
            pos = read_accessor(out, prim["attributes"]["POSITION"])
            if layout == "portable":
                flag = read_accessor(out, prim["attributes"]["_NORMALIZE"], raw=True).ravel()
                n = len(normals) // 3
                t = np.arange(3 * n).reshape(n, 3)
                got = flag[::3] == 1.0
            elif layout == "features":
                t = primitive_triangles(out, prim)
                got = face_flags(out, prim)
            else:
                t = primitive_triangles(out, prim)
                got = np.full(len(t), mt["normalize"])
            expect = recompute(doc_in, mi, mt, t, normals, pos)
            np.testing.assert_array_equal(got, expect)
            n_faces += len(t)
    assert n_faces == stats["faces"]
    assert validate([dst])[str(dst)]["numErrors"] == 0


def test_scene_material_by_name_applies_to_both_split_groups(tmp_path):
    """The normalize group's material is a renamed clone; a scene material named like the
    source glTF material must still mean its faces (it once applied to the skip group only)."""
    import trimesh

    import meshtool
    from meshtool.scene import Scene, face_materials
    # a fine sphere (faces that skip) and a box with smooth normals (faces that normalize)
    box = trimesh.creation.box()
    box.apply_translation([3, 0, 0])
    sphere = trimesh.util.concatenate([trimesh.creation.icosphere(4), box])
    sphere.visual = trimesh.visual.TextureVisuals(
        material=trimesh.visual.material.PBRMaterial(name="paint", metallicFactor=0.0,
                                                     roughnessFactor=0.5))
    src = tmp_path / "painted.glb"
    sphere.export(str(src))
    scene = Scene.from_dict({"materials": {"paint": {"kd": 0.5, "ks": 0.25, "shininess": 7}}})
    before = face_materials(meshtool.load(src), scene)
    assert (before.source == 2).all()
    out = tmp_path / "out"
    diffuse = tmp_path / "diffuse.toml"      # bake without a specular term: both groups
    diffuse.write_text("[materials.paint]\nkd = 0.5\nks = 0.0\n")
    meshtool.bake_files([src], out, jobs=1, scene=diffuse)
    doc = read_document(out / "painted.glb").json
    names = {m["name"] for m in doc["materials"]}
    assert names == {"paint", "paint (meshtool normalize)"}
    assert doc["materials"][1]["extras"]["meshtool"] == {"normalize": True, "material": "paint"}
    baked = meshtool.load(out / "painted.glb")
    groups = {p["extras"]["meshtool"]["normalize"] for p in doc["meshes"][0]["primitives"]}
    assert groups == {True, False}, "the test needs faces in both groups"
    after = face_materials(baked, scene)
    assert (after.source == 2).all()
    assert np.all(after.ks == 0.25) and np.all(after.shininess == 7)


@pytest.mark.parametrize("layout", ["split", "portable"])
def test_a_mesh_without_glTF_materials_gets_a_lit_stand_in(tmp_path, layout):
    """PLY -> GLB: the output's material is a rough dielectric with the scene default's kd,
    not glTF's default material (a rough metal: kd = 0, a flat white simulator image)."""
    import meshtool
    from meshtool.scene import face_materials
    src = Path(__file__).resolve().parent.parent / "data" / "default.ply"
    meshtool.bake_files([src], tmp_path, jobs=1, format="glb", gltf_layout=layout)
    doc = read_document(tmp_path / "default.ply.glb").json
    prims = doc["meshes"][0]["primitives"]
    assert all("material" in p for p in prims)
    fm = face_materials(meshtool.load(tmp_path / "default.ply.glb"))
    assert np.all(fm.kd == pytest.approx(0.8)) and np.all(fm.ks == pytest.approx(0.04))
    from meshtool.render.core import render_views
    rr = render_views(meshtool.load(tmp_path / "default.ply.glb"), size=(64, 48),
                      methods=("exact",), check=False)
    shade = rr.intensity["exact"][rr.covered]
    assert shade.size > 500
    assert np.ptp(shade) > 0.3 and np.all(shade < 1.0)     # shaded by its normals, not flat


def test_the_normalize_group_carries_the_material_clone(tmp_path):
    """Split layout: the primitive of the faces that normalize references the renamed clone
    (extras.meshtool.normalize true, naming its source); the skip group keeps the source
    material. A renderer picks its program by the material, so a swap would shade every face
    the wrong way (the Node readers' test caught it only where node is installed)."""
    import trimesh

    import meshtool
    box = trimesh.creation.box()
    box.apply_translation([3, 0, 0])
    mesh = trimesh.util.concatenate([trimesh.creation.icosphere(4), box])
    mesh.visual = trimesh.visual.TextureVisuals(
        material=trimesh.visual.material.PBRMaterial(name="paint", metallicFactor=0.0,
                                                     roughnessFactor=0.5))
    src = tmp_path / "painted.glb"
    mesh.export(str(src))
    n_src = len(read_document(src).json["materials"])
    diffuse = {"materials": {"paint": {"kd": 0.5, "ks": 0.0}}}   # faces in both groups
    (r,) = meshtool.bake_files([src], tmp_path / "out", jobs=1, scene=diffuse)
    doc = read_document(r.output).json
    prims = doc["meshes"][0]["primitives"]
    by_flag = {p["extras"]["meshtool"]["normalize"]: p for p in prims}
    assert set(by_flag) == {True, False}, "the test needs faces in both groups"
    skip_mat = doc["materials"][by_flag[False]["material"]]
    norm_mat = doc["materials"][by_flag[True]["material"]]
    assert by_flag[False]["material"] < n_src and skip_mat["name"] == "paint"
    assert by_flag[True]["material"] >= n_src
    assert norm_mat["name"] == "paint (meshtool normalize)"
    assert norm_mat["extras"]["meshtool"] == {"normalize": True, "material": "paint"}
    assert "meshtool" not in (skip_mat.get("extras") or {})
