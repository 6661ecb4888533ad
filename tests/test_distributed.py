"""Batches on an executor: a Dask LocalCluster, a thread pool; workers that die.

The per-file work is the same function as in the local pool; these tests check that the
outputs are the same bytes, that a worker dying at any point of a file loses nothing and
lists every file once, and that a file whose worker always dies is reported with a reason.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import meshtool
from conftest import ctrl_c_live
from meshtool.io.atomic import TEMP_SUFFIX
from meshtool.batch import MANIFEST_NAME
from meshtool.batch.engine import GROUP_FILES, SMALL_FILE_BYTES, group_by_size

distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed "
                                  "(pip install 'meshtool[dask]')")

#: whole batches, clusters and killed processes: minutes on 2 cores (CI runs them)
pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def library(tmp_path_factory) -> Path:
    """A small library: PLY, OBJ, GLB, one file over SMALL_FILE_BYTES, and a corrupt file."""
    import trimesh
    root = tmp_path_factory.mktemp("library")
    (root / "sub").mkdir()
    shutil.copy(REPO / "data" / "default.ply", root / "default.ply")
    for k in range(1, 4):
        trimesh.creation.icosphere(k).export(str(root / f"sphere{k}.ply"))
    trimesh.creation.cylinder(1.0, 2.0, sections=40).export(str(root / "sub" / "cylinder.obj"))
    trimesh.creation.capsule(2.0, 1.0, count=[24, 24]).export(str(root / "sub" / "capsule.glb"))
    big = trimesh.creation.icosphere(6)
    big.export(str(root / "big.ply"))
    assert (root / "big.ply").stat().st_size >= SMALL_FILE_BYTES
    (root / "sub" / "broken.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement")
    return root


@pytest.fixture(scope="module")
def local_run(library, tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    return out, meshtool.bake_files([library], out, jobs=1)


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster with 2 single-threaded worker processes (any free dashboard port)."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as c:
        yield c


@contextlib.contextmanager
def _client(cluster=None, *plugins):
    """A client of ``cluster``; with plugins, of a new 2-worker LocalCluster of its own (the
    plugins patch its workers and kill them; the shared cluster stays clean)."""
    with contextlib.ExitStack() as stack:
        if plugins:
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"))
        client = stack.enter_context(distributed.Client(cluster))
        for p in plugins:
            client.register_plugin(p)
        yield client


def _outputs(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name not in ("summary.json", MANIFEST_NAME)}


def _summary(root: Path) -> dict:
    return json.loads((root / "summary.json").read_text())


def _no_seconds(files):
    """summary.json's file entries without timings (``effects`` holds the seconds of each
    effect, ``stages`` the seconds and peak memory of each stage of the process that baked
    it) and paths (they name other folders)."""
    return [{k: v for k, v in _strip_seconds(f).items()
             if k not in ("effects", "stages", "input", "output")} for f in files]


def test_dask_outputs_are_the_bytes_of_the_local_executor(library, local_run, cluster, tmp_path):
    out_local, res_local = local_run
    with _client(cluster) as client:
        res = meshtool.bake_files([library], tmp_path, executor=client)
    assert [r.status for r in res] == [r.status for r in res_local]
    status = {Path(r.input).name: r.status for r in res}
    assert status.pop("broken.ply") == "failed" and set(status.values()) == {"baked"}
    assert len(status) == 7
    assert _outputs(tmp_path) == _outputs(out_local)           # byte for byte
    s, s_local = _summary(tmp_path), _summary(out_local)
    assert s["totals"] == s_local["totals"]
    assert _no_seconds(s["files"]) == _no_seconds(s_local["files"])
    assert [f["input"].endswith("broken.ply") for f in s["files"]].count(True) == 1


def test_any_concurrent_futures_executor_gives_the_same_bytes(library, local_run, tmp_path):
    out_local, res_local = local_run
    with cf.ThreadPoolExecutor(2) as ex:
        res = meshtool.bake_files([library], tmp_path, executor=ex)
    assert [r.status for r in res] == [r.status for r in res_local]
    assert _outputs(tmp_path) == _outputs(out_local)


class DieWhileBaking(distributed.WorkerPlugin):
    """Make a worker process exit (``os._exit``, like a machine lost) at ``stage`` of the bake
    of the file named ``name``: once per marker file, or every time when ``marker`` is None.

    Stages: ``before`` (nothing written), ``writing`` (the temporary file is complete, not yet
    renamed), ``after`` (the output is in place; the worker dies before reporting).
    """

    def __init__(self, name: str, stage: str, marker: str | None):
        self.name = f"die-{stage}-{name}"
        self.file, self.stage, self.marker = name, stage, marker

    def _claim(self) -> bool:
        if self.marker is None:
            return True
        try:
            os.close(os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            return True
        except FileExistsError:
            return False

    def setup(self, worker):
        import meshtool.batch.bakefiles as bakefiles
        import meshtool.io.atomic as atomic
        plugin, bake_one, atomic_path = self, bakefiles.bake_one, atomic.atomic_path

        def hit(path) -> bool:
            return os.path.basename(str(path)).startswith(os.path.splitext(plugin.file)[0] + ".")

        def patched_bake_one(job):
            if plugin.stage == "before" and hit(job.src) and plugin._claim():
                os._exit(1)
            result = bake_one(job)
            if plugin.stage == "after" and hit(job.src) and plugin._claim():
                os._exit(1)
            return result

        @contextlib.contextmanager
        def patched_atomic_path(path, **kw):
            with atomic_path(path, **kw) as tmp:
                yield tmp
                if plugin.stage == "writing" and hit(path) and plugin._claim():
                    os._exit(1)

        bakefiles.bake_one = patched_bake_one
        atomic.atomic_path = patched_atomic_path


@pytest.mark.parametrize("name", ["sphere2.ply", "big.ply"], ids=["grouped", "alone"])
@pytest.mark.parametrize("stage", ["before", "writing", "after"])
def test_a_worker_that_dies_once_loses_nothing(library, local_run, tmp_path, stage, name):
    out_local, res_local = local_run
    marker = tmp_path / "died"
    out = tmp_path / "out"
    with _client(None, DieWhileBaking(name, stage, str(marker))) as client:
        res = meshtool.bake_files([library], out, executor=client)
    assert marker.exists(), "the worker was not killed: the test tested nothing"
    # every file once, with the status of the undisturbed run (the file whose worker died
    # after writing its output is listed as baked, not as up to date)
    assert [Path(r.input).name for r in res] == [Path(r.input).name for r in res_local]
    assert [r.status for r in res] == [r.status for r in res_local]
    assert _outputs(out) == _outputs(out_local)
    assert not list(out.rglob("*" + TEMP_SUFFIX)), "a dead worker's temporary file is left"
    assert len(_summary(out)["files"]) == len(res_local)


def test_a_file_whose_worker_always_dies_fails_alone_with_its_reason(library, tmp_path):
    import dask
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), \
            _client(None, DieWhileBaking("sphere1.ply", "before", None)) as client:
        res = meshtool.bake_files([library], tmp_path, executor=client)
    by_name = {Path(r.input).name: r for r in res}
    bad = by_name.pop("sphere1.ply")
    assert bad.status == "failed"
    assert "sphere1.ply" in bad.error and "died" in bad.error and "KilledWorker" in bad.error
    # its group's other files, and the files that were waiting on the workers it killed,
    # were retried one by one and baked
    assert {n: r.status for n, r in by_name.items()} == {
        n: ("failed" if n == "broken.ply" else "baked") for n in by_name}
    s = _summary(tmp_path)
    assert s["totals"]["failed"] == 2 and s["totals"]["files"] == len(res)


def test_small_files_are_grouped_and_large_ones_run_alone(tmp_path):
    sizes = [10, SMALL_FILE_BYTES, 10, 10] + [1] * (GROUP_FILES + 1)
    tasks = group_by_size(sizes, lambda n: n)
    assert tasks[0] == [1]                       # the large file alone, at once
    assert tasks[1] == [0, 2, 3] + list(range(4, 4 + GROUP_FILES - 3))
    assert tasks[2] == list(range(4 + GROUP_FILES - 3, len(sizes)))
    assert sorted(i for t in tasks for i in t) == list(range(len(sizes)))


def test_temporary_files_of_other_hosts_are_kept_until_old(tmp_path):
    from meshtool.io.atomic import FOREIGN_TEMP_AGE_S, _host_tag, remove_stale_temps
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    mine_dead = tmp_path / f".a.ply.{_host_tag()}~{dead.pid}.k1{TEMP_SUFFIX}"
    mine_live = tmp_path / f".b.ply.{_host_tag()}~{os.getpid()}.k2{TEMP_SUFFIX}"
    other_new = tmp_path / f".c.ply.otherhost~{dead.pid}.k3{TEMP_SUFFIX}"
    other_old = tmp_path / f".d.ply.otherhost~{os.getpid()}.k4{TEMP_SUFFIX}"
    for p in (mine_dead, mine_live, other_new, other_old):
        p.write_bytes(b"x")
    old = time.time() - FOREIGN_TEMP_AGE_S - 10
    os.utime(other_old, (old, old))
    assert remove_stale_temps(tmp_path) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([mine_live.name, other_new.name])
    # a process unwinding after Ctrl-C removes its own too, and still not the other host's
    assert remove_stale_temps(tmp_path, own=True) == 1
    assert [p.name for p in tmp_path.iterdir()] == [other_new.name]


def test_atomic_writes_name_their_host(tmp_path):
    from meshtool.io.atomic import _host_tag, atomic_path
    with atomic_path(tmp_path / "x.bin") as tmp:
        assert tmp.name.startswith(f".x.bin.{_host_tag()}~{os.getpid()}.")
        tmp.write_bytes(b"1")
    assert (tmp_path / "x.bin").read_bytes() == b"1"


def test_cli_bakes_on_a_local_dask_cluster_and_prints_the_dashboard(library, local_run, tmp_path):
    out_local, _ = local_run
    proc = subprocess.run(
        [sys.executable, "-m", "meshtool", "bake", str(library), "-o", str(tmp_path),
         "--executor", "dask", "--jobs", "2"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr          # the corrupt file
    assert "dask: 2 worker(s), 2 thread(s) at tcp://" in proc.stderr
    assert "dashboard: http://" in proc.stderr
    assert "error:" in proc.stderr and "broken.ply" in proc.stderr
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr
    assert _outputs(tmp_path) == _outputs(out_local)


def test_cli_dask_errors_are_usage_errors(tmp_path):
    env = dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="2s")
    bad = subprocess.run(
        [sys.executable, "-m", "meshtool", "bake", str(REPO / "data" / "default.ply"), "-o",
         str(tmp_path / "o"), "--executor", "dask", "--scheduler", "tcp://127.0.0.1:9"],
        capture_output=True, text=True, timeout=120, env=env)
    assert bad.returncode == 2
    assert "cannot connect to the Dask scheduler at tcp://127.0.0.1:9" in bad.stderr
    assert "Traceback" not in bad.stderr and not (tmp_path / "o").exists()
    local = subprocess.run(
        [sys.executable, "-m", "meshtool", "bake", str(REPO / "data" / "default.ply"), "-o",
         str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9"],
        capture_output=True, text=True, timeout=120)
    assert local.returncode == 2 and "--scheduler needs --executor dask" in local.stderr


def test_an_external_scheduler_address_is_used(library, local_run, cluster, tmp_path):
    out_local, _ = local_run
    proc = subprocess.run(
        [sys.executable, "-m", "meshtool", "bake", str(library / "default.ply"), "-o",
         str(tmp_path), "--executor", "dask", "--scheduler", cluster.scheduler_address],
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert f"2 worker(s), 2 thread(s) at {cluster.scheduler_address}" in proc.stderr
    assert (tmp_path / "default.ply").read_bytes() == (out_local / "default.ply").read_bytes()
    # the cluster is the caller's: the run must not have closed it
    with distributed.Client(cluster) as c:
        assert c.submit(np.add, 1, 2).result() == 3


def _strip_seconds(obj):
    """A JSON document without its timings and date (seconds, timings, ms, created_utc)."""
    if isinstance(obj, dict):
        return {k: _strip_seconds(v) for k, v in obj.items()
                if k not in ("seconds", "timings", "ms", "created_utc")}
    if isinstance(obj, list):
        return [_strip_seconds(v) for v in obj]
    return obj


LOD_OPTIONS = dict(ratios=(0.5, 0.25), refine=(1,), thresholds=(0.001, 0.005), criteria=("eta", "bound"))


def _lod_inputs(library):
    return [library / "default.ply", library / "sphere2.ply", library / "sub",
            library / "missing.ply"]


def test_lod_statistics_on_dask_equal_the_local_ones(library, cluster):
    from meshtool.lod import lod_statistics_files
    from meshtool.report.data import lod_document
    local = lod_statistics_files(_lod_inputs(library), **LOD_OPTIONS)
    seen = []
    with _client(cluster) as client:
        remote = lod_statistics_files(_lod_inputs(library), executor=client,
                                      progress=lambda i, n, r: seen.append((i, n)), **LOD_OPTIONS)
    assert [r.path for r in remote] == [r.path for r in local]
    assert [bool(r.error) for r in remote] == [bool(r.error) for r in local]
    assert any(r.error for r in remote) and any(r.levels for r in remote)
    assert (_strip_seconds(lod_document(remote, LOD_OPTIONS))
            == _strip_seconds(lod_document(local, LOD_OPTIONS)))
    # every input is one record, the missing one too, each with its progress call
    assert sorted(seen) == [(i, len(remote)) for i in range(1, len(remote) + 1)]


def test_report_on_dask_equals_the_local_report(library, cluster, tmp_path):
    from meshtool.report import write_report
    inputs = [library / "default.ply", library / "sub"]
    local = write_report(inputs, tmp_path / "local", picture_size=(96, 96), **LOD_OPTIONS)
    with _client(cluster) as client:
        remote = write_report(inputs, tmp_path / "dask", picture_size=(96, 96),
                              executor=client, **LOD_OPTIONS)
    d_local, d_remote = (json.loads(r.json_path.read_text()) for r in (local, remote))
    assert _strip_seconds(d_remote) == _strip_seconds(d_local)
    assert d_remote["failures"] and d_remote["meshes"]
    # the pictures made on the workers are in the page
    assert all(m["pictures"]["flags"]["counts"] for m in d_remote["meshes"])
    page_local = local.html_path.read_text()
    page_remote = remote.html_path.read_text()
    assert page_remote.count("<img ") == page_local.count("<img ") > 0
    assert sorted(p.name for p in remote.pictures) == sorted(p.name for p in local.pictures)


def test_cli_lod_on_dask(library, tmp_path):
    out = tmp_path / "lod.json"
    proc = subprocess.run(
        [sys.executable, "-m", "meshtool", "lod", str(library / "default.ply"),
         str(library / "sphere1.ply"), "--ratios", "1/2", "--refine", "", "--json", str(out),
         "--executor", "dask"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "dask: " in proc.stderr and "Traceback" not in proc.stderr
    doc = json.loads(out.read_text())
    assert [Path(m["path"]).name for m in doc["meshes"]] == ["default.ply", "sphere1.ply"]


# ----------------------------------------------------------------------------- fsspec URLs

def _ply_payload(data: bytes) -> bytes:
    """A PLY file's bytes after its header (the header's record names the input's stamp)."""
    return data[data.index(b"end_header\n"):]


def test_urls_in_and_out_through_fsspec(library, local_run):
    fsspec = pytest.importorskip("fsspec")
    out_local, res_local = local_run
    fs = fsspec.filesystem("memory")
    for p in library.rglob("*"):
        if p.is_file():
            fs.pipe(f"/lib/{p.relative_to(library).as_posix()}", p.read_bytes())
    try:
        with cf.ThreadPoolExecutor(2) as ex:
            res = meshtool.bake_files(["memory://lib"], "memory://out", executor=ex)
        assert [r.status for r in res] == [r.status for r in res_local]
        assert all(r.input.startswith("memory://") for r in res)
        bad = next(r for r in res if r.status == "failed")
        assert bad.error.startswith("memory:///lib/sub/broken.ply: ") and "/tmp" not in bad.error
        summary = json.loads(fs.cat("/out/summary.json"))
        assert summary["totals"] == _summary(out_local)["totals"]
        for rel in ("default.ply", "big.ply", "sphere1.ply"):
            assert _ply_payload(fs.cat(f"/out/{rel}")) == _ply_payload((out_local / rel).read_bytes())
        assert fs.exists("/out/sub/capsule.glb")
        assert not [p for p in fs.find("/out") if p.endswith(TEMP_SUFFIX)]
        # a missing URL is an error of the whole batch, before anything is written
        with pytest.raises(meshtool.errors.BadParameterError, match="memory://nothing"):
            meshtool.bake_files(["memory://nothing"], "memory://out2", jobs=1)
        assert not fs.exists("/out2/summary.json")
    finally:
        for d in ("/lib", "/out", "/out2"):
            if fs.exists(d):
                fs.rm(d, recursive=True)


def test_file_urls_on_dask_equal_the_same_urls_in_this_process(library, cluster, tmp_path):
    pytest.importorskip("fsspec")
    src = f"file://{library}"
    here = meshtool.bake_files([src], f"file://{tmp_path / 'here'}", jobs=1)
    with _client(cluster) as client:
        there = meshtool.bake_files([src], f"file://{tmp_path / 'dask'}", executor=client)
    assert [r.status for r in there] == [r.status for r in here]
    assert sum(r.status == "baked" for r in there) == 7
    assert _outputs(tmp_path / "dask") == _outputs(tmp_path / "here")     # byte for byte
    assert not list((tmp_path / "dask").rglob("*" + TEMP_SUFFIX))


def test_distributed_benchmark_measures_every_variant_on_both_libraries(tmp_path):
    """The benchmark runs end to end on tiny libraries (its figures are not checked)."""
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, "-m", "meshtool", "bench", "distributed", "--small", "3x200",
         "--large", "1x2000", "--repeats", "1", "--workdir", str(tmp_path / "w"), "--json",
         str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    variants = {"local", "dask_new", "dask_running", "api_grouped", "api_per_file"}
    for name, n in (("small", 3), ("large", 1)):
        lib = doc["libraries"][name]
        assert lib["meshes"] == n and set(lib["seconds_median"]) == variants
        assert all(v > 0 for v in lib["files_per_s"].values())
        assert lib["ratio_to_local"]["local"] == 1.0
        # every variant baked the same library into its own folder
        for v in ("local", "dask_new", "dask_running"):
            assert len(list((tmp_path / "w" / f"{name}_{v}").glob("*.ply"))) == n
    assert "files/s" in proc.stdout


def test_the_docs_api_example_runs(library, cluster, tmp_path):
    """docs/distributed.md's Python example, pointed at the test cluster and folders."""
    import re
    doc = (REPO / "docs" / "distributed.md").read_text(encoding="utf-8")
    code = next(b for b in re.findall(r"```python\n(.*?)```", doc, flags=re.S)
                if "bake_files" in b and "tcp://sched:8786" in b)
    code = (code.replace("tcp://sched:8786", cluster.scheduler_address)
            .replace("/shared/library", str(library)).replace("/shared/", f"{tmp_path}/"))
    ns = {"__name__": "__main__"}
    exec(compile(code, "docs/distributed.md", "exec"), ns)
    assert sum(r.status == "baked" for r in ns["results"]) == 7
    assert len(ns["stats"]) == 8 and (tmp_path / "report" / "index.html").is_file()
    assert (tmp_path / "baked" / "summary.json").is_file()


def test_ctrl_c_stops_a_dask_batch_cleanly(tmp_path):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) during a batch on a
    LocalCluster: exit 130, "aborted", no traceback from the workers, complete outputs only."""
    import signal
    from meshtool.bench.bake import write_input_ply
    src = tmp_path / "in"
    src.mkdir()
    for i in range(10):
        write_input_ply(src / f"m{i}.ply", 200_000, seed=i)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "meshtool", "bake", str(src), "-o", str(out), "--executor",
         "dask", "--jobs", "2", "-q"], stderr=subprocess.PIPE, text=True,
        start_new_session=True, preexec_fn=ctrl_c_live)
    t_end = time.monotonic() + 120
    while time.monotonic() < t_end and proc.poll() is None and not list(out.glob("*.ply")):
        time.sleep(0.02)
    assert proc.poll() is None, "the batch finished before Ctrl-C"
    os.killpg(proc.pid, signal.SIGINT)
    err = proc.communicate(timeout=120)[1]
    assert proc.returncode == 130, err
    assert "aborted" in err.splitlines() and "Traceback" not in err, err
    import plyfile
    done = list(out.glob("*.ply"))
    assert 0 < len(done) < 10
    for p in done:                      # every visible output is complete
        assert plyfile.PlyData.read(str(p))["face"].count > 0


class DieInLod(distributed.WorkerPlugin):
    """Make a worker exit whenever it builds the LOD chain of the file named ``name``."""

    name = "die-in-lod"

    def __init__(self, file: str):
        self.file = file

    def setup(self, worker):
        import meshtool.lod as lod
        plugin, lod_one = self, lod._lod_one

        def patched(path, options, keep=None):
            if os.path.basename(str(path)) == plugin.file:
                os._exit(1)
            return lod_one(path, options, keep)

        lod._lod_one = patched


def test_lod_statistics_survive_a_file_whose_worker_always_dies(library):
    import dask
    from meshtool.lod import lod_statistics_files
    inputs = [library / "default.ply", library / "sphere1.ply", library / "sphere2.ply",
              library / "sphere3.ply"]
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            _client(None, DieInLod("sphere1.ply")) as client:
        recs = lod_statistics_files(inputs, executor=client, **LOD_OPTIONS)
    by_name = {Path(r.path).name: r for r in recs}
    assert "KilledWorker" in by_name.pop("sphere1.ply").error
    assert all(r.error is None and r.levels for r in by_name.values()), by_name


def test_a_dashboard_port_in_use_moves_quietly(tmp_path):
    """A second batch while 8787 is taken: no UserWarning, the dask: line names the port."""
    import socket
    holder = socket.socket()
    t_end = time.monotonic() + 120
    while True:       # another test's batch may hold 8787 for a moment: wait for it
        try:
            holder.bind(("", 8787))
            holder.listen()
            break
        except OSError:
            assert time.monotonic() < t_end, "port 8787 stayed taken"
            time.sleep(0.2)
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "meshtool", "bake", str(REPO / "data" / "default.ply"),
             "-o", str(tmp_path), "--executor", "dask", "--jobs", "1"],
            capture_output=True, text=True, timeout=300)
    finally:
        holder.close()
    assert proc.returncode == 0, proc.stderr
    line = next(l for l in proc.stderr.splitlines() if l.startswith("dask: "))
    assert "dashboard: http://" in line and ":8787/" not in line
    assert "Warning" not in proc.stderr, proc.stderr


@pytest.fixture
def real_cluster(tmp_path):
    """``dask scheduler`` and ``dask worker --nworkers 2`` as separate processes, each started
    in a folder of its own (not the client's): relative paths would mean other files there."""
    dask_cli = Path(sys.executable).with_name("dask")
    if not dask_cli.is_file():
        pytest.skip("the dask command line is not installed")
    (tmp_path / "sched").mkdir()
    (tmp_path / "elsewhere").mkdir()
    sched_file = tmp_path / "sched" / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": str(REPO), "DASK_DISTRIBUTED__LOGGING__DISTRIBUTED": "error"}
    procs = [subprocess.Popen([str(dask_cli), "scheduler", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sched_file)], cwd=tmp_path / "sched",
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        t_end = time.monotonic() + 120
        while not sched_file.is_file() and time.monotonic() < t_end:
            time.sleep(0.1)
        assert sched_file.is_file(), "the scheduler did not start"
        procs.append(subprocess.Popen(
            [str(dask_cli), "worker", "--scheduler-file", str(sched_file), "--nworkers", "2",
             "--nthreads", "1", "--no-dashboard"], cwd=tmp_path / "elsewhere", env=env,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with distributed.Client(scheduler_file=str(sched_file), timeout=120) as c:
            c.wait_for_workers(2, timeout=120)
        yield sched_file
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_a_running_cluster_in_other_folders_gets_absolute_paths(library, local_run, tmp_path,
                                                                real_cluster):
    """The issue's case: ``meshtool bake in -o out --executor dask --scheduler ...`` with
    relative paths from the client's folder, workers started elsewhere: every file bakes, and
    the outputs are the bytes of a local run."""
    out_local, res_local = local_run
    client_dir = tmp_path / "client"
    client_dir.mkdir()
    shutil.copytree(library, client_dir / "in")
    proc = subprocess.run(
        [sys.executable, "-m", "meshtool", "bake", "in", "-o", "out", "--executor", "dask",
         "--scheduler", str(real_cluster)], capture_output=True, text=True, timeout=600,
        cwd=client_dir, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert proc.returncode == 1, proc.stderr            # the corrupt file only
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "broken.ply" in errors[0], proc.stderr
    assert "No such file" not in proc.stderr
    assert _outputs(client_dir / "out") == _outputs(out_local)
    summary = _summary(client_dir / "out")
    assert all(Path(f["input"]).is_absolute() and Path(f["output"]).is_absolute()
               for f in summary["files"])


def test_a_worker_that_cannot_see_a_file_names_itself(tmp_path, real_cluster):
    from meshtool.batch import Job, bake_one
    from meshtool.pipeline import BakeParameters
    job = Job(str(tmp_path / "only-on-the-client.ply"), str(tmp_path / "o.ply"),
              BakeParameters(), "ply", "split", False, None, outdir=str(tmp_path), remote=True)
    with distributed.Client(scheduler_file=str(real_cluster), timeout=120) as c:
        r = c.submit(bake_one, job, pure=False).result()
        addresses = list(c.scheduler_info()["workers"])
    assert r.status == "failed"
    assert r.error.startswith(f"{job.src}: no such file on Dask worker tcp://")
    assert any(a in r.error for a in addresses) and "same absolute path" in r.error
