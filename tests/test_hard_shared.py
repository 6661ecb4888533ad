"""The real files with known problems in ../shared/data/meshes (MANIFEST.md) are part of the
hard-input suite (issue 7): each loads with defined flags and a counted warning where
something was wrong, and the bake CLI bakes all of them."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from meshtool.criteria import face_criteria
from meshtool.guard import decide_normalize

# path -> (faces, what MANIFEST.md says is wrong with it)
KNOWN = {
    "gltf/assimp/BoxBadNormals.glb": (12, "4 zero-length and 8 non-unit authored normals"),
    "gltf/Lantern-glTF-Quantized/Lantern.gltf": (5394, "missing Lantern_baseColor.png; int8 normals"),
    "obj/assimp/regr01/regr01.obj": (2710, "non-UTF-8 byte 0xE6; 4 zero-area faces"),
    "off/pmp/beetle.off": (9664, "binary OFF"),
    "obj/trimesh/capsule/capsule.obj": (10200, "200 zero-area faces, non-manifold"),
    "off/cgal/all_degen.off": (7, "every face degenerate"),
    "obj/geometry-central/hourglass_ico.obj": (40, "non-manifold vertex"),
    "obj/geometry-central/moebius.obj": (448, "non-orientable"),
    "obj/trimesh/joined_tetrahedra.obj": (8, "non-manifold edges, duplicate face"),
    "stl/thingi10k/61460.stl": (112, "7 zero facet normals, duplicate faces"),
    "stl/assimp/Wuson.stl": (3732, "3732 zero facet normals"),
    "ply/assimp/Wuson.ply": (3732, "header line without 'comment'"),
    "stl/trimesh/torus.STL": (8700, "binary STL whose header starts with 'solid'"),
    "stl/assimp/triangle_with_two_solids.stl": (2, "two solid blocks"),
    "gltf/TriangleWithoutIndices-glTF/TriangleWithoutIndices.gltf": (1, "single triangle, no indices"),
    "obj/assimp/concave_polygon/concave_polygon.obj": (64, "one concave 66-gon"),
}


@pytest.fixture(scope="module")
def load():
    from meshtool.loading import load
    return load


def _flags(mesh):
    crit = face_criteria(mesh.corner_normals)
    d = decide_normalize(crit, face_degenerate=mesh.face_degenerate)
    return np.asarray(d.normalize), crit


@pytest.mark.parametrize("rel", sorted(KNOWN))
def test_known_problem_file_loads_with_defined_flags(load, shared_meshes, rel):
    n_faces, why = KNOWN[rel]
    mesh = load(shared_meshes / rel)
    assert mesh.n_faces == n_faces, why
    normalize, crit = _flags(mesh)
    undefined = ~np.isfinite(crit.eta)
    # normals are unit wherever they are defined; where they cannot be (a vertex with only
    # degenerate faces) the face's criteria are undefined (+inf), it normalizes, and a
    # warning counts it
    cn = mesh.corner_normals[~undefined]
    assert np.isfinite(cn).all(), why
    assert np.allclose(np.linalg.norm(cn, axis=2), 1, atol=1e-6), why
    assert normalize[mesh.face_degenerate].all()
    assert normalize[undefined].all()
    assert not np.isnan(crit.eta).any() and not np.isnan(crit.bound).any()
    if undefined.any():
        _warning(mesh, "undefined")


def _warning(mesh, *words):
    for w in mesh.warnings:
        if all(x in w.lower() for x in words) and re.search(r"\d", w):
            return w
    raise AssertionError(f"no counted warning about {words}: {mesh.warnings!r}")


def test_box_bad_normals_warns_with_the_count(load, shared_meshes):
    mesh = load(shared_meshes / "gltf/assimp/BoxBadNormals.glb")
    w = _warning(mesh, "zero")
    assert w.startswith("4 "), w                # the 4 zero-length authored normals
    w = _warning(mesh, "unit length")
    assert w.startswith("4 "), w                # and 4 of length 0.1 (MANIFEST.md: 8 non-unit
    #                                             counts the zero ones too)


def test_degenerate_counts_of_real_files(load, shared_meshes):
    all_degen = load(shared_meshes / "off/cgal/all_degen.off")
    assert all_degen.face_degenerate.all()
    assert _flags(all_degen)[0].all()
    capsule = load(shared_meshes / "obj/trimesh/capsule/capsule.obj")
    assert capsule.face_degenerate.sum() >= 1
    assert _flags(capsule)[0][capsule.face_degenerate].all()


def test_lantern_quantized_normals_are_unit_and_geometry_loads(load, shared_meshes):
    mesh = load(shared_meshes / "gltf/Lantern-glTF-Quantized/Lantern.gltf")
    assert np.allclose(np.linalg.norm(mesh.corner_normals, axis=2), 1, atol=1e-12)


def test_bake_cli_bakes_every_known_problem_file(load, shared_meshes, tmp_path):
    src = tmp_path / "problems"
    src.mkdir()
    direct = []                       # a .gltf needs its .bin beside it: given as a file
    for k, rel in enumerate(sorted(KNOWN)):
        target = shared_meshes / rel
        if target.suffix == ".gltf":
            direct.append(str(target))
        else:
            (src / f"{k:02d}{target.suffix}").symlink_to(target)
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "meshtool", "bake", str(src), *direct,
                          "-o", str(out), "--jobs", "1", "--quiet"],
                         capture_output=True, text=True, timeout=300)
    summary = json.loads((out / "summary.json").read_text())
    failed = [f for f in summary["files"] if f["status"] != "baked"]
    assert res.returncode == 0 and not failed, (res.stderr, failed)
    assert "Traceback" not in res.stderr
    faces = sorted(f["faces"] for f in summary["files"])
    assert faces == sorted(n for n, _ in KNOWN.values())
