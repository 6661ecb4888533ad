"""``bake_files``: the bake of files and folders, on the batch engine.

Plan (inputs -> outputs by the naming rule, :mod:`.plan`), resume (outputs verified against
the manifest, :mod:`.resume`), the per-file bake (:func:`._bake.bake_file`), the executor
(:func:`.engine.run_files`), the manifest and ``summary.json``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

from ..errors import BadParameterError, MeshtoolError
from ..io.remote import is_url
from ._bake import BakeParameters, bake_file, check_gltf_layout, file_entries
from .engine import run_files
from .inputs import input_bytes
from .plan import OUT_FORMATS, output_format, plan_batch
from .resume import NotMeshtoolOutput, append_manifest, check_up_to_date, manifest_entry, \
    read_manifest
from .results import BAKED, FAILED, UP_TO_DATE, FileResult, file_result, write_summary

__all__ = ["bake_files", "Job", "bake_one"]

Criterion = Literal["eta", "eta-quadratic", "eta-linear", "bound"]
NormalsMode = Literal["auto", "file", "area", "angle", "uniform"]
OutFormat = Literal["ply", "glb", "gltf", "usd", "usda", "usdc", "same"]


@dataclass(frozen=True)
class Job:
    """One file of a bake, as sent to a worker."""

    src: str
    dst: str
    params: BakeParameters
    fmt: str
    layout: str
    overwrite: bool
    scene: object | None        # the parsed Scene: workers need not reach the scene file
    outdir: str = ""            # the output folder (manifest names are relative to it)
    entry: dict | None = None   # the manifest's entry for dst (None: none)
    remote: bool = False        # the batch runs on an executor (errors name the worker)
    asset_root: str | None = None   # resources may lie anywhere inside it (default: src's folder)
    skip_outside_resources: bool = False    # list them under dropped instead of failing


def _missing_input(job: Job) -> str | None:
    """The error of an input this process cannot see (on a cluster: naming the worker)."""
    if os.path.lexists(job.src):
        return None
    if job.remote:
        from ..executors import worker_name
        return (f"{job.src}: no such file on {worker_name()} (the workers must see the "
                "inputs at the same absolute path, or use URLs; docs/distributed.md)")
    return f"{job.src}: no such file or folder"


def bake_one(job: Job) -> FileResult:
    """Bake one file into its output; never raises for a bad file (the error is data)."""
    t0 = time.perf_counter()
    if is_url(job.src) or is_url(job.dst):
        return _bake_staged(job, t0)
    src, dst = Path(job.src), Path(job.dst)
    missing = _missing_input(job)
    if missing:
        return file_result(src, dst, FAILED, t0, error=missing)
    try:
        reason = "overwrite"
        if not job.overwrite:
            try:
                rec, reason = check_up_to_date(src, dst, job.params.to_json(),
                                               record_layout(job.fmt, job.layout),
                                               job.entry, job.outdir)
            except NotMeshtoolOutput:
                raise BadParameterError(f"output {dst} exists and was not written by meshtool "
                                        "(use --overwrite to replace it)", src) from None
            if rec is not None:
                e = job.entry or {}
                return file_result(src, dst, UP_TO_DATE, t0, rec.get("stats"), reason=reason,
                                   files=tuple(e.get("files") or ()),
                                   flags_sha256=e.get("flags_sha256"))
        try:
            from ..resources import check_file_memory
            check_file_memory(src)
        except ImportError:  # pragma: no cover
            pass
        fb = bake_file(src, dst, job.params, fmt=job.fmt, layout=job.layout, scene=job.scene,
                       asset_root=job.asset_root,
                       skip_outside_resources=job.skip_outside_resources)
        return file_result(src, dst, BAKED, t0, fb.stats, warnings=fb.warnings, reason=reason,
                           files=tuple(file_entries(fb.files, job.outdir or dst.parent)),
                           dropped=tuple(fb.dropped), flags_sha256=fb.flags_sha256)
    except MeshtoolError as exc:
        err = exc if exc.path else exc.with_path(src)
        return file_result(src, dst, FAILED, t0, error=str(err))
    except MemoryError:
        return file_result(src, dst, FAILED, t0, error=f"{src}: out of memory")
    except Exception as exc:  # a bug or an unexpected library error: still data, with its type
        import traceback
        return file_result(src, dst, FAILED, t0,
                           error=f"{src}: internal error: {type(exc).__name__}: {exc}",
                           warnings=(traceback.format_exc(),))


def _bake_staged(job: Job, t0: float) -> FileResult:
    """:func:`bake_one` for an input or output at a URL: stage the input into a local
    temporary folder (with the remote object's size and time, which the output records), bake
    it there, upload the outputs (:mod:`meshtool.io.remote`). URL outputs are always rebaked."""
    import tempfile

    from ..io import remote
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
            local = bake_one(replace(job, src=str(local_src), dst=str(local_out / name),
                                     overwrite=True, outdir=str(local_out), entry=None,
                                     remote=False))
            if local.status == BAKED:
                if is_url(dst):
                    remote.upload(local_out / name, dst)
                else:                                           # a local output folder
                    from ..io.atomic import atomic_write_bytes
                    for p in sorted(local_out.rglob("*")):
                        if p.is_file():
                            atomic_write_bytes(Path(dst).parent / p.relative_to(local_out),
                                               p.read_bytes())
    except MeshtoolError as exc:
        return file_result(src, dst, FAILED, t0, error=str(exc if exc.path else exc.with_path(src)))
    except OSError as exc:   # the store: missing object, permissions, network
        return file_result(src, dst, FAILED, t0,
                           error=f"{src}: {type(exc).__name__}: {' '.join(str(exc).split())}")
    error = local.error
    if error:
        error = error.replace(str(local_src), str(src))
    return replace(local, input=str(src), output=str(dst), error=error,
                   reason="URL outputs are always baked" if local.ok else local.reason,
                   seconds=time.perf_counter() - t0)


def _size_of(job: Job):
    return input_bytes(job.src)


def _task_failed(job: Job, reason: str) -> FileResult:
    return FileResult(input=job.src, output=job.dst, status=FAILED,
                      error=f"{job.src}: task failed on every try: {reason}")


def _bake_params(criterion, threshold, normals, crease_angle_deg, scene, normal_bits=None,
                 tiers=None):
    """(BakeParameters, Scene or None): the options checked once, before any file is read."""
    from ..pipeline import _threshold_for
    from ..scene import as_scene
    try:
        scene_obj = as_scene(scene)
    except BadParameterError:
        raise
    except MeshtoolError as exc:       # an unreadable scene file is a usage error
        raise BadParameterError(exc.message, exc.path) from None
    params = BakeParameters(criterion=criterion, threshold=_threshold_for(threshold, scene_obj),
                            normals=normals, crease_angle_deg=crease_angle_deg,
                            scene=None if scene_obj is None else scene_obj.source_hash,
                            normal_bits=normal_bits, tiers=tiers)
    return params, scene_obj


def record_layout(fmt: str, gltf_layout: str) -> str:
    """The layout an output's record holds: ``"usd"`` for OpenUSD formats, else the glTF one."""
    return "usd" if fmt in ("usd", "usda", "usdc") else gltf_layout


def bake_files(inputs, outdir, *, criterion: Criterion = "eta", threshold: float | None = None,
               normals: NormalsMode = "auto", crease_angle_deg: float | str | None = "auto",
               format: OutFormat = "same",
               gltf_layout: Literal["split", "portable", "features"] = "split",
               jobs: int | None = None, overwrite: bool = False, scene=None,
               summary: bool = True, progress=None, executor=None, asset_root=None,
               skip_outside_resources: bool = False,
               normal_bits: int | None = None, tiers=None) -> list[FileResult]:
    """Bake files and folders into ``outdir`` (mirroring relative paths); a bad file is data.

    Parameters
    ----------
    inputs : path, URL or iterable of them
        Files and folders (searched recursively for the formats meshtool reads).
    outdir : path or URL
        Output root; created when missing. Output names: docs/bake.md (``cube.obj`` ->
        ``cube.obj.ply``, ``cube.ply`` -> ``cube.ply``).
    criterion, threshold, normals, crease_angle_deg
        As in :func:`meshtool.bake` and :func:`meshtool.load` (threshold: a number in [0, 1],
        default the scene's diffuse budget with a scene, else 0.005; crease angle ``"auto"``,
        None or degrees).
    format : {"same", "ply", "glb", "gltf"}
        ``same``: glTF in, glTF out (same extension); everything else to binary PLY.
    gltf_layout : {"split", "portable", "features"}
        docs/schema.md.
    jobs : int, optional
        Worker processes (default: the cores; 1 = in this process). Safe from a script's top
        level: the workers never run the calling script again.
    overwrite : bool
        Rebake outputs that are up to date.
    scene : Scene, path or dict, optional
        The specular guard's scene (:func:`meshtool.scene.as_scene`).
    summary : bool
        Write ``outdir/summary.json``.
    progress : callable, optional
        Called with each FileResult as it completes.
    executor : concurrent.futures.Executor or distributed.Client, optional
        Run the files there instead (``jobs`` is then not used): one task per file, small
        files grouped. Local paths are made absolute first; the workers must see them at
        those paths, or inputs and outputs are fsspec URLs (docs/distributed.md). The scene
        goes to the workers parsed.
    asset_root : path, optional
        Inputs may read resources (glTF buffers and images, OBJ ``mtllib`` and maps, PLY
        ``TextureFile``) from anywhere inside this folder; default: each input's own folder.
    skip_outside_resources : bool
        A resource outside that folder is listed under ``dropped`` instead of failing the file.
    normal_bits : {8, 10, 12, 16}, optional
        As in :func:`meshtool.bake`: flags that hold after N-bit snorm quantization.
    tiers : sequence of str, optional
        As in :func:`meshtool.bake`: per-face method classes (e.g. ``("none", "newton",
        "exact")``), written beside the flags (docs/schema.md); part of the parameters a
        rerun compares.

    Returns
    -------
    list of FileResult
        In input order; an input that does not exist is a failed file.

    Raises
    ------
    BadParameterError
        Invalid options (nothing is read or written then).
    NoInputError
        The inputs hold no mesh file (``"no mesh files found in ..."``).
    """
    if format not in OUT_FORMATS:
        raise BadParameterError(f"unknown output format {format!r}; choose ply, glb, gltf or same")
    check_gltf_layout(gltf_layout)
    params, scene_obj = _bake_params(criterion, threshold, normals, crease_angle_deg, scene,
                                     normal_bits, tiers)
    remote_out = is_url(outdir)
    outdir = str(outdir).rstrip("/") if remote_out else Path(os.path.abspath(outdir))
    plan = plan_batch(inputs, outdir, fmt=format)
    from ..io.atomic import remove_stale_temps
    if remote_out:
        from ..io import remote
        fs, root = remote.filesystem(outdir)
        fs.makedirs(root, exist_ok=True)
        manifest = {}
    else:
        try:
            outdir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise MeshtoolError(f"cannot create the output folder: {exc.strerror or exc}",
                                outdir) from None
        remove_stale_temps(outdir)
        manifest = read_manifest(outdir)
    results: list = [None] * len(plan)
    todo, jobs_list = [], []
    for i, item in enumerate(plan):
        src, dst, err = item
        if err is not None:
            results[i] = FileResult(input=str(src), output=None if dst is None else str(dst),
                                    status=FAILED, error=err)
            if progress:
                progress(results[i])
            continue
        in_fmt = os.path.splitext(str(src))[1][1:].lower()
        fmt = output_format(in_fmt, format)
        name = None if remote_out else os.path.relpath(dst, outdir).replace(os.sep, "/")
        todo.append(i)
        jobs_list.append(Job(str(src), str(dst), params, fmt, gltf_layout, overwrite, scene_obj,
                             outdir=str(outdir), entry=manifest.get(name) if name else None,
                             remote=executor is not None,
                             asset_root=None if asset_root is None else os.path.abspath(asset_root),
                             skip_outside_resources=bool(skip_outside_resources)))
    unrecorded: dict = {}

    def on_result(r: FileResult) -> None:
        if r.status == BAKED and not remote_out and r.files:   # what resume checks next time
            name = os.path.relpath(r.output, outdir).replace(os.sep, "/")
            try:
                layout = record_layout(format, gltf_layout)
                append_manifest(outdir, [manifest_entry(name, r.input, params.to_json(),
                                                        layout, r.files, r.flags_sha256,
                                                        _stats_of(r))])
            except OSError as exc:     # the output is complete; a rerun bakes it again
                unrecorded[r.input] = (f"not recorded in the manifest ({exc.strerror or exc}); "
                                       "a rerun bakes it again")
        if progress:
            progress(r)

    try:
        done = run_files(bake_one, jobs_list, jobs=jobs, executor=executor, progress=on_result,
                         failed=_task_failed, size_of=_size_of, key_prefix="meshtool-bake")
    except KeyboardInterrupt:
        if not remote_out:
            remove_stale_temps(outdir, own=True)   # the file this process was writing
        raise
    for i, r in zip(todo, done):
        results[i] = r if r.input not in unrecorded else replace(
            r, warnings=(*r.warnings, unrecorded[r.input]))
    if executor is not None and not remote_out:
        remove_stale_temps(outdir)    # what workers that died in this run were writing
    if summary:
        write_summary(results, outdir, params, layout=gltf_layout)
    return results


def _stats_of(r: FileResult) -> dict:
    return {"faces": r.faces, "faces_normalize": r.faces_normalize, "skip_rate": r.skip_rate,
            "skip_rate_area": r.skip_rate_area, "faces_highlight": r.faces_highlight,
            **({} if r.faces_tier is None else {"faces_tier": r.faces_tier})}
