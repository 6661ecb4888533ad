"""Crash safety (issue 7): a batch killed with SIGKILL leaves only complete outputs and the
rerun finishes the rest; two runs into one folder do not corrupt files; paths with spaces,
non-ASCII names, symlinks and read-only output folders behave as a user expects."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import hardcases as hc
from conftest import ctrl_c_live

#: whole batches, clusters and killed processes: minutes on 2 cores (CI runs them)
pytestmark = pytest.mark.slow

TEMP_SUFFIX = ".meshtool-tmp"
MANIFEST = ".meshtool-manifest.jsonl"     # meshtool.batch.MANIFEST_NAME: not an output


@pytest.fixture(scope="module")
def baker():
    """The bake CLI as a command line (run from the repository root, like the tests)."""
    return [sys.executable, "-m", "meshtool", "bake"]


def _library(folder: Path, n_files: int, grid: int = 120) -> dict:
    """Binary PLY inputs of ~2 (grid-1)^2 faces each; returns {file name: face count}."""
    folder.mkdir(parents=True, exist_ok=True)
    counts = {}
    for k in range(n_files):
        v, f, n = hc.base_mesh(grid + k, curvature=0.2 + 0.05 * k)
        name = f"mesh{k:02d}.ply"
        hc.write(folder, name, hc.ply_binary(v, f, n if k % 2 else None))
        counts[name] = len(f)
    return counts


def _outputs(outdir: Path):
    """(complete outputs, temporary files) under outdir (summary.json excluded)."""
    outs, temps = [], []
    for p in outdir.rglob("*"):
        if not p.is_file() or p.name in ("summary.json", MANIFEST):
            continue
        (temps if p.name.endswith(TEMP_SUFFIX) else outs).append(p)
    return outs, temps


def _check_complete(outdir: Path, counts: dict):
    """Every visible output parses with plyfile and has the input's face count and flags."""
    from plyfile import PlyData
    outs, temps = _outputs(outdir)
    for t in temps:                       # leftovers of a killed run are hidden temp files
        assert t.name.startswith("."), t
    for p in outs:
        assert p.name in counts, f"unexpected output {p}"
        ply = PlyData.read(str(p))
        face = ply["face"]
        assert face.count == counts[p.name], p
        flags = np.asarray(face["normalize"])
        assert set(np.unique(flags)) <= {0.0, 1.0}
        assert len(np.asarray(face["eta"])) == counts[p.name]
        assert ply["vertex"].count > 0
    return outs, temps


def _run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, **kw)


def test_sigkill_at_random_moments_leaves_complete_outputs_and_rerun_finishes(baker, tmp_path):
    # enough work after the first output (24 files of ~30-60k faces) that a run is still
    # going when it is killed, however fast the machine and the warm kernel cache are
    counts = _library(tmp_path / "in", 24, grid=120)
    out = tmp_path / "out"
    cmd = baker + [str(tmp_path / "in"), "-o", str(out), "--jobs", "1", "--quiet"]
    rng = np.random.default_rng(2024)
    kills = 0
    for attempt in range(3):
        done_before = len(_outputs(out)[0]) if out.exists() else 0
        if done_before >= len(counts) - 1 or kills >= 2:
            break
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        # wait until this run has written at least one new output, then kill it at a random
        # moment shortly after (inside a later file's load, bake or write)
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end and proc.poll() is None:
            if out.exists() and len(_outputs(out)[0]) > done_before:
                break
            time.sleep(0.005)
        time.sleep(float(rng.uniform(0.0, 0.1)))
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            kills += 1
        proc.wait(timeout=60)
        _check_complete(out, counts)
    assert kills >= 2, "the batch finished before it could be killed (inputs too small?)"
    before = {p.name: p.stat().st_mtime_ns for p in _outputs(out)[0]}
    from meshtool.batch import read_manifest
    recorded = set(read_manifest(out))        # a kill between rename and record: not listed
    assert recorded <= set(before) and len(recorded) >= len(before) - 2
    res = _run(baker + [str(tmp_path / "in"), "-o", str(out), "--jobs", "1"])
    assert res.returncode == 0, res.stderr
    outs, temps = _check_complete(out, counts)
    assert sorted(p.name for p in outs) == sorted(counts)
    assert temps == []                        # the rerun cleaned the killed runs' temp files
    for name in recorded:                     # complete, recorded outputs were not rebaked
        assert (out / name).stat().st_mtime_ns == before[name], name
    summary = json.loads((out / "summary.json").read_text())
    files = {Path(f["input"]).name: f for f in summary["files"]}
    assert all(files[n]["status"] == "up to date" for n in recorded)
    assert all(files[n]["status"] == "baked" for n in counts if n not in recorded)
    assert all(files[n]["reason"] == "no record of the written files in the manifest"
               for n in before if n not in recorded)


def _descendants(pid: int) -> set:
    """Process ids below ``pid`` (children, grandchildren, ...), from /proc."""
    parent = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            parent[int(d.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, frontier = set(), {pid}
    while frontier:
        frontier = {c for c, p in parent.items() if p in frontier} - out
        out |= frontier
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


# launches the batch and never reaps it: once killed, the batch stays a zombie (as under a
# parent that does not wait, or a container's PID 1 that does not reap orphans). It is also a
# child subreaper (like systemd --user or tini): the batch's orphaned workers are reparented
# to it, and none of them may signal it.
NO_REAP = """
import ctypes, subprocess, sys, time
assert ctypes.CDLL(None).prctl(36, 1, 0, 0, 0) == 0     # PR_SET_CHILD_SUBREAPER
proc = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
print(proc.pid, flush=True)
time.sleep(600)
"""


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("reaped", [True, False], ids=["reaped", "zombie"])
def test_sigkill_of_a_parallel_batch_leaves_no_workers_behind(baker, tmp_path, reaped):
    """--jobs 2: killing the batch process must not leave its pool workers (and their fork
    server) running or idle: they exit within seconds, also when the killed batch is a zombie
    nobody reaps; the outputs are complete, the rerun finishes."""
    counts = _library(tmp_path / "in", 30, grid=100)   # ~0.3 s of work after the first output
    out = tmp_path / "out"
    cmd = baker + [str(tmp_path / "in"), "-o", str(out), "--jobs", "2", "--quiet"]
    if reaped:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        batch = proc.pid
    else:
        proc = subprocess.Popen([sys.executable, "-c", NO_REAP] + cmd, stdout=subprocess.PIPE,
                                text=True)
        batch = int(proc.stdout.readline())
    kids: set = set()
    try:
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end and _alive(batch):
            kids |= _descendants(batch)
            if out.exists() and _outputs(out)[0]:
                break
            time.sleep(0.01)
        kids |= _descendants(batch)
        assert _alive(batch), "the batch finished before it could be killed"
        os.kill(batch, signal.SIGKILL)
        if reaped:
            proc.wait(timeout=60)
        t_end = time.monotonic() + 15
        while time.monotonic() < t_end and any(_alive(k) for k in kids):
            time.sleep(0.1)
        left = sorted(k for k in kids if _alive(k))
        assert len(kids) >= 2 and not left, f"workers left behind: {left}"
        if not reaped:
            assert not _alive(batch) and Path(f"/proc/{batch}").exists()   # a zombie
            assert proc.poll() is None, "a worker signalled the subreaper that adopted it"
    finally:
        for k in kids | {proc.pid}:          # never leave our own processes behind
            if _alive(k):
                os.kill(k, signal.SIGKILL)
        proc.wait(timeout=60)
    _check_complete(out, counts)
    res = _run(baker + [str(tmp_path / "in"), "-o", str(out), "--jobs", "1"])
    assert res.returncode == 0, res.stderr
    outs, temps = _check_complete(out, counts)
    assert sorted(p.name for p in outs) == sorted(counts) and temps == []


def _interrupted_batch(baker, tmp_path, jobs, presses):
    """A batch interrupted ``presses`` times with SIGINT to its process group (Ctrl-C in a
    terminal reaches every process of it) once its first output exists; returns the input
    face counts, the output folder and stderr."""
    counts = _library(tmp_path / "in", 24, grid=100)   # 0.2-0.5 s of work after the first output
    out = tmp_path / "out"
    proc = subprocess.Popen(baker + [str(tmp_path / "in"), "-o", str(out), "--jobs", jobs,
                                     "--quiet"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=ctrl_c_live)
    t_end = time.monotonic() + 120
    while time.monotonic() < t_end and proc.poll() is None:
        if out.exists() and _outputs(out)[0]:
            break
        time.sleep(0.01)
    assert proc.poll() is None, "the batch finished before Ctrl-C"
    for k in range(presses):
        if k:
            time.sleep(0.02)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "aborted" in err, err
    return counts, out, err


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_ctrl_c_stops_cleanly(baker, tmp_path, jobs):
    """Ctrl-C: exit 130, "aborted" and nothing else, complete outputs only, no temporary file
    left: with --jobs 2 the workers ignore SIGINT and finish the files they have started (a
    worker interrupted inside llvmlite once printed "Exception ignored ...")."""
    counts, out, err = _interrupted_batch(baker, tmp_path, jobs, presses=1)
    assert err.strip() == "aborted", err
    outs, temps = _check_complete(out, counts)
    assert 0 < len(outs) < len(counts) and temps == []


def test_second_ctrl_c_stops_a_parallel_batch_at_once(baker, tmp_path):
    """A second Ctrl-C while the workers finish their files kills them: still exit 130 with
    "aborted" and no traceback (Python's resource_tracker may add a warning about the
    semaphores of the killed pool, which it removes), only complete visible outputs; the
    rerun removes the hidden temporary files and finishes the rest."""
    counts, out, _ = _interrupted_batch(baker, tmp_path, "2", presses=2)
    outs, _ = _check_complete(out, counts)
    assert 0 < len(outs) < len(counts)
    res = _run(baker + [str(tmp_path / "in"), "-o", str(out), "--jobs", "1"])
    assert res.returncode == 0, res.stderr
    outs, temps = _check_complete(out, counts)
    assert sorted(p.name for p in outs) == sorted(counts) and temps == []


KILL_AT = r"""
import os, signal, sys
import meshtool.io.atomic as atomic
real = getattr(os, {name!r})
calls = [0]
def killer(*a, **k):
    calls[0] += 1
    if calls[0] == {nth}:
        {before}
        os.kill(os.getpid(), signal.SIGKILL)
    return real(*a, **k)
class _OS:   # the atomic writer's view of os, with one function replaced
    def __getattr__(self, n):
        return killer if n == {name!r} else getattr(os, n)
atomic.os = _OS()
from meshtool.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("name, nth, before", [
    ("replace", 2, "pass"),                   # second output complete in its temp file
    ("fsync", 1, "os.ftruncate(a[0], 100)"),  # a partial temp file (killed mid-write)
])
def test_sigkill_inside_the_atomic_write(baker, tmp_path, name, nth, before):
    """Deterministic: the process kills itself inside the write protocol (temp, fsync, rename)."""
    counts = _library(tmp_path / "in", 4, grid=30)
    out = tmp_path / "out"
    code = KILL_AT.format(name=name, nth=nth, before=before)
    proc = subprocess.run([sys.executable, "-c", code, "bake", str(tmp_path / "in"), "-o",
                           str(out), "--jobs", "1", "--quiet"], capture_output=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    outs, temps = _check_complete(out, counts)
    assert len(outs) < len(counts)
    assert len(temps) == 1, temps              # the write that was cut, hidden
    res = _run(baker + [str(tmp_path / "in"), "-o", str(out), "--jobs", "1"])
    assert res.returncode == 0, res.stderr
    outs, temps = _check_complete(out, counts)
    assert sorted(p.name for p in outs) == sorted(counts) and temps == []


def test_two_runs_into_the_same_folder_at_once(baker, tmp_path):
    counts = _library(tmp_path / "in", 4, grid=60)
    out = tmp_path / "out"
    cmd = baker + [str(tmp_path / "in"), "-o", str(out), "--jobs", "1", "--quiet", "--overwrite"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    errs = [p.communicate(timeout=300)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errs
    outs, temps = _check_complete(out, counts)
    assert sorted(p.name for p in outs) == sorted(counts)
    assert temps == []
    json.loads((out / "summary.json").read_text())      # complete JSON from one of them


def _cli(args):
    from meshtool.cli import main
    return main(["bake"] + list(map(str, args)))


def test_paths_with_spaces_and_non_ascii_names(baker, tmp_path, capsys):
    src = tmp_path / "my meshes" / "ünïcødé € dir"
    v, f, n = hc.base_mesh(6)
    names = ["a mesh.ply", "naïve–東京.obj", "ça va.stl", "x y.off"]
    writers = [hc.ply_binary(v, f, n), hc.obj_text(v, f, n), hc.stl_binary(v, f), hc.off_ascii(v, f)]
    for name, data in zip(names, writers):
        hc.write(src, name, data)
    out = tmp_path / "out dir ✓"
    rc = _cli([tmp_path / "my meshes", "-o", out, "--jobs", "1", "--quiet"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    from plyfile import PlyData

    from meshtool.batch import output_name
    for name in names:
        p = out / "ünïcødé € dir" / output_name(name, Path(name).suffix[1:])
        assert PlyData.read(str(p))["face"].count == len(f), p


def test_symlinks_in_input_folders(baker, tmp_path, capsys):
    v, f, n = hc.base_mesh(6)
    elsewhere = tmp_path / "elsewhere"
    real = hc.write(elsewhere, "real.ply", hc.ply_binary(v, f, n))
    src = tmp_path / "in"
    src.mkdir()
    hc.write(src, "own.ply", hc.ply_binary(v, f))
    (src / "link.ply").symlink_to(real)                 # a symlinked file is baked
    (src / "dangling.ply").symlink_to(tmp_path / "gone.ply")
    (src / "loop").symlink_to(src, target_is_directory=True)   # a cycle must not hang
    before = real.read_bytes()
    out = tmp_path / "out"
    rc = _cli([src, "-o", out, "--jobs", "1", "--quiet"])
    cap = capsys.readouterr()
    from plyfile import PlyData
    assert PlyData.read(str(out / "link.ply"))["face"].count == len(f)
    assert PlyData.read(str(out / "own.ply"))["face"].count == len(f)
    assert real.read_bytes() == before and not (out / "link.ply").is_symlink()
    # the dangling link is one clear error line, the rest is baked
    assert rc == 1
    errors = [ln for ln in cap.err.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and "dangling.ply" in errors[0], cap.err
    assert "Traceback" not in cap.err


def test_output_symlink_to_an_input_never_overwrites_it(baker, tmp_path, capsys):
    v, f, n = hc.base_mesh(6)
    src = tmp_path / "in"
    inp = hc.write(src, "m.ply", hc.ply_binary(v, f, n))
    before = inp.read_bytes()
    out = tmp_path / "out"
    out.mkdir()
    (out / "m.ply").symlink_to(inp)
    rc = _cli([src, "-o", out, "--jobs", "1", "--quiet"])
    cap = capsys.readouterr()
    assert inp.read_bytes() == before
    assert rc == 1 and "Traceback" not in cap.err
    assert cap.err.startswith(f"error: {inp}: output path {out / 'm.ply'} is an input")


def _drop_root_write():
    """A command prefix under which permission bits are enforced even for root."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root (chmod does not block writes) and setpriv is missing")
    return [setpriv, "--bounding-set=-dac_override,-dac_read_search"]


def test_read_only_output_folder_is_a_clear_error(baker, tmp_path):
    v, f, n = hc.base_mesh(6)
    src = tmp_path / "in"
    hc.write(src, "m.ply", hc.ply_binary(v, f, n))
    hc.write(src, "k.obj", hc.obj_text(v, f))
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        res = _run(_drop_root_write() + baker + [str(src), "-o", str(out), "--jobs", "1"])
    finally:
        out.chmod(0o755)
    assert res.returncode == 1, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    assert errors, res.stderr
    assert any(str(out) in ln or "ermission" in ln for ln in errors), res.stderr
    assert list(out.iterdir()) == []


def test_output_folder_is_a_file(baker, tmp_path):
    v, f, n = hc.base_mesh(6)
    src = tmp_path / "in"
    hc.write(src, "m.ply", hc.ply_binary(v, f, n))
    out = hc.write(tmp_path, "not_a_dir", b"x")
    res = _run(baker + [str(src), "-o", str(out), "--jobs", "1"])
    assert res.returncode == 2, res.stderr          # a usage error
    assert "Traceback" not in res.stderr
    assert f"Directory '{out}' is a file" in res.stderr
