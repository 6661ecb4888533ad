"""The split layout as real readers see it: three.js, gltf-transform (Node) and Blender (bpy);
and the OpenUSD output as Blender's USD importer sees it (tests/blender/check_usd.py).

Each reader runs a script (tests/js/three_split.mjs, tests/js/gltf_transform_split.mjs,
tests/blender/check_split.py) on split GLBs baked here by ``meshtool.bake_files``, from
data/default.ply and every glTF asset of the shared set; the tests compare what the reader
shows with the file's own records (primitive, mesh and material extras) and summary.json.
docs/integration.md quotes the scripts; ``test_doc_snippets_are_the_scripts`` keeps them equal.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import struct
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

import meshtool
from conftest import shared_mesh_files

REPO = Path(__file__).resolve().parent.parent
JS = REPO / "tests" / "js"
BLENDER_SCRIPT = REPO / "tests" / "blender" / "check_split.py"
BLENDER_USD_SCRIPT = REPO / "tests" / "blender" / "check_usd.py"
DOC = REPO / "docs" / "integration.md"
NPM_PACKAGES = ("three", "@gltf-transform/core", "@gltf-transform/extensions",
                "@gltf-transform/functions", "meshoptimizer")
GLTF_INPUTS = [p for p in shared_mesh_files() if p.suffix.lower() in (".gltf", ".glb")]
SCRIPTS = [JS / "three_split.mjs", JS / "gltf_transform_split.mjs", BLENDER_SCRIPT,
           BLENDER_USD_SCRIPT, REPO / "tests" / "usd_flags.py", JS / "features_read.mjs"]


# ---------------------------------------------------------------------------------------------
# baked inputs and the files' own records

@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    """Split GLBs of data/default.ply and of every glTF asset of the shared set, with summary."""
    out = tmp_path_factory.mktemp("integration")
    inputs = [REPO / "data" / "default.ply", *GLTF_INPUTS]
    results = meshtool.bake_files(inputs, out, format="glb", gltf_layout="split", jobs=1)
    assert all(r.status == "baked" for r in results), [(r.input, r.error) for r in results]
    summary = json.loads((out / "summary.json").read_text())
    files = {Path(r.output).name: Path(r.output) for r in results}
    assert len(files) == len(results)          # no two inputs share an output name
    per_file = {Path(f["output"]).name: f for f in summary["files"]}
    return files, per_file


def gltf_json(path: Path) -> dict:
    data = path.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20:20 + length])


def meshtool_extras(obj) -> dict | None:
    return (obj.get("extras") or {}).get("meshtool")


def is_clone(material: dict | None) -> bool:
    return bool(material is not None and (meshtool_extras(material) or {}).get("normalize"))


def split_records(doc: dict):
    """(mesh index, record) for every mesh that meshtool split."""
    for mi, mesh in enumerate(doc.get("meshes", [])):
        rec = meshtool_extras(mesh)
        if rec is not None and rec.get("layout") == "split":
            yield mi, rec


def scene_meshes(doc: dict) -> set:
    """Mesh indices reached from the default scene's nodes."""
    nodes = doc.get("nodes", [])
    scene = doc.get("scenes", [{}])[doc.get("scene", 0)] if doc.get("scenes") else {}
    todo, seen, meshes = list(scene.get("nodes", [])), set(), set()
    while todo:
        n = todo.pop()
        if n in seen:
            continue
        seen.add(n)
        if "mesh" in nodes[n]:
            meshes.add(nodes[n]["mesh"])
        todo.extend(nodes[n].get("children", []))
    return meshes


def _run(cmd, **kw):
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, **kw)
    assert out.returncode == 0, out.stderr[-4000:]
    # Blender's importer logs to stdout: the reports are the lines that are JSON objects
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith('{"file"')]


def _node():
    node = shutil.which("node")
    missing = [p for p in NPM_PACKAGES if not (JS / "node_modules" / p / "package.json").is_file()]
    if node is None or missing:
        msg = (f"node or npm packages missing ({', '.join(missing) or 'node'}): "
               "run bash scripts/setup.sh --test (or cd tests/js && npm ci)")
        if os.environ.get("CI"):      # scripts/setup.sh --test installs them: in CI a failure
            pytest.fail(msg)
        pytest.skip(msg)
    return node


# ---------------------------------------------------------------------------------------------
# three.js

@pytest.fixture(scope="module")
def portable(tmp_path_factory):
    """data/default.ply in the portable layout (one unwelded primitive, _ETA and _NORMALIZE)."""
    mesh = meshtool.load(REPO / "data" / "default.ply")
    result = meshtool.bake(mesh)
    path = tmp_path_factory.mktemp("portable") / "default_portable.glb"
    meshtool.save(result, path, gltf_layout="portable")
    return path, mesh.n_faces, int(result.normalize.sum())


@pytest.fixture(scope="module")
def three(baked):
    files, _ = baked
    node = _node()
    reports = _run([node, str(JS / "three_split.mjs"), *map(str, files.values())], cwd=JS)
    assert len(reports) == len(files)
    return {Path(r["file"]).name: r for r in reports}


def test_three_primitive_extras_are_geometry_userdata(baked, three):
    """GLTFLoader: one THREE.Mesh per primitive (a Group when a mesh has several), primitive
    extras in mesh.geometry.userData, mesh extras in mesh.userData, material extras in
    mesh.material.userData; every flagged primitive of the scene is there."""
    files, _ = baked
    checked = 0
    for name, path in files.items():
        doc = gltf_json(path)
        reached = scene_meshes(doc)
        seen = set()
        for m in three[name]["meshes"]:
            mi, pi = m["gltf_mesh"], m["gltf_primitive"]
            assert mi is not None and pi is not None, (name, m["name"])  # parser.associations
            prim = doc["meshes"][mi]["primitives"][pi]
            seen.add((mi, pi))
            assert m["geometry_userData"] == prim.get("extras", {}), (name, mi, pi)
            if len(doc["meshes"][mi]["primitives"]) > 1:      # a Group of Meshes
                assert m["parent_is_group"], (name, mi)
            rec = meshtool_extras(doc["meshes"][mi])
            if rec is not None:
                assert m["mesh_userData_meshtool"]["schema"] == "meshtool/1"
                assert m["mesh_userData_meshtool"]["primitives"] == [
                    {k: p[k] for k in ("source_primitive", "faces", "faces_normalize",
                                       "faces_skip") if k in p} for p in rec["primitives"]]
            material = doc["materials"][prim["material"]] if "material" in prim else None
            assert m["material"]["userData"] == (material or {}).get("extras", {}), (name, mi)
            flags = meshtool_extras(prim)
            if flags is not None and prim.get("mode", 4) == 4:
                assert m["triangles"] == flags["faces"], (name, mi, pi)
                assert m["group"] == ("normalize" if flags["normalize"] else "skip")
                assert is_clone(material) == flags["normalize"], (name, mi, pi)
                checked += 1
        expected = {(mi, pi) for mi in reached for pi, p in enumerate(doc["meshes"][mi]["primitives"])
                    if meshtool_extras(p) is not None}
        assert expected <= seen, (name, sorted(expected - seen)[:5])
    assert checked >= (3 if GLTF_INPUTS else 2)


def test_three_face_counts_and_distinct_materials(baked, three):
    """Per source primitive, the normalize and skip meshes hold exactly the baked counts, and
    the two groups have distinct materials (the clone carries userData.meshtool.normalize)."""
    files, summary = baked
    for name, path in files.items():
        doc = gltf_json(path)
        reached = scene_meshes(doc)
        groups = defaultdict(dict)        # (mesh, source primitive) -> group -> (faces, uuid)
        for m in three[name]["meshes"]:
            flags = m["geometry_userData"].get("meshtool")
            if flags is None:
                continue
            key = (m["gltf_mesh"], flags["source_primitive"])
            faces_uuid = (m["triangles"], m["material"]["uuid"])
            group = "normalize" if flags["normalize"] else "skip"
            assert groups[key].setdefault(group, faces_uuid)[0] == m["triangles"]
        for mi, rec in split_records(doc):
            if mi not in reached:
                continue
            for p in rec["primitives"]:
                if not p["faces"]:
                    continue
                g = groups[(mi, p["source_primitive"])]
                assert g.get("normalize", (0,))[0] == p["faces_normalize"], (name, mi)
                assert g.get("skip", (0,))[0] == p["faces_skip"], (name, mi)
                if "normalize" in g and "skip" in g:
                    assert g["normalize"][1] != g["skip"][1], (name, mi)   # two materials
        if name == "default.ply.glb":     # against summary.json too (a mesh input: one primitive)
            g = groups[(0, 0)]
            assert g["normalize"][0] == summary[name]["faces_normalize"]
            assert g["normalize"][0] + g["skip"][0] == summary[name]["faces"]
            # one position BufferAttribute for both Meshes, two index buffers
            (a, b) = three[name]["meshes"]
            assert a["position_id"] == b["position_id"] and a["index_id"] != b["index_id"]


def test_three_portable_layout_is_vertex_attributes(portable):
    """Portable layout: GLTFLoader keeps _ETA and _NORMALIZE as geometry attributes `_eta` and
    `_normalize` (lowercased), 3 vertices a face; the split helpers leave it alone."""
    path, faces, n_normalize = portable
    (report,) = _run([_node(), str(JS / "three_split.mjs"), str(path)], cwd=JS)
    (m,) = report["meshes"]
    assert m["portable"] == {"vertices": 3 * faces, "ones": 3 * n_normalize, "eta": True}
    assert m["group"] == "unknown" and not report["after"][0]["shader"]["patched"]
    assert 0 < n_normalize < faces


def test_three_skip_shader_drops_normalize_only_for_skip_meshes(three):
    """useSkipShaders: every skip mesh's fragment shader loses normalize( vNormal ) (the
    chunk it patches is three's own, so a renamed chunk fails here); normalize meshes keep
    the stock shader."""
    n_skip = 0
    for report in three.values():
        for m in report["after"]:
            shader = m["shader"]
            if m["group"] == "skip":
                n_skip += 1
                assert shader["lib"] in ("standard", "physical")
                assert shader["patched"] and shader["has_plain_vnormal"]
                assert not shader["has_include"] and not shader["has_normalize_vnormal"]
                assert shader["cache_key"] == "meshtool-skip"
            else:
                assert not shader["patched"]
    assert n_skip > (10 if GLTF_INPUTS else 0)


# ---------------------------------------------------------------------------------------------
# gltf-transform

@pytest.fixture(scope="module")
def gltf_transform(baked):
    files, _ = baked
    node = _node()
    reports = _run([node, str(JS / "gltf_transform_split.mjs"), *map(str, files.values())],
                   cwd=JS)
    assert len(reports) == len(files)
    return {Path(r["file"]).name: r for r in reports}


def _expected_primitives(doc: dict) -> list:
    """What splitLayout should list for a file, from its JSON."""
    out = []
    for mesh in doc.get("meshes", []):
        prims = []
        for prim in mesh["primitives"]:
            mat = doc["materials"][prim["material"]] if "material" in prim else None
            prims.append({"flags": meshtool_extras(prim),
                          "materialFlags": meshtool_extras(mat) if mat else None})
        out.append(prims)
    return out


def _triangle_prims(desc):
    for m in desc["meshes"]:
        for p in m["primitives"]:
            if p["triangles"] is not None and p.get("flags") is not None:
                yield m, p


def test_gltf_transform_reads_primitive_and_material_extras(baked, gltf_transform):
    files, _ = baked
    for name, path in files.items():
        report = gltf_transform[name]
        doc = gltf_json(path)
        if "error" in report:    # gltf-transform refuses a GLB that references an image file
            assert "Cannot resolve external images" in report["error"]
            assert any("uri" in im for im in doc.get("images", [])), name
            continue
        got = [[{"flags": p.get("flags"), "materialFlags": p["materialFlags"]}
                for p in m["primitives"]] for m in report["before"]["meshes"]]
        assert got == _expected_primitives(doc), name
        for _, p in _triangle_prims(report["before"]):
            assert p["triangles"] == p["flags"]["faces"]
            assert bool(p["materialFlags"]) == p["flags"]["normalize"]
    errors = [n for n, r in gltf_transform.items() if "error" in r]
    assert errors == (["Lantern.gltf.glb"] if "Lantern.gltf.glb" in files else []), errors


def test_gltf_transform_flags_in_source_order_equal_the_bake(gltf_transform):
    """sourceFlags (mesh extras face_order) gives back the bake's per-face flags."""
    mesh = meshtool.load(REPO / "data" / "default.ply")
    expected = meshtool.bake(mesh).normalize.astype(np.uint8)
    (flags,) = gltf_transform["default.ply.glb"]["flags"][0]
    got = np.frombuffer(flags.encode(), np.uint8) - ord("0")
    assert np.array_equal(got, expected)
    assert 0 < expected.sum() < expected.size


def test_gltf_transform_which_transforms_keep_the_split(gltf_transform):
    """On data/default.ply's GLB: prune and dedup keep the layout exactly; join and weld keep
    the two primitives, their extras and materials but give each its own copy of the vertices
    they use; simplify keeps the extras but changes the triangles (flags no longer describe
    them); stripping material extras and names, then dedup + join, merges the groups."""
    r = gltf_transform["default.ply.glb"]
    before = r["before"]
    (mesh,) = before["meshes"]
    assert [p["flags"]["normalize"] for p in mesh["primitives"]] == [True, False]
    assert len({p["positionAccessor"] for p in mesh["primitives"]}) == 1      # shared
    for name in ("prune", "dedup"):
        assert r["after"][name] == before, name
    for name in ("join", "weld"):
        after = r["after"][name]
        (m,) = after["meshes"]
        assert [(p["flags"], p["material"], p["materialFlags"], p["triangles"])
                for p in m["primitives"]] == [
            (p["flags"], p["material"], p["materialFlags"], p["triangles"])
            for p in mesh["primitives"]], name
        assert len({p["positionAccessor"] for p in m["primitives"]}) == 2, name   # detached
        assert after["vertices"] > before["vertices"], name
    (m,) = r["after"]["simplify"]["meshes"]
    for p in m["primitives"]:
        assert p["flags"] is not None and p["triangles"] < p["flags"]["faces"]
    (m,) = r["after"]["strip_dedup_join"]["meshes"]
    assert len(m["primitives"]) == 1 and m["primitives"][0].get("flags") is None
    assert m["primitives"][0]["triangles"] == 20480
    assert m["record"]["layout"] == "split"             # the mesh record is left, now stale


def test_gltf_transform_transforms_on_the_shared_set(baked, gltf_transform):
    """Over every asset: prune, dedup and weld keep every flagged primitive with its triangles
    and the flag/material pairing; join never merges a normalize group with a skip group
    (normalize triangles, counted by material, are unchanged where join adds no instances)."""
    files, _ = baked
    if len(files) < 3:
        pytest.skip("shared mesh set not found")
    n_join_merged = 0
    for name, report in gltf_transform.items():
        if "error" in report:
            continue
        before = report["before"]
        flagged = sorted((p["flags"]["normalize"], p["triangles"])
                         for _, p in _triangle_prims(before))
        for t in ("prune", "dedup", "weld"):
            after = report["after"][t]
            got = sorted((p["flags"]["normalize"], p["triangles"])
                         for _, p in _triangle_prims(after))
            assert got == flagged, (name, t)
            for _, p in _triangle_prims(after):
                assert bool(p["materialFlags"]) == p["flags"]["normalize"], (name, t)
        after = report["after"]["join"]

        def by_material(desc):
            tri = [(bool(p["materialFlags"]), p["triangles"]) for m in desc["meshes"]
                   for p in m["primitives"] if p["triangles"] is not None]
            return (sum(n for c, n in tri if c), sum(n for c, n in tri if not c))

        if sum(by_material(after)) == sum(by_material(before)):
            assert by_material(after) == by_material(before), name
        for _, p in _triangle_prims(after):
            assert bool(p["materialFlags"]) == p["flags"]["normalize"], name
        n_join_merged += sum(1 for m in after["meshes"] for p in m["primitives"]
                             if p["triangles"] is not None and p.get("flags") is None)
        simplify = report["after"]["simplify"]
        if "error" in simplify:   # meshoptimizer asserts on POINTS primitives
            doc = gltf_json(files[name])
            assert any(p.get("mode") == 0 for m in doc["meshes"] for p in m["primitives"])
    assert n_join_merged > 0      # join did merge primitives somewhere (and dropped extras)


def test_gltf_transform_portable_survives_join_and_weld(portable):
    """Portable layout: the per-vertex flags survive every transform but simplify (weld merges
    some vertices, 61440 -> 56132 for default.ply, and the per-face flags stay right)."""
    path, faces, n_normalize = portable
    (report,) = _run([_node(), str(JS / "gltf_transform_split.mjs"), str(path)], cwd=JS)
    for name, desc in [("before", report["before"]), *report["after"].items()]:
        ((p,),) = [m["primitives"] for m in desc["meshes"]]
        if name == "simplify":
            assert p["triangles"] < faces
        else:
            assert (p["triangles"], p["portableFacesNormalize"]) == (faces, n_normalize), name
    assert report["after"]["weld"]["vertices"] < report["before"]["vertices"] == 3 * faces


# ---------------------------------------------------------------------------------------------
# Blender (bpy, optional)

def _blender_python():
    """A Python where `import bpy` works: $MESHTOOL_BLENDER_PYTHON, .venv-blender, or this one."""
    candidates = [os.environ.get("MESHTOOL_BLENDER_PYTHON"),
                  str(REPO / ".venv-blender" / "bin" / "python"), sys.executable]
    for exe in filter(None, candidates):
        if Path(exe).exists() and subprocess.run(
                [exe, "-c", "import bpy"], capture_output=True, timeout=120).returncode == 0:
            return exe
    return None


def _blender_reports(script: Path, paths) -> list:
    """The JSON lines a Blender check script prints for ``paths`` (skips without bpy)."""
    exe = _blender_python()
    if exe is None:
        pytest.skip("bpy (Blender as a Python module) is not importable: scripts/setup.sh "
                    "--test installs it into .venv-blender (Python 3.11), or set "
                    "MESHTOOL_BLENDER_PYTHON")
    paths = list(paths)
    reports = _run([exe, str(script), *map(str, paths)])
    assert len(reports) == len(paths)
    return reports


@pytest.fixture(scope="module")
def blender(baked):
    files, _ = baked
    reports = _blender_reports(BLENDER_SCRIPT, files.values())
    return {Path(r["file"]).name: r for r in reports}


def test_blender_material_slots_hold_the_groups(baked, blender):
    """Blender's glTF importer: one object per mesh instance, one material slot per material;
    the polygons of the clone slots are the normalize faces, the others the skip faces
    (skip_faces), per the mesh record in obj.data["meshtool"]; primitive extras are dropped."""
    files, summary = baked
    checked = 0
    for name in files:
        for obj in blender[name]["objects"]:
            rec = obj["record"]
            if rec is None:          # e.g. the bone shape Blender adds for skinned meshes
                continue
            assert rec["schema"] == "meshtool/1" and rec["layout"] == "split"
            # mesh extras become custom properties (the input's own too, e.g. trimesh's
            # "units"); primitive extras do not: no property holds {normalize, faces}
            assert "meshtool" in obj["mesh_properties"]
            assert not {"normalize", "source_primitive", "faces"} & set(obj["mesh_properties"])
            faces = sum(p["faces"] for p in rec["primitives"])
            skip = sum(p.get("faces_skip") or 0 for p in rec["primitives"])
            assert obj["polygons"] == faces, (name, obj["object"])
            assert obj["skip_faces"] == skip, (name, obj["object"])
            for slot in obj["slots"]:
                if slot["meshtool"] is not None:     # the clone names its source material
                    assert set(slot["meshtool"]) == {"normalize", "material"}
                    assert slot["meshtool"]["normalize"] is True
            checked += 1
    assert checked >= (3 if GLTF_INPUTS else 1)
    (obj,) = blender["default.ply.glb"]["objects"]
    # the vertices each group uses, the ones both use counted twice (Blender imports each
    # primitive's used vertices; with the default crease split the buffer has more than 10242)
    from meshtool.gltf import read_accessor, read_document
    path = files["default.ply.glb"]
    doc = read_document(path)
    used = sum(len(np.unique(np.asarray(read_accessor(doc, p["indices"]))))
               for p in gltf_json(path)["meshes"][0]["primitives"])
    assert obj["vertices"] == used > 10242
    assert [(s["meshtool"], s["polygons"]) for s in obj["slots"]] == [
        ({"normalize": True, "material": "meshtool skip"}, summary["default.ply.glb"]["faces_normalize"]),
        (None, summary["default.ply.glb"]["faces"] - summary["default.ply.glb"]["faces_normalize"])]


def test_blender_portable_layout_is_point_attributes(portable, blender):
    """Portable layout: Blender imports _ETA and _NORMALIZE as point attributes, no vertex
    merged (20480 polygons); skip_faces leaves a portable mesh alone."""
    path, faces, n_normalize = portable
    (report,) = _run([_blender_python(), str(BLENDER_SCRIPT), str(path)])
    (obj,) = report["objects"]
    assert obj["polygons"] == faces and obj["vertices"] == 3 * faces
    assert {"_ETA", "_NORMALIZE"} <= set(obj["attributes"])
    assert obj["portable_normalize_faces"] == n_normalize and obj["skip_faces"] == 0


# ---------------------------------------------------------------------------------------------
# Blender's USD importer (bpy, optional)

# The Y-up stage as Blender places it (Z up): a rotation of +90 degrees about x at the root.
Y_UP_TO_Z_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


@pytest.fixture(scope="module")
def usd_files(tmp_path_factory):
    """USD outputs (meshtool.usd_export + write_usd) of data/default.ply (text, .usda), the
    shared set's cycloidal.ply (vertex colours) and every glTF asset (crate, .usd)."""
    from usd_checks import require_usd
    require_usd()
    from meshtool.io.usd_write import write_usd
    from meshtool.usd_export import stage_input_from_bake
    from conftest import SHARED_MESHES
    out = tmp_path_factory.mktemp("usd")
    inputs = [REPO / "data" / "default.ply", *GLTF_INPUTS]
    if (SHARED_MESHES / "ply" / "trimesh" / "cycloidal.ply").is_file():
        inputs.append(SHARED_MESHES / "ply" / "trimesh" / "cycloidal.ply")
    files = {}
    for path in inputs:
        mesh = meshtool.load(path)
        ext = ".usda" if path.name == "default.ply" else ".usd"
        folder = out / path.stem
        report = write_usd(folder / (path.stem + ext),
                           stage_input_from_bake(mesh, meshtool.bake(mesh)))
        files[path.name] = report.path
    return files


@pytest.fixture(scope="module")
def blender_usd(usd_files):
    reports = _blender_reports(BLENDER_USD_SCRIPT, usd_files.values())
    return {Path(r["file"]).name: r for r in reports}


def _usd_core_meshes(path):
    """What usd-core's own API reads (tests/test_usd_export.usd_meshes), per mesh: polygons,
    the flags' digest, material subset sizes, primvar names, world matrix."""
    from test_usd_export import usd_meshes
    from usd_checks import require_usd
    out = []
    for _, d in usd_meshes(path, require_usd())[1]:
        flags = d["normalize"].astype(np.uint8)
        out.append({"polygons": len(d["counts"]), "normalize_faces": int(flags.sum()),
                    "normalize_digest": hashlib.sha256(flags.tobytes()).hexdigest(),
                    "materials": d["material_faces"] or [len(flags)],
                    "primvars": d["primvars"], "world": d["world"]})
    return out


def _usd_texture_files(path) -> set:
    """File names of the images the file's UsdUVTexture shaders read."""
    from pxr import Usd, UsdShade
    names = set()
    stage = Usd.Stage.Open(str(path))          # held: a prim range needs its stage
    for prim in stage.Traverse():
        shader = UsdShade.Shader(prim)
        if shader and shader.GetIdAttr().Get() == "UsdUVTexture":
            names.add(Path(shader.GetInput("file").Get().path).name)
    return names


def test_blender_usd_face_attributes_hold_the_flags(usd_files, blender_usd):
    """Blender's USD importer (bpy 5.0.1): one mesh object per USD mesh, its polygons in the
    file's order, meshtool:normalize / eta / bound as FACE attributes (uniform primvars become
    face attributes of the same name); usd_normalize_flags gives exactly the file's flags
    (digest of the per-polygon values). The meshtool:normalize GeomSubsets are not imported
    (no attribute, face map or slot of theirs); materialBind subsets are material slots with
    their face counts; st is a UV map; the base colour textures are image nodes; placed at
    the file's world matrix, turned Z-up."""
    checked = 0
    for name, path in usd_files.items():
        want = _usd_core_meshes(path)
        got = [o for o in blender_usd[path.name]["objects"] if o["type"] == "MESH"]
        key = lambda o: (o["polygons"], o["normalize_digest"])  # noqa: E731
        assert sorted(map(key, got)) == sorted(map(key, want)), name
        for o in got:
            attrs = o["attributes"]
            assert attrs["meshtool:normalize"] == ["FACE", "INT"], name
            assert attrs["meshtool:eta"] == attrs["meshtool:bound"] == ["FACE", "FLOAT"]
            assert not {"normalize", "skip"} & set(attrs) and not o["mesh_properties"]
            match = [w for w in want if key(w) == key(o)]
            assert sorted(s["polygons"] for s in o["slots"]) in [w["materials"] for w in match] \
                or (not o["slots"] and all(len(w["materials"]) == 1 for w in match)), name
            if any("st" in w["primvars"] for w in match):
                assert "st" in o["uv_layers"], name
            blender_world = np.array(o["matrix_world"])
            scale = max(1.0, float(np.abs(blender_world).max()))
            assert any(np.allclose(blender_world, Y_UP_TO_Z_UP @ w["world"], atol=1e-5 * scale)
                       for w in match), (name, o["object"])
            checked += 1
        images = {s["image"] for o in got for s in o["slots"] if s["image"]}
        assert images == _usd_texture_files(path), name     # UsdUVTexture -> image nodes
    assert checked >= (100 if GLTF_INPUTS else 1)
    (obj,) = [o for o in blender_usd["default.usda"]["objects"] if o["type"] == "MESH"]
    summary = meshtool.bake(meshtool.load(REPO / "data" / "default.ply")).stats
    assert (obj["polygons"], obj["normalize_faces"]) == (summary.faces, summary.faces_normalize)
    if "cycloidal.ply" in usd_files:
        (obj,) = [o for o in blender_usd["cycloidal.usd"]["objects"] if o["type"] == "MESH"]
        assert "displayColor" in obj["color_attributes"]


# ---------------------------------------------------------------------------------------------
# the doc quotes the scripts

def _regions(path: Path) -> dict:
    text = path.read_text()
    found = re.findall(r"^[ \t]*(?://|#) doc:begin (\S+)\n(.*?)^[ \t]*(?://|#) doc:end\n",
                       text, flags=re.S | re.M)
    return {name: body for name, body in found}


def test_doc_snippets_are_the_scripts():
    """Every js/python block of docs/integration.md is a doc:begin region of a check script,
    verbatim, and every region is quoted (so the doc shows only code that a test runs)."""
    regions = {}
    for script in SCRIPTS:
        for name, body in _regions(script).items():
            assert name not in regions, name
            regions[name] = body
    assert len(regions) >= 5
    doc = DOC.read_text()
    blocks = re.findall(r"```(?:js|javascript|python)\n(.*?)```", doc, flags=re.S)
    assert blocks
    unquoted = set(regions)
    for block in blocks:
        match = [n for n, body in regions.items() if body == block]
        assert match, "a code block of docs/integration.md is no check script's region:\n" + block
        unquoted -= set(match)
    assert not unquoted, f"regions not quoted in docs/integration.md: {sorted(unquoted)}"
    readme = (REPO / "README.md").read_text()
    assert "docs/integration.md" in readme
