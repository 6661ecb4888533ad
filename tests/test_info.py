"""``meshtool info``: per-file summary, JSON figures checked against the API, errors per file."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import hardcases as hc
import meshtool
from meshtool.cli.info import mesh_summary


def run_info(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "meshtool", "info", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("info")
    v, f, n = hc.base_mesh(8, curvature=0.5)
    good = hc.write(d, "good.ply", hc.ply_ascii(v, f, None, scalar="double"))
    authored = hc.write(d, "authored.ply", hc.ply_ascii(v, f, n, scalar="double"))
    corrupt = hc.write(d, "corrupt.ply", b"ply\nformat ascii 1.0\nelement vertex 9\nend_hea")
    return {"good": good, "authored": authored, "corrupt": corrupt,
            "missing": d / "missing.obj", "dir": d}


def test_json_figures_match_the_api(files):
    out = run_info(files["good"], files["authored"], "--json", "--threshold", "0.01")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert [d["path"] for d in data] == [str(files["good"]), str(files["authored"])]
    # no normals in the file: the default policy's crease split, which splits nothing here
    # (no edge sharper than 30 deg): the angle-weighted normals; the authored ones: the file's
    assert data[0]["normals_source"] == "angle" and data[1]["normals_source"] == "file"
    for d, path in zip(data, (files["good"], files["authored"])):
        mesh = meshtool.load(path)
        # the criteria of the normals as the bake stores them (float32)
        crit = meshtool.face_criteria(mesh.corner_normals.astype(np.float32).astype(np.float64))
        area = mesh.face_areas()
        baked = meshtool.bake(mesh, threshold=0.01)
        assert d["flags"]["faces_normalize"] == int(baked.normalize.sum())
        from meshtool.guard import flags_digest
        assert d["flags"]["sha256"] == flags_digest(baked.normalize)
        assert d["faces"] == mesh.n_faces == 98 and d["vertices"] == 64
        for name in ("eta", "bound", "eta-quadratic", "eta-linear"):
            v = crit.get(name)
            skip = (v <= 0.01) & ~mesh.face_degenerate
            c = d["criteria"][name]
            assert c["skip_faces"] == int(skip.sum())
            assert c["skip_rate"] == pytest.approx(skip.mean(), abs=1e-15)
            assert c["skip_rate_area"] == pytest.approx(area[skip].sum() / area.sum(), rel=1e-12)
            assert c["quantiles"]["p50"] == pytest.approx(float(np.median(v)), rel=1e-12)
            assert c["quantiles"]["max"] == pytest.approx(float(v.max()), rel=1e-15)
    # the exact bound lets more faces skip than eta at the same threshold
    assert data[0]["criteria"]["bound"]["skip_faces"] >= data[0]["criteria"]["eta"]["skip_faces"]
    assert 0 < data[0]["criteria"]["eta"]["skip_faces"] < 98


def test_bad_files_give_one_error_line_each_and_exit_1(files):
    out = run_info(files["corrupt"], files["good"], files["missing"])
    assert out.returncode == 1
    errs = sorted(out.stderr.strip().splitlines())       # in the order the files complete
    assert len(errs) == 2, out.stderr
    assert errs[0].startswith(f"error: {files['corrupt']}: ")
    assert errs[1] == f"error: {files['missing']}: no such file or folder"
    assert str(files["good"]) in out.stdout                  # the good file still prints
    assert "skip@0.005" in out.stdout and "eta-quadratic" in out.stdout
    assert str(files["corrupt"]) not in out.stdout


def test_text_summary_and_options(files):
    out = run_info(files["authored"], "--normals", "angle", "--crease-angle", "10",
                   "--threshold", "0.02")
    assert out.returncode == 0, out.stderr
    assert "normals angle+crease" in out.stdout and "skip@0.02" in out.stdout
    assert "98 faces, 64 vertices" in out.stdout


def test_normals_file_on_a_file_without_normals_is_an_error(files):
    out = run_info(files["good"], "--normals", "file")
    assert out.returncode == 1
    assert out.stderr.startswith(f"error: {files['good']}: ")
    assert "normals" in out.stderr


def test_usage_errors_exit_2(files):
    assert run_info(files["good"], "--crease-angle", "0").returncode == 2
    assert run_info(files["good"], "--crease-angle", "abc").returncode == 2
    assert run_info(files["good"], "--threshold", "-1").returncode == 2
    assert run_info(files["good"], "--normals", "smooth").returncode == 2
    assert run_info().returncode == 2


def test_folder_input(files):
    out = run_info(files["dir"], "--json")
    assert out.returncode == 1                     # the corrupt file inside
    paths = [d["path"] for d in json.loads(out.stdout)]
    assert str(files["good"]) in paths and str(files["authored"]) in paths


def test_mesh_summary_counts_degenerate_and_undefined():
    v, f, _ = hc.base_mesh(4)
    v = np.vstack([v, [[np.nan, 0, 0]]])
    f = np.vstack([f, [[0, 0, 1], [0, 1, len(v) - 1]]])
    from meshtool.io.base import RawMesh
    from meshtool.normals import compute_normals
    mesh = compute_normals(RawMesh(vertices=v, faces=f, normals=None, format="ply", path="m.ply"))
    s = mesh_summary(mesh, threshold=1.0)
    assert s["degenerate_faces"] == 2 and s["undefined_faces"] == 1
    assert s["criteria"]["eta"]["infinite"] == 1
    assert s["criteria"]["eta"]["skip_faces"] == len(f) - 2     # degenerate never skip
    assert any("non-finite" in w for w in s["warnings"])


def test_bundled_default_mesh_summary():
    """``meshtool info data/default.ply`` (the bundled mesh of the README) prints its per-face
    summary: face and vertex counts of the file and one row per criterion whose median is
    the API's."""
    from pathlib import Path
    path = Path(__file__).resolve().parent.parent / "data" / "default.ply"
    out = run_info(path)
    assert out.returncode == 0, out.stderr
    mesh = meshtool.load(path)
    crit = meshtool.face_criteria(mesh.corner_normals.astype(np.float32).astype(np.float64))
    assert f"{mesh.n_faces:,} faces, {len(mesh.vertices):,} vertices" in out.stdout
    rows = {line.split()[0]: line.split() for line in out.stdout.splitlines()[2:] if line.strip()}
    for name in ("eta", "eta-quadratic", "eta-linear", "bound"):
        p50 = float(rows[name][3])
        assert p50 == pytest.approx(float(np.median(crit.get(name))), rel=5e-3), name


def test_world_instances_and_mesh_space_faces_are_both_named(shared_meshes):
    """SimpleMeshes.gltf places one mesh (1 triangle) under two nodes: info lists 2 faces as
    placed (world instances), and says the mesh holds 1, as bake counts it; ``faces`` is the
    mesh-space count, as load() and bake() list them."""
    from meshtool.info import info_files
    path = shared_meshes / "gltf" / "SimpleMeshes-glTF" / "SimpleMeshes.gltf"
    (rec,) = info_files([path], jobs=1)
    s = rec.summary
    assert s["faces"] == s["faces_mesh_space"] == 1 and s["faces_world_instances"] == 2
    from meshtool.cli.info import format_summary
    assert ("2 faces as placed by its nodes (world instances; 1 in its meshes, each primitive "
            "once, as bake counts them)") in format_summary(s)
    (one,) = info_files([shared_meshes / "ply" / "assimp" / "cube.ply"], jobs=1)
    assert "faces_mesh_space" not in one.summary
