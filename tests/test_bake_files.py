"""bake_files (the API under the CLI): planning, reruns, collisions, glTF resources."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from meshtool.errors import BadParameterError
from meshtool.batch import bake_files, plan_batch


def _sphere(path, subdiv=1):
    import trimesh
    trimesh.creation.icosphere(subdiv).export(str(path))


def test_output_folder_inside_input_folder_is_not_an_input(tmp_path):
    _sphere(tmp_path / "a.obj")
    out = tmp_path / "baked"
    assert [r.status for r in bake_files([tmp_path], out, jobs=1)] == ["baked"]
    assert [(Path(r.input).name, r.status) for r in bake_files([tmp_path], out, jobs=1)] == [
        ("a.obj", "up to date")]
    assert not (out / "baked").exists()


def test_inputs_sharing_a_stem_both_get_outputs_and_inputs_are_refused(tmp_path):
    """cube.obj and cube.off in one folder: both baked, to cube.obj.ply and cube.off.ply (the
    input's extension is kept unless it is the output's); an output that would be an input is
    refused for that file; an odd name that still collides fails that file."""
    import trimesh
    src = tmp_path / "in"
    src.mkdir()
    _sphere(src / "a.obj")
    _sphere(src / "a.ply")
    trimesh.creation.icosphere(1).export(str(src / "a.off"))
    plan = plan_batch([src], tmp_path / "o")
    assert [(p[0].name, p[1].name, p[2]) for p in plan] == [
        ("a.obj", "a.obj.ply", None), ("a.off", "a.off.ply", None), ("a.ply", "a.ply", None)]
    res = bake_files([src], tmp_path / "o", jobs=1)
    assert [r.status for r in res] == ["baked"] * 3
    assert sorted(p.name for p in (tmp_path / "o").glob("*.ply")) == [
        "a.obj.ply", "a.off.ply", "a.ply"]
    plan = plan_batch([src], src)                      # -o = the input folder
    by = {p[0].name: p for p in plan}
    assert by["a.ply"][1] is None and "is an input" in by["a.ply"][2]
    shutil.copy(src / "a.ply", src / "a.obj.ply")      # a PLY named like another's output
    plan = plan_batch([src], tmp_path / "o2")
    by = {p[0].name: p for p in plan}
    assert by["a.obj.ply"][1] is None and "name collision" in by["a.obj.ply"][2]
    with pytest.raises(BadParameterError, match="unknown output format"):
        bake_files([src], tmp_path / "o", format="obj")


@pytest.mark.parametrize("rel, fmt, name", [
    ("cube.obj", "same", "cube.obj.ply"), ("cube.off", "same", "cube.off.ply"),
    ("cube.ply", "same", "cube.ply"), ("x.glb", "same", "x.glb"), ("x.gltf", "same", "x.gltf"),
    ("cube.ply", "glb", "cube.ply.glb"), ("x.glb", "ply", "x.glb.ply"),
    ("sub/part.STL", "same", "sub/part.STL.ply"), ("CUBE.PLY", "same", "CUBE.PLY"),
    ("x.gltf", "glb", "x.gltf.glb")])
def test_output_naming_rule(rel, fmt, name):
    from meshtool.batch import output_name
    in_fmt = {".obj": "obj", ".off": "off", ".ply": "ply", ".glb": "glb", ".gltf": "gltf",
              ".stl": "stl"}[Path(rel).suffix.lower()]
    assert output_name(rel, in_fmt, fmt) == name


def test_a_missing_input_is_one_failed_file_and_an_empty_set_an_error(tmp_path):
    from meshtool.batch import NoInputError
    _sphere(tmp_path / "a.obj")
    res = bake_files([tmp_path / "nope.ply", tmp_path / "a.obj"], tmp_path / "o", jobs=1)
    assert [r.status for r in res] == ["failed", "baked"]
    assert res[0].error == f"{tmp_path / 'nope.ply'}: no such file or folder"
    (tmp_path / "empty").mkdir()
    with pytest.raises(NoInputError, match=f"no mesh files found in {tmp_path / 'empty'}"):
        bake_files([tmp_path / "empty"], tmp_path / "o2", jobs=1)
    assert not (tmp_path / "o2").exists()          # nothing written


def test_relative_inputs_are_made_absolute(tmp_path, monkeypatch):
    (tmp_path / "in").mkdir()
    _sphere(tmp_path / "in" / "a.obj")
    monkeypatch.chdir(tmp_path)
    (r,) = bake_files(["in"], "out", jobs=1)
    assert r.input == str(tmp_path / "in" / "a.obj") and r.output == str(tmp_path / "out" / "a.obj.ply")


def test_foreign_existing_output_is_not_replaced(tmp_path):
    _sphere(tmp_path / "a.obj")
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "a.obj.ply").write_bytes(b"not mine")
    (r,) = bake_files([tmp_path / "a.obj"], tmp_path / "o", jobs=1)
    assert r.status == "failed" and "not written by meshtool" in r.error
    assert (tmp_path / "o" / "a.obj.ply").read_bytes() == b"not mine"
    (r,) = bake_files([tmp_path / "a.obj"], tmp_path / "o", jobs=1, overwrite=True)
    assert r.status == "baked"


def test_gltf_rerun_and_buffer_names(shared_meshes, tmp_path):
    src = shared_meshes / "gltf" / "BoxInterleaved-glTF" / "BoxInterleaved.gltf"
    out = tmp_path / "o"
    (r,) = bake_files([src], out, jobs=1)
    assert r.status == "baked", r.error
    bins = sorted(p.name for p in out.glob("*.bin"))
    assert len(bins) == 1 and bins[0].startswith("BoxInterleaved.") and bins[0].endswith(
        ".meshtool.bin")
    doc = json.loads((out / "BoxInterleaved.gltf").read_text())
    assert doc["buffers"][0]["uri"] == bins[0]
    (r,) = bake_files([src], out, jobs=1)
    assert r.status == "up to date" and r.faces == 12
    (r,) = bake_files([src], out, jobs=1, threshold=0.5)     # new flags: new buffer, old removed
    assert r.status == "baked"
    assert len(list(out.glob("*.bin"))) == 1


def test_summary_json_is_strict_and_complete(tmp_path):
    _sphere(tmp_path / "a.obj")
    (tmp_path / "bad.stl").write_bytes(b"solid x\nfacet normal 0 0 1\n")
    results = bake_files([tmp_path], tmp_path / "o", jobs=1)
    text = (tmp_path / "o" / "summary.json").read_text()
    assert "Infinity" not in text and "NaN" not in text
    doc = json.loads(text)
    assert doc["schema"] == "meshtool/1" and doc["totals"]["failed"] == 1
    assert [f["status"] for f in doc["files"]] == [r.status for r in results]
    assert all(f["error"] is None for f in doc["files"] if f["status"] == "baked")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_stale_temporaries_of_zombie_and_reused_pids_are_removed(tmp_path):
    """A SIGKILLed worker whose parent died too stays a zombie where PID 1 does not reap (CI
    containers): its temporary file is stale. So is one named with a pid that a process
    started after the file was written now holds. A live writer's file is kept."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from meshtool.io.atomic import TEMP_SUFFIX, remove_stale_temps
    zombie = subprocess.Popen([sys.executable, "-c", "pass"])
    newer = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end:           # exited, not reaped: state Z
            st = Path(f"/proc/{zombie.pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            if st == "Z":
                break
            time.sleep(0.01)
        assert st == "Z"
        z = tmp_path / f".a.ply.{zombie.pid}.k1{TEMP_SUFFIX}"
        reused = tmp_path / f".b.ply.{newer.pid}.k2{TEMP_SUFFIX}"
        live = tmp_path / f".c.ply.{newer.pid}.k3{TEMP_SUFFIX}"
        for f in (z, reused, live):
            f.write_bytes(b"partial")
        hour_ago = time.time() - 3600               # written before `newer` started
        os.utime(reused, (hour_ago, hour_ago))
        assert remove_stale_temps(tmp_path) == 2
        assert sorted(p.name for p in tmp_path.iterdir()) == [live.name]
    finally:
        newer.send_signal(signal.SIGKILL)
        newer.wait()
        zombie.wait()


def test_stale_temporaries_of_dead_runs_only_are_removed(tmp_path):
    import os
    import subprocess
    import sys
    from meshtool.io.atomic import TEMP_SUFFIX, atomic_path, remove_stale_temps
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    (tmp_path / "sub").mkdir()
    stale = tmp_path / "sub" / f".a.ply.{dead}.x1y2z3{TEMP_SUFFIX}"
    live = tmp_path / f".b.ply.{os.getpid()}.q9w8e7{TEMP_SUFFIX}"
    stale.write_bytes(b"partial")
    live.write_bytes(b"being written")
    assert remove_stale_temps(tmp_path) == 1
    assert not stale.exists() and live.exists()
    # a failed write leaves nothing and keeps the old file
    (tmp_path / "c.ply").write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(tmp_path / "c.ply") as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("killed")
    assert (tmp_path / "c.ply").read_bytes() == b"old"
    assert [p.name for p in tmp_path.glob(f"*{TEMP_SUFFIX}")] == [live.name]


_BLAS_ENV_SCRIPT = r'''
import os, sys
from pathlib import Path
if __name__ == "__main__":
    from meshtool.batch import bake_files
    res = bake_files([sys.argv[1]], sys.argv[2], jobs=2)
    assert all(r.status == "baked" for r in res), res
    me = str(os.getpid())
    for d in Path("/proc").iterdir():      # the fork server: a child started for the pool
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes()
        except OSError:
            continue
        if d.name.isdigit() and stat.rsplit(")", 1)[1].split()[1] == me and b"forkserver" in cmd:
            env = (d / "environ").read_bytes().split(b"\0")
            print("server", sorted(e.decode() for e in env if e.split(b"=")[0] in
                                   (b"OPENBLAS_NUM_THREADS", b"MKL_NUM_THREADS")))
    print("caller", os.environ.get("OPENBLAS_NUM_THREADS"), os.environ.get("MKL_NUM_THREADS"))
'''


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("user_value", [None, "3"])
def test_parallel_batch_starts_its_workers_with_single_threaded_blas(tmp_path, user_value):
    """OpenBLAS reads its thread count when numpy is imported, i.e. in the fork server the
    workers come from: that server starts with OPENBLAS/MKL_NUM_THREADS=1 (idle OpenBLAS
    threads spin and took the second core from the other worker), unless the user set them;
    the caller's environment is left as it was."""
    import os
    import subprocess
    import sys
    (tmp_path / "in").mkdir()
    for k in range(3):
        _sphere(tmp_path / "in" / f"s{k}.ply", subdiv=2)
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    if user_value:
        env["OPENBLAS_NUM_THREADS"] = user_value
    script = tmp_path / "run.py"
    script.write_text(_BLAS_ENV_SCRIPT)
    r = subprocess.run([sys.executable, str(script), str(tmp_path / "in"), str(tmp_path / "out")],
                       capture_output=True, text=True, env=env, timeout=300,
                       cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 0, r.stderr
    want = f"OPENBLAS_NUM_THREADS={user_value or 1}"
    assert f"server ['MKL_NUM_THREADS=1', '{want}']" in r.stdout, r.stdout
    assert f"caller {user_value} None" in r.stdout, r.stdout


@pytest.mark.slow
def test_the_readme_example_pasted_into_a_script_runs(tmp_path):
    """The README's API block in a file, run as a script (no ``if __name__ == "__main__":``):
    ``bake_files(["assets/"], "baked/", jobs=2)`` bakes every file of a 3-file folder (the
    pool's workers never run the script again, so it needs no guard)."""
    import re
    import subprocess
    import sys
    repo = Path(__file__).resolve().parents[1]
    (code,) = re.findall(r"```python\n(.*?)```", (repo / "README.md").read_text(), flags=re.S)
    assert 'bake_files(["assets/"], "baked/", jobs=2)' in code
    shutil.copytree(repo / "data", tmp_path / "data")
    (tmp_path / "assets").mkdir()
    for k in range(3):
        _sphere(tmp_path / "assets" / f"s{k}.ply", subdiv=k + 1)
    (tmp_path / "lights.toml").write_text('[[lights]]\ntype = "directional"\n'
                                          'direction = [0, 0, -1]\n')
    (tmp_path / "out").mkdir()
    script = tmp_path / "example.py"
    script.write_text(code + "\nprint('STATUS', [r.status for r in results])\n"
                             "print('ERRORS', [r.error for r in results])\n")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path,
                       env={**__import__("os").environ, "PYTHONPATH": str(repo)})
    assert r.returncode == 0, r.stderr
    assert "STATUS ['baked', 'baked', 'baked']" in r.stdout, r.stdout + r.stderr
    assert "ERRORS [None, None, None]" in r.stdout
    assert sorted(p.name for p in (tmp_path / "baked").glob("*.ply")) == [
        "s0.ply", "s1.ply", "s2.ply"]
    assert r.stderr == "", r.stderr
