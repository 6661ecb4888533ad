"""The bake of a batch of files (and, re-exported from :mod:`meshtool.bake`, of one mesh).

Stages (each a function of plain records)::

    mesh = meshtool.load(path)                       # Mesh: file face order, corner normals
    result = bake(mesh, criterion="eta")             # BakeResult: per-face eta, bound, flags
    save(result, "out.ply")                          # PLY / glTF / GLB, atomic
    results = bake_files(["in/"], "out/", jobs=2)    # list of FileResult -> summary.json

The single-mesh bake (records, :func:`bake`, :func:`save`) lives in :mod:`meshtool.bake`.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

from .bake import (SCHEMA_VERSION, BakeParameters, BakeResult, BakeStats, FileResult, bake,
                   bake_file, criteria_from_stored, ply_vertex_properties, save, split_corners,
                   stored_normals)
from .bake.core import Criterion, NormalsMode, _threshold_for
from .bake.records import json_safe as _json_safe
from .bake.save import _input_stamp
from .errors import BadParameterError, MeshtoolError
from .io.remote import is_url
from .mesh import Mesh

__all__ = ["bake", "save", "bake_files", "BakeResult", "BakeStats", "BakeParameters",
           "FileResult", "SCHEMA_VERSION", "output_path_for", "write_summary"]

OutFormat = Literal["ply", "glb", "gltf", "same"]

_GLTF_FORMATS = ("gltf", "glb")

# names earlier versions of this module defined (kept importable from here)
_KEPT = (Mesh, BakeStats, criteria_from_stored, ply_vertex_properties, split_corners,
         stored_normals)


# --------------------------------------------------------------------------- batch

def collect_inputs(inputs, *, exclude=None) -> list[tuple[Path, Path]]:
    """Expand files and folders into ``(file, relative output stem base)`` pairs.

    Folders are searched recursively for the formats meshtool reads; a file given directly
    maps to its name, a file found in a folder to its path relative to that folder.
    Files are sorted within each folder; duplicates are dropped. Files found in a folder
    under ``exclude`` (the output folder, when it lies inside an input folder) are skipped.
    An input that is a URL (``s3://bucket/meshes``) is listed through fsspec
    (:mod:`meshtool.io.remote`) and its files stay URLs (str).

    Raises
    ------
    BadParameterError
        An input does not exist.
    """
    from .io import MESH_EXTENSIONS
    out = []
    seen = set()
    ex = None if exclude is None or is_url(exclude) else os.path.realpath(exclude) + os.sep
    for item in inputs:
        if is_url(item):
            from .io.remote import list_meshes
            for q, rel in list_meshes(str(item), MESH_EXTENSIONS):
                if q not in seen and not (exclude is not None and is_url(exclude)
                                          and q.startswith(str(exclude).rstrip("/") + "/")):
                    seen.add(q)
                    out.append((q, Path(rel)))
            continue
        p = Path(item)
        if p.is_dir():
            # the output folder inside an input folder: its files are not inputs (reruns)
            skip_out = ex is not None and not (os.path.realpath(p) + os.sep).startswith(ex)
            # a dangling symlink is kept so that it is reported (error), not silently skipped
            found = sorted(q for q in p.rglob("*") if q.suffix.lower() in MESH_EXTENSIONS
                           and (q.is_file() or (q.is_symlink() and not q.exists()))
                           and not q.name.endswith(".meshtool-tmp")
                           and not (skip_out and (os.path.realpath(q.parent) + os.sep)
                                    .startswith(ex)))
            pairs = [(q, q.relative_to(p)) for q in found]
        elif p.exists():
            pairs = [(p, Path(p.name))]
        else:
            raise BadParameterError("no such file or folder", p)
        for q, rel in pairs:
            key = os.path.realpath(q)
            if key in seen:
                continue
            seen.add(key)
            out.append((q, rel))
    return out


def output_path_for(rel: Path, outdir, input_format: str, fmt: str) -> Path:
    """Output path under ``outdir`` mirroring ``rel``, with the output format's extension."""
    if fmt in (None, "same"):
        fmt = input_format if input_format in _GLTF_FORMATS else "ply"
    if is_url(outdir):
        from .io.remote import join
        return join(str(outdir), rel.with_suffix("." + fmt).as_posix())
    return Path(outdir) / rel.with_suffix("." + fmt)


def _key(path) -> str:
    """What makes two inputs or outputs the same file: the URL, or the real local path."""
    return str(path) if is_url(path) else os.path.normcase(os.path.realpath(path))


def _read_output_record(path: Path) -> dict | None:
    ext = path.suffix.lower()
    if ext == ".ply":
        from .io.ply_write import read_ply_record
        return read_ply_record(path)
    if ext in (".gltf", ".glb"):
        from .io.gltf_write import read_gltf_record
        return read_gltf_record(path)
    return None


def _up_to_date(src: Path, dst: Path, params: BakeParameters, layout: str) -> dict | None:
    """The output's record when ``dst`` is a complete meshtool output of ``src`` with ``params``."""
    try:
        if dst.stat().st_mtime_ns < src.stat().st_mtime_ns:
            return None
    except OSError:
        return None
    rec = _read_output_record(dst)
    if not rec or rec.get("schema") != SCHEMA_VERSION:
        return None
    want = _json_safe(params.to_json())
    if rec.get("parameters") != want or rec.get("layout", layout) != layout:
        return None
    stamp = _input_stamp(src)
    inp = rec.get("input") or {}
    if stamp is None or inp.get("size") != stamp["size"] or inp.get("mtime_ns") != stamp["mtime_ns"]:
        return None
    return rec


@dataclass(frozen=True)
class _Job:
    src: str
    dst: str
    params: BakeParameters
    fmt: str
    layout: str
    overwrite: bool
    scene: object | None    # the parsed Scene: workers need not reach the scene file
    fresh: bool = False     # the output did not exist when the batch began (executor runs)
    asset_root: str | None = None        # where the inputs' resources may lie
    skip_outside_resources: bool = False


def _file_result(src, dst, status, t0, stats: dict | None = None, error=None, warnings=(),
                 ) -> FileResult:
    stats = stats or {}
    if error is not None:     # one line per bad file on the terminal and in summary.json
        error = str(error).replace("\r", " ").replace("\n", " ")
    return FileResult(
        input=str(src), output=None if dst is None else str(dst), status=status,
        faces=stats.get("faces"), faces_normalize=stats.get("faces_normalize"),
        skip_rate=stats.get("skip_rate"), skip_rate_area=stats.get("skip_rate_area"),
        faces_highlight=stats.get("faces_highlight"), seconds=time.perf_counter() - t0,
        error=error, warnings=tuple(warnings), effects=dict(stats.get("effects") or {}))


_SCENE_CACHE: dict = {}


def _load_scene(path):
    if path is None:
        return None
    if path not in _SCENE_CACHE:
        try:
            from .scene import load_scene
        except ImportError as exc:
            raise BadParameterError(
                "--scene needs meshtool.scene.load_scene, which is not available in this "
                f"build ({exc})", path) from None
        _SCENE_CACHE[path] = load_scene(path)
    return _SCENE_CACHE[path]


def _bake_one(job: _Job) -> FileResult:
    """Bake one file into its output; never raises for a bad file (the error is data)."""
    t0 = time.perf_counter()
    if is_url(job.src) or is_url(job.dst):
        return _bake_staged(job, t0)
    src, dst = Path(job.src), Path(job.dst)
    try:
        if not job.overwrite:
            rec = _up_to_date(src, dst, job.params, job.layout)
            if rec is not None:
                # an output that did not exist when the batch began was written by an earlier
                # try of this task (its worker died before it could report): baked, once
                return _file_result(src, dst, "baked" if job.fresh else "skipped", t0,
                                    rec.get("stats"))
            if dst.exists() and _read_output_record(dst) is None:
                raise BadParameterError(
                    f"output {dst} exists and was not written by meshtool "
                    "(use --overwrite to replace it)", src)
        fb = bake_file(src, dst, params=job.params, fmt=job.fmt, layout=job.layout,
                       scene=job.scene, asset_root=job.asset_root,
                       skip_outside_resources=job.skip_outside_resources)
        return replace(_file_result(src, dst, "baked", t0, fb.stats, warnings=fb.warnings),
                       dropped=fb.dropped)
    except MeshtoolError as exc:
        err = exc if exc.path else exc.with_path(src)
        return _file_result(src, dst, "failed", t0, error=str(err))
    except MemoryError:
        return _file_result(src, dst, "failed", t0, error=f"{src}: out of memory")
    except Exception as exc:  # a bug or an unexpected library error: still data, with its type
        import traceback
        return _file_result(src, dst, "failed", t0,
                            error=f"{src}: internal error: {type(exc).__name__}: {exc}",
                            warnings=(traceback.format_exc(),))


def _bake_staged(job: _Job, t0: float) -> FileResult:
    """:func:`_bake_one` for an input or output at a URL: stage the input into a local
    temporary folder (with the remote object's size and time, which the output records), bake
    it there, upload the outputs (:mod:`meshtool.io.remote`). URL outputs are always rebaked."""
    import tempfile
    from dataclasses import replace

    from .io import remote
    src, dst = job.src, job.dst
    try:
        with tempfile.TemporaryDirectory(prefix="meshtool-stage-") as d:
            local_in, local_out = Path(d) / "in", Path(d) / "out"
            local_in.mkdir()
            local_out.mkdir()
            if is_url(src):
                local_src = remote.stage_in(src, local_in)
                stamp = remote.input_stamp(src)
                if stamp and stamp["mtime_ns"]:
                    os.utime(local_src, ns=(stamp["mtime_ns"], stamp["mtime_ns"]))
            else:
                local_src = Path(src)
            name = os.path.basename(str(dst).rstrip("/"))
            local = _bake_one(replace(job, src=str(local_src), dst=str(local_out / name),
                                      overwrite=True, fresh=False))
            if local.status == "baked":
                if is_url(dst):
                    remote.upload(local_out / name, dst)
                else:                                           # a local output folder
                    from .io.atomic import atomic_write_bytes
                    for p in sorted(local_out.rglob("*")):
                        if p.is_file():
                            atomic_write_bytes(Path(dst).parent / p.relative_to(local_out),
                                               p.read_bytes())
    except MeshtoolError as exc:
        return _file_result(src, dst, "failed", t0, error=str(exc if exc.path else exc.with_path(src)))
    except OSError as exc:   # the store: missing object, permissions, network
        return _file_result(src, dst, "failed", t0,
                            error=f"{src}: {type(exc).__name__}: {' '.join(str(exc).split())}")
    error = local.error
    if error:
        error = error.replace(str(local_src), str(src))
    return replace(local, input=str(src), output=str(dst), error=error,
                   seconds=time.perf_counter() - t0)


def _bake_task(jobs: tuple) -> list:
    """One executor task: bake ``jobs`` (one file, or a group of small ones) in order.

    Compiled kernels use one thread: the executor's workers are the parallelism.
    """
    from .kernels.jit import num_threads
    with num_threads(1):
        return [_bake_one(job) for job in jobs]


#: Executor tasks: files under SMALL_FILE_BYTES are grouped, up to GROUP_BYTES and GROUP_FILES
#: per task, so that a library of tiny meshes does not pay the per-task cost per file.
SMALL_FILE_BYTES = 1 << 20
GROUP_BYTES = 8 << 20
GROUP_FILES = 32


def _group_jobs(jobs_list):
    """Split ``[(index, job), ...]`` into tasks: one per large file, groups of small files."""
    tasks, group, group_bytes = [], [], 0
    for i, job in jobs_list:
        try:
            size = os.path.getsize(job.src)
        except OSError:
            size = SMALL_FILE_BYTES     # let the task report the error
        if size >= SMALL_FILE_BYTES:
            tasks.append([(i, job)])
            continue
        if group and (group_bytes + size > GROUP_BYTES or len(group) >= GROUP_FILES):
            tasks.append(group)
            group, group_bytes = [], 0
        group.append((i, job))
        group_bytes += size
    if group:
        tasks.append(group)
    return tasks


def _run_on_executor(executor, jobs_list, plan, results, progress) -> None:
    """Bake ``jobs_list`` on ``executor`` into ``results`` (:func:`meshtool.executors.run_tasks`:
    a task that failed as a whole is rerun file by file, alone; a file that still fails is
    reported with the reason)."""
    from .executors import run_tasks, task_error
    tasks = _group_jobs(jobs_list)
    payload = [tuple(job for _, job in t) for t in tasks]
    for k, part, ok, value in run_tasks(executor, _bake_task, payload,
                                        key_prefix="meshtool-bake",
                                        split=lambda jobs: [(job,) for job in jobs]):
        members = tasks[k] if part is None else [tasks[k][part]]
        for n, (i, _job) in enumerate(members):
            src = plan[i][0]
            results[i] = value[n] if ok else FileResult(
                input=str(src), output=str(plan[i][1]), status="failed",
                error=f"{src}: task failed on every try: {task_error(value)}")
            if progress:
                progress(results[i])


def _exit_with(parent_pid: int) -> None:
    """Exit this worker (and its fork server) once the batch process is gone (e.g. kill -9):
    a killed batch must not leave workers baking on, or idle, behind it."""
    import signal
    import threading

    from .io.atomic import process_running

    server = os.getppid()  # the fork server that started this worker (or the batch itself)

    def watch():
        while True:
            time.sleep(0.5)
            if not process_running(parent_pid):  # gone, or a zombie nobody reaps
                # the fork server only while it is still this worker's parent: once it has
                # exited, the parent is whatever adopted the orphan (init, a subreaper such as
                # systemd --user or tini), which must never be signalled
                if server != parent_pid and os.getppid() == server:
                    try:
                        os.kill(server, signal.SIGTERM)
                    except OSError:
                        pass
                os._exit(1)

    threading.Thread(target=watch, name="meshtool-parent-watch", daemon=True).start()


def _worker_init(parent_pid: int | None = None, threads: int = 1) -> None:
    """A batch worker process: ``threads`` compute threads (the pool is the parallelism)."""
    import signal
    if parent_pid is not None:
        _exit_with(parent_pid)
    # Ctrl-C reaches the whole process group: the batch process decides (see
    # _stop_after_running); a worker interrupted anywhere (inside llvmlite, say) would cut a
    # file short and print noise
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ["OMP_NUM_THREADS"] = str(threads)
    from .kernels.jit import set_num_threads
    set_num_threads(threads)


def _stop_after_running(ex, futs) -> None:
    """Ctrl-C in a parallel batch: start no more files and wait for the files in progress
    (their outputs complete); a second Ctrl-C kills the workers at once (the temporary files
    they were writing stay hidden until the next run removes them)."""
    import concurrent.futures as cf
    running = [f for f in futs if not f.cancel()]   # cancel() fails once a file has started
    try:
        cf.wait(running)
    except KeyboardInterrupt:
        import threading
        # the batch is being abandoned: the pool's manager and queue threads race the workers
        # killed under them (CPython gh-107219) and may print a traceback; silence them
        threading.excepthook = lambda args: None
        for proc in list((getattr(ex, "_processes", None) or {}).values()):
            with contextlib.suppress(Exception):
                proc.kill()
        ex.shutdown(wait=True)    # the pool sees its workers gone and releases its queues
        raise


@contextlib.contextmanager
def _env_defaults(values: dict):
    """Set environment variables the user has not set, for the duration of the block."""
    added = [k for k in values if k not in os.environ]
    os.environ.update({k: values[k] for k in added})
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def _with_params(result: BakeResult, params: BakeParameters) -> BakeResult:
    from dataclasses import replace
    return replace(result, params=params)


def plan_batch(inputs, outdir, *, fmt: str = "same") -> list[tuple[Path, Path | None, str | None]]:
    """Pair every input file with its output path, or with the reason it cannot have one.

    An output path that equals an input path (e.g. ``-o`` is the input folder and the format
    is the same) or that two inputs would share is refused for that file.

    Returns
    -------
    list of (input, output or None, error or None)
    """
    from .io import format_of
    from .errors import UnsupportedFormatError
    pairs = collect_inputs(inputs, exclude=outdir)
    input_keys = {_key(p) for p, _ in pairs}
    taken: dict = {}
    plan = []
    for src, rel in pairs:
        try:
            in_fmt = format_of(src)
        except UnsupportedFormatError as exc:
            plan.append((src, None, str(exc)))
            continue
        dst = output_path_for(rel, outdir, in_fmt, fmt)
        key = _key(dst)
        if key in input_keys:
            plan.append((src, None, f"{src}: output path {dst} is an input; refusing to "
                                    "overwrite inputs (choose another -o or --format)"))
            continue
        if key in taken:
            plan.append((src, None, f"{src}: output path {dst} is also the output of "
                                    f"{taken[key]} (name collision)"))
            continue
        taken[key] = src
        plan.append((src, dst, None))
    return plan


def bake_files(inputs, outdir, *, criterion: Criterion = "eta", threshold: float | None = None,
               normals: NormalsMode = "auto", crease_angle_deg: float | None = None,
               format: OutFormat = "same", gltf_layout: Literal["split", "portable"] = "split",
               jobs: int | None = None, overwrite: bool = False, scene=None,
               summary: bool = True, progress=None, executor=None, asset_root=None,
               skip_outside_resources: bool = False) -> list[FileResult]:
    """Bake files and folders into ``outdir`` (mirroring relative paths); a bad file is data.

    Parameters
    ----------
    inputs : iterable of path
        Files and folders (searched recursively for the formats meshtool reads).
    outdir : path
        Output root; created when missing.
    criterion, threshold, normals, crease_angle_deg
        As in :func:`bake` and :func:`meshtool.load` (threshold default: the scene's diffuse
        budget with a scene, else 0.005).
    format : {"same", "ply", "glb", "gltf"}
        ``same``: glTF in, glTF out (same extension); everything else to binary PLY.
    gltf_layout : {"split", "portable"}
    jobs : int, optional
        Worker processes (default: the CPU count; 1 = in this process).
    overwrite : bool
        Rebake outputs that are up to date (same input size and mtime, same parameters).
    scene : path, optional
        Scene file for the specular guard (``meshtool.scene.load_scene``).
    summary : bool
        Write ``outdir/summary.json``.
    progress : callable, optional
        Called with each FileResult as it completes.
    executor : concurrent.futures.Executor or distributed.Client, optional
        Run the files there instead (``jobs`` is then not used): one task per file, small
        files grouped (:func:`_group_jobs`). Inputs and outputs must be paths that every
        worker reaches, or fsspec URLs (docs/distributed.md); the scene goes to the workers
        parsed. A worker that dies is retried by
        the executor (Dask does); a file written by a try whose worker died before reporting
        is listed as baked, once.
    asset_root : path, optional
        The folder every input's resources (glTF buffers and images, OBJ ``mtllib`` and
        maps, PLY ``TextureFile``) must lie in; default: each input's own folder.
    skip_outside_resources : bool
        A resource outside that folder is listed under ``dropped`` instead of failing the file.

    Returns
    -------
    list of FileResult
        In input order.

    Raises
    ------
    BadParameterError
        Invalid options or an input that does not exist (nothing is written then).
    """
    if format not in ("same", "ply", "glb", "gltf"):
        raise BadParameterError(f"unknown output format {format!r}; choose ply, glb, gltf or same")
    if gltf_layout not in ("split", "portable"):
        raise BadParameterError(f"unknown glTF layout {gltf_layout!r}; choose split or portable")
    scene_path = None if scene is None else os.path.abspath(str(scene))
    scene_tag = None
    if scene_path is not None:
        import hashlib
        try:
            scene_tag = hashlib.sha256(Path(scene_path).read_bytes()).hexdigest()[:16]
        except OSError as exc:
            raise BadParameterError(f"cannot read scene file: {exc.strerror}", scene) from None
        try:
            _load_scene(scene_path)      # fail early, once, with the scene's own message
        except BadParameterError:
            raise
        except MeshtoolError as exc:
            raise BadParameterError(exc.message, exc.path) from None
    scene_obj = _load_scene(scene_path)
    params = BakeParameters(criterion=criterion,
                            threshold=_threshold_for(threshold, scene_obj),
                            normals=normals, crease_angle_deg=crease_angle_deg, scene=scene_tag)
    remote_out = is_url(outdir)
    outdir = str(outdir).rstrip("/") if remote_out else Path(outdir)
    plan = plan_batch(inputs, outdir, fmt=format)
    from .io.atomic import remove_stale_temps
    existing = None
    if remote_out:
        from .io import remote
        fs, root = remote.filesystem(outdir)
        fs.makedirs(root, exist_ok=True)
        existing = remote.exists_set(outdir) if executor is not None else set()
    else:
        outdir.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(outdir)
    results: list = [None] * len(plan)
    jobs_list = []
    for i, (src, dst, err) in enumerate(plan):
        if err is not None:
            results[i] = FileResult(input=str(src), output=None if dst is None else str(dst),
                                    status="failed", error=err)
            if progress:
                progress(results[i])
            continue
        fmt = format if format != "same" else os.path.splitext(str(dst))[1][1:]
        fresh = executor is not None and not (str(dst) in existing if remote_out
                                              else Path(dst).exists())
        jobs_list.append((i, _Job(str(src), str(dst), params, fmt, gltf_layout, overwrite,
                                  scene_obj, fresh=fresh,
                                  asset_root=None if asset_root is None else str(asset_root),
                                  skip_outside_resources=skip_outside_resources)))
    n_jobs = jobs or os.cpu_count() or 1
    if executor is not None:
        _run_on_executor(executor, jobs_list, plan, results, progress)
        if not remote_out:
            remove_stale_temps(outdir)    # what workers that died in this run were writing
    elif n_jobs <= 1 or len(jobs_list) <= 1:
        from .kernels.jit import num_threads
        try:
            with num_threads(n_jobs):    # --jobs N = N cores in all, compiled kernels too
                for i, job in jobs_list:
                    results[i] = _bake_one(job)
                    if progress:
                        progress(results[i])
        except KeyboardInterrupt:
            if not remote_out:
                remove_stale_temps(outdir, own=True)   # the file this process was writing
            raise
    else:
        import concurrent.futures as cf
        import multiprocessing as mp
        ctx = mp.get_context("forkserver")
        # workers fork from a server that has imported the whole bake path once
        ctx.set_forkserver_preload(["meshtool.pipeline", "meshtool.loading", "meshtool.guard",
                                    "meshtool.io.ply_write", "meshtool.kernels.bake_stats"])
        n_workers = min(n_jobs, len(jobs_list))
        # the fork server starts with the first submit and keeps the environment it saw
        from .resources import BLAS_SINGLE_THREAD
        with _env_defaults(BLAS_SINGLE_THREAD), cf.ProcessPoolExecutor(
                max_workers=n_workers, mp_context=ctx, initializer=_worker_init,
                initargs=(os.getpid(), max(1, n_jobs // n_workers))) as ex:
            futs = {ex.submit(_bake_one, job): i for i, job in jobs_list}
            n_returned = 0
            try:
                for fut in cf.as_completed(futs):
                    i = futs[fut]
                    try:
                        results[i] = fut.result()
                        n_returned += 1
                    except Exception as exc:  # worker died (e.g. killed by the OOM killer)
                        src = plan[i][0]
                        hint = (_UNGUARDED_HINT if n_returned == 0
                                and _unguarded_script_possible()
                                and isinstance(exc, cf.process.BrokenProcessPool) else "")
                        results[i] = FileResult(
                            input=str(src), output=str(plan[i][1]), status="failed",
                            error=f"{src}: worker failed: {type(exc).__name__}: {exc}{hint}")
                    if progress:
                        progress(results[i])
            except KeyboardInterrupt:
                _stop_after_running(ex, futs)
                raise
    if summary:
        write_summary(results, outdir, params, layout=gltf_layout)
    return results


_UNGUARDED_HINT = (" (if bake_files was called at the top level of a script: every worker runs "
                   "the script again on start, as Python's multiprocessing does; put the call "
                   "under `if __name__ == \"__main__\":`, or pass jobs=1)")


def _unguarded_script_possible() -> bool:
    """Whether ``__main__`` is a script file (not ``python -m``, not the meshtool command),
    which a worker re-imports on start."""
    import sys
    main = sys.modules.get("__main__")
    if main is None or getattr(getattr(main, "__spec__", None), "name", None):
        return False
    path = getattr(main, "__file__", None)
    return bool(path) and os.path.basename(str(path)) != "meshtool"


def write_summary(results, outdir, params: BakeParameters | None = None, *,
                  layout: str = "split") -> Path:
    """Write ``outdir/summary.json`` (atomically) from a batch's FileResults."""
    from .io.atomic import atomic_write_bytes
    from . import __version__
    files = [r.to_json() for r in results]
    for f in files:   # tracebacks stay out of the summary
        f["warnings"] = [w for w in f["warnings"] if not w.startswith("Traceback")]
    totals = {
        "files": len(results),
        "baked": sum(r.status == "baked" for r in results),
        "skipped": sum(r.status == "skipped" for r in results),
        "failed": sum(r.status == "failed" for r in results),
        "faces": sum(r.faces or 0 for r in results if r.ok),
        "faces_normalize": sum(r.faces_normalize or 0 for r in results if r.ok),
    }
    totals["skip_rate"] = (1 - totals["faces_normalize"] / totals["faces"]) if totals["faces"] else 0.0
    doc = {"schema": SCHEMA_VERSION, "meshtool": __version__,
           "parameters": None if params is None else params.to_json(), "gltf_layout": layout,
           "totals": totals, "files": files}
    data = (json.dumps(_json_safe(doc), indent=2, allow_nan=False) + "\n").encode()
    if is_url(outdir):
        from .io.remote import join, write_bytes
        path = join(str(outdir), "summary.json")
        try:
            write_bytes(path, data)
        except OSError as exc:
            raise MeshtoolError(f"cannot write summary: {exc}", path) from exc
        return path
    path = Path(outdir) / "summary.json"
    try:
        atomic_write_bytes(path, data)
    except OSError as exc:   # e.g. a read-only output folder: a clear error, not a traceback
        raise MeshtoolError(f"cannot write summary: {exc.strerror or exc}", path) from exc
    return path
