"""The features layout (``--gltf-layout features``): the flag as an EXT_mesh_features feature
ID, eta and the bound as EXT_structural_metadata property attributes.

Read back by a reader that implements both extensions (gltf-transform 4.5's EXTMeshFeatures /
EXTStructuralMetadata, tests/js/features_read.mjs) and by meshtool's own reader, on
data/default.ply and every glTF asset of the shared set; gltfpack 1.3 with its default options
keeps the per-face feature IDs (faces matched by position, meshtool.downstream). The validator
and the recomputation from the stored normals are in tests/test_gltf_write.py.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

import meshtool
from conftest import shared_mesh_files
from meshtool.cli import main
from meshtool.errors import BadParameterError
from meshtool.gltf import Document, read_document
from meshtool.gltf.accessors import BufferBuilder
from meshtool.gltf.features import (LABEL, face_flags, flag_attribute, mark_primitive,
                                    strip_features, vertex_max)
from meshtool.render.flags import load_for_render, read_gltf_flags

REPO = Path(__file__).resolve().parent.parent
JS = REPO / "tests" / "js"
GLTF_INPUTS = [p for p in shared_mesh_files() if p.suffix.lower() in (".gltf", ".glb")]


def _survival():
    from meshtool import downstream     # the survival matrix's face matcher
    return downstream


def _need(*packages):
    node = shutil.which("node")
    missing = [p for p in packages if not (JS / "node_modules" / p / "package.json").is_file()]
    if node is None or missing:
        msg = f"node or npm packages missing ({', '.join(missing) or 'node'}): cd tests/js && npm ci"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    return node


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    """data/default.ply (as GLB) and every shared glTF asset in the features layout: {output
    name: (output, the bake's flags of the input)}."""
    out = tmp_path_factory.mktemp("features")
    inputs = [REPO / "data" / "default.ply", *GLTF_INPUTS]
    results = meshtool.bake_files(inputs, out, format="glb", gltf_layout="features", jobs=1,
                                  summary=False)
    assert all(r.status == "baked" for r in results), [(r.input, r.error) for r in results]
    files = {}
    for r in results:
        flags = meshtool.bake(meshtool.load(r.input)).normalize
        files[Path(r.output).name] = (Path(r.output), flags)
    return files


def _primitive_flags(path):
    """meshtool's per-face flags of every triangle primitive, in document order."""
    doc = read_document(path)
    return [face_flags(doc, prim) for m in doc.json["meshes"] for prim in m["primitives"]
            if prim.get("mode", 4) == 4]


def test_meshtool_reads_the_flags_back(baked):
    """load_for_render (what render and the flag readers use) gives the bake's flags per
    face, in the canonical face order of the output (= the input's)."""
    for name, (path, want) in baked.items():
        mesh = meshtool.load(path, normals="file")
        got = read_gltf_flags(path, mesh)
        np.testing.assert_array_equal(got, want, err_msg=name)
    path, want = baked["default.ply.glb"]
    mesh, flags = load_for_render(path)
    np.testing.assert_array_equal(flags, want)
    assert 0 < flags.sum() < len(flags)


def test_gltf_transform_reads_feature_ids_and_property_attributes(baked, tmp_path):
    """gltf-transform's EXT_mesh_features / EXT_structural_metadata classes: meshtool's set
    (2 features, the label, attribute 0) on every triangle primitive, per-face IDs equal to
    the flags, eta and bound as FLOAT32 SCALAR properties of class meshtool_face; a document
    gltf-transform writes back keeps the flags per face (by position)."""
    node = _need("@gltf-transform/core", "@gltf-transform/extensions")
    paths = [p for p, _ in baked.values()]
    run = subprocess.run([node, str(JS / "features_read.mjs"), "--write", str(tmp_path),
                          *map(str, paths)], capture_output=True, text=True, timeout=600, cwd=JS)
    assert run.returncode == 0, run.stderr[-3000:]
    reports = [json.loads(line) for line in run.stdout.splitlines()]
    assert len(reports) == len(paths)
    sv = _survival()
    for rep in reports:
        path = Path(rep["file"])
        if "error" in rep:      # the image Lantern.gltf lacks: kept as a reference, unreadable
            assert path.name == "Lantern.gltf.glb", rep
            continue
        assert {"EXT_mesh_features", "EXT_structural_metadata"} <= set(rep["extensionsUsed"])
        ours = _primitive_flags(path)
        assert len(ours) == len(rep["primitives"])
        for prim, flags in zip(rep["primitives"], ours):
            assert prim["sets"] == [{"label": LABEL, "featureCount": 2, "attribute": 0}]
            np.testing.assert_array_equal(np.array(prim["faceIds"]), flags.astype(int))
            (pa,) = prim["propertyAttributes"]
            assert pa["class"] == "meshtool_face" and pa["schemaId"] == "meshtool"
            for key, attr in (("eta", "_ETA"), ("bound", "_BOUND")):
                assert pa["properties"][key]["attribute"] == attr
                assert (pa["properties"][key]["type"], pa["properties"][key]["componentType"]) \
                    == ("SCALAR", "FLOAT32")
        back = sv.survival(sv.face_flags(path), sv.face_flags(rep["written"]))
        assert back["fraction"] == 1.0 and back["faces"] == back["faces_reference"], rep["file"]


def test_gltfpack_default_keeps_the_per_face_feature_ids(baked, tmp_path):
    """gltfpack 1.3, default options: the extension objects, extras, _ETA and _BOUND are
    gone, _FEATURE_ID_0 stays; every face of its output sits where a baked face with the same
    flag sat. It drops faces that its quantized positions make degenerate (Lantern: 8 of
    5,394; MetalRoughSpheres: 196 of 1,040,409)."""
    _need("gltfpack")
    sv = _survival()
    gltfpack = JS / "node_modules" / ".bin" / "gltfpack"
    for name, (path, _) in baked.items():
        dst = tmp_path / name
        run = subprocess.run([str(gltfpack), "-i", str(path), "-o", str(dst)],
                             capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr[-2000:]
        doc = read_document(dst).json
        assert "EXT_mesh_features" not in (doc.get("extensionsUsed") or [])
        got = sv.survival(sv.face_flags(path), sv.face_flags(dst))
        assert got["fraction"] == 1.0, (name, got)
        assert got["faces"] >= 0.995 * got["faces_reference"], (name, got)


def test_a_features_file_through_gltfpack_still_gives_flags_to_render(baked, tmp_path):
    _need("gltfpack")
    path, want = baked["default.ply.glb"]
    dst = tmp_path / "packed.glb"
    subprocess.run([str(JS / "node_modules" / ".bin" / "gltfpack"), "-i", str(path), "-o",
                    str(dst)], check=True, capture_output=True, timeout=300)
    mesh, flags = load_for_render(dst)
    assert flags is not None and len(flags) == mesh.n_faces
    assert flags.sum() == want.sum()                   # faces reordered, none lost


def test_vertex_max_is_the_largest_over_the_faces_of_each_vertex():
    #   0---1---3      face 0 = (0, 1, 2): 0.5, face 1 = (1, 3, 2): inf; vertex 4 unused
    #    \  |  /
    #      2
    faces = np.array([[0, 1, 2], [1, 3, 2]])
    got = vertex_max(faces, np.array([0.5, np.inf]), 5)
    f32max = np.finfo(np.float32).max
    np.testing.assert_array_equal(got, np.array([0.5, f32max, f32max, f32max, 0], np.float32))
    assert got.dtype == np.float32
    np.testing.assert_array_equal(vertex_max(faces, np.array([np.nan, 0.1]), 4)[0], f32max)


def _prim(extensions=None, **attrs):
    p = {"attributes": {"POSITION": 0, **attrs}, "mode": 4}
    if extensions is not None:
        p["extensions"] = extensions
    return p


def test_flag_attribute_rules():
    assert flag_attribute(_prim()) is None
    assert flag_attribute(_prim(_FEATURE_ID_0=1)) == "_FEATURE_ID_0"     # gltfpack's leftovers
    other = {"EXT_mesh_features": {"featureIds": [{"featureCount": 9, "attribute": 0,
                                                   "label": "buildings"}]}}
    assert flag_attribute(_prim(other, _FEATURE_ID_0=1)) is None          # someone else's IDs
    ours = {"EXT_mesh_features": {"featureIds": [
        {"featureCount": 9, "attribute": 0, "label": "buildings"},
        {"featureCount": 2, "attribute": 1, "label": LABEL}]}}
    assert flag_attribute(_prim(ours, _FEATURE_ID_0=1, _FEATURE_ID_1=2)) == "_FEATURE_ID_1"
    assert flag_attribute(_prim(ours, _FEATURE_ID_0=1)) is None          # declared, absent


def test_marking_keeps_other_feature_ids_and_replaces_its_own():
    """A primitive with another tool's _FEATURE_ID_0 gets meshtool's set as _FEATURE_ID_1;
    marking it again (a rebake) replaces meshtool's set, never duplicates it."""
    doc = {}
    out = BufferBuilder(doc)
    acc = {"ids": 7, "_ETA": 8, "_BOUND": 9}
    other = {"featureCount": 9, "attribute": 0, "label": "buildings"}
    prim = _prim({"EXT_mesh_features": {"featureIds": [dict(other)]}}, _FEATURE_ID_0=5)
    mark_primitive(prim, acc, 0)
    for _ in range(2):
        assert prim["attributes"] == {"POSITION": 0, "_FEATURE_ID_0": 5, "_FEATURE_ID_1": 7,
                                      "_ETA": 8, "_BOUND": 9}
        assert prim["extensions"]["EXT_mesh_features"]["featureIds"] == [
            other, {"featureCount": 2, "attribute": 1, "label": LABEL}]
        assert prim["extensions"]["EXT_structural_metadata"] == {"propertyAttributes": [0]}
        mark_primitive(strip_features(prim), acc, 0)
    assert out.size == 0


def test_face_flags_normalize_where_corners_disagree(tmp_path):
    """A face whose corners hold different IDs (a tool welded across the flags) reads as
    normalize = 1, the safe side; only three zeros mean skip."""
    doc = {"asset": {"version": "2.0"}}
    out = BufferBuilder(doc)
    pos = out.accessor(np.zeros((4, 3), np.float32), "VEC3")
    ids = out.accessor(np.array([[0], [0], [0], [1]], np.uint8), "SCALAR")
    idx = out.accessor(np.array([[0], [1], [2], [0], [1], [3]], np.uint16), "SCALAR")
    prim = {"attributes": {"POSITION": pos, "_FEATURE_ID_0": ids}, "indices": idx, "mode": 4}
    doc.update(buffers=[{"byteLength": len(out.blob())}], meshes=[{"primitives": [prim]}])
    d = Document(json=doc, buffers=[out.blob()], path=str(tmp_path / "x.gltf"))
    np.testing.assert_array_equal(face_flags(d, prim), [False, True])


def test_rebaking_a_features_file_replaces_its_own_data(baked, tmp_path):
    """A features output baked again in the features layout: one meshtool set, one class,
    one property attribute, the same flags."""
    path, want = baked["Suzanne.gltf.glb"]
    again = meshtool.save(meshtool.bake(meshtool.load(path)), tmp_path / "again.glb",
                          gltf_layout="features")
    doc = read_document(again).json
    prim = doc["meshes"][0]["primitives"][0]
    assert sorted(k for k in prim["attributes"] if k.startswith("_")) == \
        ["_BOUND", "_ETA", "_FEATURE_ID_0"]
    assert len(prim["extensions"]["EXT_mesh_features"]["featureIds"]) == 1
    meta = doc["extensions"]["EXT_structural_metadata"]
    assert list(meta["schema"]["classes"]) == ["meshtool_face"]
    assert len(meta["propertyAttributes"]) == 1
    np.testing.assert_array_equal(_primitive_flags(again)[0], want)


def test_glb_chunks_are_8_byte_aligned_with_structural_metadata(baked):
    """EXT_structural_metadata: the JSON chunk is padded so that the BIN chunk starts, and the
    BIN chunk ends, on 8-byte boundaries of the file; the buffer's byteLength is the chunk's."""
    for name, (path, _) in baked.items():
        data = path.read_bytes()
        (jlen,) = struct.unpack_from("<I", data, 12)
        assert (20 + jlen) % 8 == 0, name
        blen, _ = struct.unpack_from("<II", data, 20 + jlen)
        assert blen % 8 == 0 and (28 + jlen + blen) == len(data), name
        doc = json.loads(data[20:20 + jlen])
        assert doc["buffers"][0]["byteLength"] == blen


def test_cli_and_api_layout_choice(tmp_path, capsys):
    src = REPO / "data" / "default.ply"
    assert main(["bake", str(src), "-o", str(tmp_path / "o"), "--format", "glb",
                 "--gltf-layout", "features", "-q"]) == 0
    out = tmp_path / "o" / "default.ply.glb"
    prim = read_document(out).json["meshes"][0]["primitives"][0]
    assert flag_attribute(prim) == "_FEATURE_ID_0"
    assert main(["bake", str(src), "-o", str(tmp_path / "p"), "--gltf-layout", "tiles"]) == 2
    assert "features" in capsys.readouterr().err
    result = meshtool.bake(meshtool.load(src))
    with pytest.raises(BadParameterError, match="choose split, portable or features"):
        meshtool.save(result, tmp_path / "x.glb", gltf_layout="tiles")
    with pytest.raises(BadParameterError, match="choose split, portable or features"):
        meshtool.bake_files([src], tmp_path / "q", gltf_layout="tiles")
