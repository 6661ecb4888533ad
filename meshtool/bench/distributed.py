"""Benchmark: files/s of a batch on Dask against the local process pool, on this machine.

Two libraries, written once: many small meshes (default 200 x 2,000 faces) and a few large
ones (default 4 x 1,000,000 faces). Each is baked, in interleaved repeats, by whole
``meshtool bake`` processes as a user runs them:

- ``local``: ``--jobs N`` (the process pool);
- ``dask_new``: ``--executor dask --jobs N``, a LocalCluster started for the run;
- ``dask_running``: ``--executor dask --scheduler ADDRESS``, a LocalCluster of N workers
  that this benchmark keeps running (what a real cluster is: no start-up per run).

and, in this process against that running cluster, ``bake_files(executor=client)`` with the
small files grouped (the default) and with one task per file, which shows what grouping saves.
Medians, files/s and ratios to ``local`` are printed and written as JSON.

Usage: ``meshtool bench distributed [--small 200x2000] [--large 4x1000000] [--workers 2]
[--repeats 3] [--json PATH]`` or ``python -m meshtool.bench.distributed ...``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["main", "run"]


def _library(folder: Path, n_meshes: int, n_faces: int) -> int:
    from .bake import write_input_ply
    folder.mkdir(parents=True, exist_ok=True)
    return sum(write_input_ply(folder / f"m{i:04d}.ply", n_faces, seed=i)
               for i in range(n_meshes))


def _cmd(folder, out, *extra):
    return [sys.executable, "-m", "meshtool", "bake", str(folder), "-o", str(out), "-q",
            "--overwrite", *extra]


def _in_process(client, folder, out, *, grouped: bool) -> float:
    import meshtool.batch.engine as engine
    from meshtool.batch import bake_files
    saved = engine.GROUP_FILES
    engine.GROUP_FILES = saved if grouped else 1
    try:
        t0 = time.perf_counter()
        res = bake_files([folder], out, executor=client, overwrite=True)
        dt = time.perf_counter() - t0
    finally:
        engine.GROUP_FILES = saved
    if any(r.status != "baked" for r in res):
        raise RuntimeError(f"a file failed: {next(r.error for r in res if r.status != 'baked')}")
    return dt


def run(*, small=(200, 2_000), large=(4, 1_000_000), workers: int = 2, repeats: int = 3,
        workdir=None) -> dict:
    """Run the measurements; returns the figures as a JSON-ready dict."""
    import distributed

    from .bake import _timed

    tmp = None
    if workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="meshtool-bench-dask-")
        workdir = tmp.name
    work = Path(workdir)
    out: dict = {"machine": {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                             "distributed": distributed.__version__,
                             "loadavg_start": list(os.getloadavg())},
                 "workers": workers, "repeats": repeats, "libraries": {}}
    try:
        with distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                      processes=True, dashboard_address=":0") as cluster, \
                distributed.Client(cluster) as client:
            for name, (n_meshes, n_faces) in (("small", small), ("large", large)):
                folder = work / name
                faces = _library(folder, n_meshes, n_faces)
                variants = {
                    "local": _cmd(folder, work / f"{name}_local", "--jobs", str(workers)),
                    "dask_new": _cmd(folder, work / f"{name}_dask_new", "--executor", "dask",
                                     "--jobs", str(workers)),
                    "dask_running": _cmd(folder, work / f"{name}_dask_running", "--executor",
                                         "dask", "--scheduler", cluster.scheduler_address),
                }
                times: dict = {k: [] for k in variants}
                times["api_grouped"], times["api_per_file"] = [], []
                for cmd in variants.values():               # warm: numba cache, page cache
                    _timed(cmd)
                _in_process(client, folder, work / f"{name}_api", grouped=True)
                for r in range(repeats):
                    order = list(variants)
                    order = order[r % len(order):] + order[:r % len(order)]
                    for k in order:
                        times[k].append(_timed(variants[k]))
                    times["api_grouped"].append(
                        _in_process(client, folder, work / f"{name}_api", grouped=True))
                    times["api_per_file"].append(
                        _in_process(client, folder, work / f"{name}_api", grouped=False))
                med = {k: statistics.median(v) for k, v in times.items()}
                out["libraries"][name] = {
                    "meshes": n_meshes, "faces_total": faces,
                    "seconds_median": med, "seconds_runs": times,
                    "files_per_s": {k: n_meshes / v for k, v in med.items()},
                    "ratio_to_local": {k: v / med["local"] for k, v in med.items()},
                }
    finally:
        out["machine"]["loadavg_end"] = list(os.getloadavg())
        if tmp is not None:
            tmp.cleanup()
    return out


def _print(res: dict) -> None:
    m = res["machine"]
    print(f"machine {m['cpu_count']} cores, load average {m['loadavg_start'][0]:.1f} at the "
          f"start, {m['loadavg_end'][0]:.1f} at the end; {res['workers']} workers; "
          f"medians of {res['repeats']}")
    for name, r in res["libraries"].items():
        print(f"{name}: {r['meshes']} meshes, {r['faces_total']:,} faces")
        for k, s in r["seconds_median"].items():
            print(f"  {k:<13} {s:7.2f} s  {r['files_per_s'][k]:8.1f} files/s  "
                  f"{r['ratio_to_local'][k]:5.2f}x the time of local")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="meshtool bench distributed",
                                description=__doc__.split("\n")[0])
    p.add_argument("--small", default="200x2000", help="MESHESxFACES of the small library")
    p.add_argument("--large", default="4x1000000", help="MESHESxFACES of the large library")
    p.add_argument("--workers", type=int, default=2, help="local --jobs and Dask workers")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--workdir", default=None, help="keep inputs/outputs here (default: temp)")
    p.add_argument("--json", dest="json_path", default=None, help="write the figures here")
    a = p.parse_args(argv)
    from .bake import meshes_x_faces, report
    res = run(small=meshes_x_faces(p, "--small", a.small),
              large=meshes_x_faces(p, "--large", a.large), workers=a.workers,
              repeats=a.repeats, workdir=a.workdir)
    return report(res, _print, a.json_path)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
