"""`meshtool bake` in a subprocess: exit codes, error lines, reruns, inputs untouched, SIGKILL."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent


def run(*args, timeout=120):
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "meshtool", "bake", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=env, cwd=REPO)


def _sphere(path, subdiv=2, radius=1.0):
    import trimesh
    s = trimesh.creation.icosphere(subdiv, radius=radius)
    s.export(str(path))
    return s


def _digest(folder):
    return {p.relative_to(folder): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _read_ply(path):
    import plyfile
    return plyfile.PlyData.read(str(path), known_list_len={"face": {"vertex_indices": 3}})


@pytest.fixture
def folder(tmp_path):
    src = tmp_path / "in"
    (src / "sub").mkdir(parents=True)
    _sphere(src / "a.ply", 2)
    _sphere(src / "sub" / "b.obj", 1)
    (src / "broken.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 9\n"
                                     b"property float x\nend_header\n\x00\x01")
    return src


def test_batch_with_a_corrupt_file(folder, tmp_path):
    out = tmp_path / "out"
    before = _digest(folder)
    r = run(folder, "-o", out, "-j", "2")
    assert r.returncode == 1, r.stderr
    errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith(f"error: {folder / 'broken.ply'}: ")
    assert "Traceback" not in r.stderr
    a, b = _read_ply(out / "a.ply"), _read_ply(out / "sub" / "b.obj.ply")    # mirrored paths
    assert a["face"].count == 320 and b["face"].count == 80
    assert not (out / "broken.ply").exists()
    summary = json.loads((out / "summary.json").read_text())
    files = {Path(f["input"]).name: f for f in summary["files"]}
    assert files["broken.ply"]["status"] == "failed" and files["broken.ply"]["error"]
    fa = files["a.ply"]
    assert fa["status"] == "baked" and fa["faces"] == 320
    assert fa["faces_normalize"] == int(a["face"]["normalize"].sum())
    assert fa["skip_rate"] == pytest.approx(1 - fa["faces_normalize"] / 320)
    for key in ("input", "output", "skip_rate_area", "seconds", "error", "warnings"):
        assert key in fa
    assert summary["totals"] == {**summary["totals"], "files": 3, "baked": 2, "failed": 1}
    assert _digest(folder) == before                       # inputs untouched
    assert "\x1b[" not in r.stderr                         # no progress bar off a terminal


def test_rerun_skips_up_to_date_outputs(folder, tmp_path):
    (folder / "broken.ply").unlink()
    out = tmp_path / "out"
    assert run(folder, "-o", out).returncode == 0
    stamp = {p: p.stat().st_mtime_ns for p in out.rglob("*.ply")}
    r = run(folder, "-o", out, "-q")
    assert r.returncode == 0 and r.stdout == "" and r.stderr == ""
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.ply")} == stamp
    summary = json.loads((out / "summary.json").read_text())
    assert {f["status"] for f in summary["files"]} == {"up to date"}
    assert summary["totals"]["up_to_date"] == 2
    assert {f["reason"] for f in summary["files"]} == {"outputs verified (sizes, checksums)"}
    assert all(f["faces"] for f in summary["files"])        # statistics kept from the record
    # the same through the API (what the CLI calls): other parameters or overwrite -> rebaked
    from meshtool.batch import bake_files
    assert {r.status for r in bake_files([folder], out, jobs=1)} == {"up to date"}
    res = bake_files([folder], out, jobs=1, threshold=0.01)
    assert {r.status for r in res} == {"baked"}
    assert {r.reason for r in res} == {"parameters changed (threshold 0.005 -> 0.01)"}
    assert {r.status for r in bake_files([folder], out, jobs=1, threshold=0.01)} == {"up to date"}
    assert {r.status for r in bake_files([folder], out, jobs=1, threshold=0.01,
                                         overwrite=True)} == {"baked"}
    (folder / "a.ply").write_bytes((folder / "a.ply").read_bytes() + b"")   # touched input
    os.utime(folder / "a.ply", ns=(time.time_ns(), time.time_ns()))
    st = {Path(r.input).name: r.status for r in bake_files([folder], out, jobs=1, threshold=0.01)}
    assert st == {"a.ply": "baked", "b.obj": "up to date"}


def test_output_folder_equal_to_input_folder(folder):
    (folder / "broken.ply").unlink()
    before = _digest(folder)
    r = run(folder, "-o", folder)
    # a.ply -> a.ply would overwrite an input: refused for that file; b.obj -> b.obj.ply is new
    assert r.returncode == 1
    errs = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert len(errs) == 1 and "a.ply" in errs[0] and "is an input" in errs[0]
    after = _digest(folder)
    for k, v in before.items():
        assert after[k] == v
    assert _read_ply(folder / "sub" / "b.obj.ply")["face"].count == 80


@pytest.mark.slow
def test_sigkill_leaves_no_partial_output(tmp_path):
    import trimesh
    src = tmp_path / "in"
    src.mkdir()
    big = trimesh.creation.icosphere(6)                    # 81,920 faces, ~2.6 MB output
    big.export(str(src / "big0.ply"))
    for i in range(1, 4):
        (src / f"big{i}.ply").write_bytes((src / "big0.ply").read_bytes())
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    rng = np.random.default_rng(0)
    for attempt in range(2):
        p = subprocess.Popen([sys.executable, "-m", "meshtool", "bake", str(src), "-o", str(out),
                              "-j", "1", "-q"], env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
        deadline = time.time() + 60
        while time.time() < deadline and p.poll() is None:   # kill once the bake is writing
            if out.is_dir() and any(out.glob("*.ply")) or any(out.glob(".*.meshtool-tmp")):
                break
            time.sleep(0.02)
        time.sleep(float(rng.uniform(0, 0.5)))
        p.send_signal(signal.SIGKILL)
        p.wait()
        for f in out.glob("*.ply"):                         # every visible output is complete
            ply = _read_ply(f)
            assert ply["face"].count == len(big.faces)
            assert ply["face"]["normalize"].shape == (len(big.faces),)
    r = run(src, "-o", out, "-j", "1")
    assert r.returncode == 0, r.stderr
    assert sorted(f.name for f in out.glob("*.ply")) == [f"big{i}.ply" for i in range(4)]
    assert not list(out.glob("*.meshtool-tmp")) and not list(out.glob(".*meshtool-tmp"))


def test_usage_errors_exit_2_missing_and_empty_inputs_exit_1(tmp_path):
    r = run(tmp_path / "missing.ply", "-o", tmp_path / "out")     # one failed file
    assert r.returncode == 1
    assert f"error: {tmp_path / 'missing.ply'}: no such file or folder" in r.stderr.splitlines()
    (tmp_path / "empty").mkdir()
    r = run(tmp_path / "empty", "-o", tmp_path / "out2")
    assert r.returncode == 1 and f"no mesh files found in {tmp_path / 'empty'}" in r.stderr
    assert not (tmp_path / "out2").exists()
    for bad_t in ("-0.1", "1.5", "nan", "abc", "inf"):
        r = run(tmp_path / "empty", "-o", tmp_path / "out2", "--threshold", bad_t)
        assert r.returncode == 2 and "--threshold" in r.stderr, (bad_t, r.stderr)
        assert "Traceback" not in r.stderr
    bad = tmp_path / "scene.json"
    bad.write_text(json.dumps({"lights": [{"type": "directional", "direction": [0, 0, 0]}]}))
    _sphere(tmp_path / "s.ply", 1)
    r = run(tmp_path / "s.ply", "-o", tmp_path / "out", "--scene", bad)
    assert r.returncode == 2 and "direction" in r.stderr


def test_gltf_input_and_transform_warning(shared_meshes, tmp_path):
    box = shared_meshes / "gltf" / "Box-glTF-Binary" / "Box.glb"
    vc = shared_meshes / "gltf" / "VertexColorTest-glTF-Binary" / "VertexColorTest.glb"
    r = run(box, vc, "-o", tmp_path / "out", "-v", "-j", "1")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "Box.glb").read_bytes()[:4] == b"glTF"
    assert "not a rotation times a uniform scale" in r.stderr and "VertexColorTest" in r.stderr
    from meshtool.gltf import read_json
    doc = read_json(tmp_path / "out" / "VertexColorTest.glb")
    warned = [m for m in doc["meshes"] if m["extras"]["meshtool"]["transform_warning"]]
    assert len(warned) == 1                   # one of its two meshes is under scale (1, 1, 0.074)...
    for p in warned[0]["primitives"]:         # ... and all its faces normalize
        assert p["extras"]["meshtool"]["normalize"] is True
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    vcr = next(f for f in summary["files"] if f["input"].endswith("VertexColorTest.glb"))
    assert vcr["warnings"] and vcr["faces_normalize"] >= sum(
        p["extras"]["meshtool"]["faces"] for p in warned[0]["primitives"])
    from meshtool.batch import bake_files
    (res,) = bake_files([box], tmp_path / "ply", format="ply", jobs=1)
    assert res.status == "baked", res.error
    assert _read_ply(tmp_path / "ply" / "Box.glb.ply")["face"].count == 12


def test_internal_error_is_one_line_and_a_traceback_only_with_verbose(tmp_path, monkeypatch):
    """A bug (not a MeshtoolError) in one file: `error: PATH: internal error: TYPE: msg`, exit 1,
    the other file baked; the traceback only with --verbose (in-process, jobs 1)."""
    from click.testing import CliRunner

    import meshtool.bake.file as bake_file_module
    from meshtool.cli.bake import command
    _sphere(tmp_path / "good.ply", 1)
    _sphere(tmp_path / "bug.ply", 1)
    real = bake_file_module.bake         # what meshtool.bake.bake_file calls per file

    def buggy(mesh, **kw):
        if mesh.path and mesh.path.endswith("bug.ply"):
            raise RuntimeError("boom")
        return real(mesh, **kw)

    monkeypatch.setattr(bake_file_module, "bake", buggy)
    for flags, traceback in (([], False), (["-v"], True)):
        r = CliRunner().invoke(command, [str(tmp_path / "good.ply"), str(tmp_path / "bug.ply"),
                                         "-o", str(tmp_path / "out"), "-j", "1", "--overwrite",
                                         *flags])
        assert r.exit_code == 1, r.output
        errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
        assert errors == [f"error: {tmp_path / 'bug.ply'}: internal error: RuntimeError: boom"]
        assert ("Traceback" in r.stderr) is traceback
        assert (tmp_path / "out" / "good.ply").is_file() and not (tmp_path / "out" / "bug.ply").exists()
