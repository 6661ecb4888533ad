"""Baked outputs of hard inputs are valid files (issue 7): a renderer trusts what meshtool
wrote. glTF outputs pass the Khronos glTF-Validator with zero errors; PLY outputs parse with
plyfile and carry a defined 0/1 flag on every face."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import hardcases as hc

JS = Path(__file__).resolve().parent / "js"
V, F, N = hc.base_mesh()


def _validate(paths):
    node = shutil.which("node")
    if node is None or not (JS / "node_modules" / "gltf-validator").is_dir():
        pytest.skip("node or the gltf-validator npm package is missing (cd tests/js && npm install)")
    out = subprocess.run([node, str(JS / "validate.mjs"), *map(str, paths)], capture_output=True,
                         text=True, timeout=120, cwd=JS)
    assert out.returncode == 0, out.stderr
    return {Path(r["file"]).name: r for r in map(json.loads, out.stdout.splitlines())}


def _bake(src, out, *extra):
    from meshtool.cli import main
    rc = main(["bake", str(src), "-o", str(out), "--jobs", "1", "--quiet", *extra])
    assert rc == 0
    return out


def _errors(report):
    return [(m["code"], m["message"]) for m in report["messages"] if m["severity"] == 0]


def _normal_accessors(glb: Path) -> set:
    import pygltflib
    g = pygltflib.GLTF2().load(str(glb))
    return {p.attributes.NORMAL for m in g.meshes for p in m.primitives
            if p.attributes.NORMAL is not None}


def _new_or_normal_errors(out_report, in_report, glb: Path):
    """Errors meshtool is responsible for: any error code the input did not have, and any
    error at an accessor the output's primitives read as NORMAL (what a renderer uses).
    Errors the input already had in content meshtool keeps (e.g. the replaced NORMAL accessor
    left in the file) are the input's."""
    had = {c for c, _ in _errors(in_report)}
    normals = {f"/accessors/{k}" for k in _normal_accessors(glb)}
    bad = []
    for m in out_report["messages"]:
        if m["severity"] != 0:
            continue
        ptr = m.get("pointer") or ""
        if m["code"] not in had or any(ptr == a or ptr.startswith(a + "/") for a in normals) \
                or ptr.endswith("/attributes/NORMAL"):
            bad.append((m["code"], ptr, m["message"]))
    return bad


def _degenerate_only_vertices():
    """The patch plus three collinear vertices used by one zero-area face only."""
    v = np.vstack([V, [[5.0, 5, 5], [6, 6, 6], [7, 7, 7]]])
    f = np.vstack([F, [[16, 17, 18]]])
    return v, f


@pytest.mark.parametrize("layout", ["split", "portable"])
def test_glb_with_bad_authored_normals_bakes_to_a_valid_glb(tmp_path, layout):
    n = N.copy()
    n[3] = 0.0
    n[5] = [0, 0, 7.0]
    n[9] = np.nan
    src = tmp_path / "in"
    hc.write(src, "bad.glb", hc.glb_bytes(V, F, n))
    hc.write(src, "q8.glb", hc.glb_bytes(V, F, N, normal_type="int8"))
    hc.write(src, "q16.glb", hc.glb_bytes(V, F, N, normal_type="int16"))
    out = _bake(src, tmp_path / "out", "--gltf-layout", layout)
    reports = _validate(sorted(out.glob("*.glb")))
    inputs = _validate(sorted(src.glob("*.glb")))
    assert sorted(reports) == ["bad.glb", "q16.glb", "q8.glb"]
    assert _errors(inputs["bad.glb"])            # the input is invalid (NaN, non-unit NORMAL)
    for name, rep in reports.items():
        assert rep["fatal"] is None
        assert _new_or_normal_errors(rep, inputs[name], out / name) == [], name
    assert _errors(reports["q8.glb"]) == [] and _errors(reports["q16.glb"]) == []


@pytest.mark.parametrize("layout", ["split", "portable"])
def test_glb_with_degenerate_only_vertices_bakes_to_a_valid_glb(tmp_path, layout):
    v, f = _degenerate_only_vertices()
    src = tmp_path / "in"
    hc.write(src, "deg.glb", hc.glb_bytes(v, f, None))
    out = _bake(src, tmp_path / "out", "--gltf-layout", layout)
    assert _errors(_validate([src / "deg.glb"])["deg.glb"]) == []     # a valid input
    rep = _validate([out / "deg.glb"])["deg.glb"]
    assert rep["fatal"] is None and _errors(rep) == [], _errors(rep)[:3]
    # the placeholder (0, 0, 1) is written there; the zero-area face normalizes
    summary = json.loads((out / "summary.json").read_text())["files"][0]
    assert any("written with NORMAL (0, 0, 1)" in w for w in summary["warnings"])
    assert summary["faces_normalize"] >= 1


def test_ply_outputs_of_hard_geometry_have_a_defined_flag_per_face(tmp_path):
    from plyfile import PlyData
    src = tmp_path / "in"
    v, f = _degenerate_only_vertices()
    vn = V.copy()
    vn[4, 0] = np.nan
    hc.write(src, "deg.ply", hc.ply_ascii(v, f))
    hc.write(src, "nan.ply", hc.ply_ascii(vn, F))
    hc.write(src, "big.ply", hc.ply_ascii(V * 1e30, F))
    out = _bake(src, tmp_path / "out")
    for name, n_faces in (("deg.ply", len(f)), ("nan.ply", len(F)), ("big.ply", len(F))):
        face = PlyData.read(str(out / name))["face"]
        flags = np.asarray(face["normalize"])
        assert face.count == n_faces
        assert set(np.unique(flags)) <= {0.0, 1.0}, name
        eta = np.asarray(face["eta"])
        assert not np.isnan(eta).any(), name                      # +inf where undefined
        assert (flags[~np.isfinite(eta)] == 1).all(), name
    deg = PlyData.read(str(out / "deg.ply"))["face"]
    assert np.asarray(deg["normalize"])[-1] == 1.0                # the zero-area face


def test_non_ascii_vertex_property_name_is_dropped_not_a_crash(tmp_path):
    """Found by the long fuzz run: a corrupt PLY whose ``nz`` became ``n\\xff`` was read with a
    vertex attribute named 'nÿ', and the PLY writer's ASCII header raised UnicodeEncodeError."""
    from plyfile import PlyData
    data = hc.ply_binary(V, F, N).replace(b"property float nz", b"property float n\xff")
    src = hc.write(tmp_path / "in", "odd.ply", data)
    out = _bake(src, tmp_path / "out")
    ply = PlyData.read(str(out / "odd.ply"))
    names = [p.name for p in ply["vertex"].properties]
    assert names[:6] == ["x", "y", "z", "nx", "ny", "nz"]
    assert all(n.isascii() for n in names)
    assert ply["face"].count == len(F)


def test_ply_with_degenerate_only_vertices_bakes_to_a_valid_glb(tmp_path):
    """The Mesh -> glTF path (``--format glb`` from a PLY) writes the placeholder too."""
    v, f = _degenerate_only_vertices()
    src = hc.write(tmp_path / "in", "deg.ply", hc.ply_ascii(v, f))
    out = _bake(src, tmp_path / "out", "--format", "glb")
    rep = _validate([out / "deg.ply.glb"])["deg.ply.glb"]       # the output naming rule
    assert rep["fatal"] is None and _errors(rep) == [], _errors(rep)[:3]
