"""Benchmark of the whole bake against bare I/O, of --jobs scaling, and of peak memory.

Three measurements, each of whole processes (interpreter start and imports included, as a
user sees them):

1. ``io``: on a binary PLY of about 1M faces, the wall time of ``meshtool bake FILE -o DIR``
   (its default: the kernels on every core) and of the same with ``--jobs 1`` (one core)
   against, in the same run, a process that only loads the same file with trimesh
   (``process=False``) and writes it back with trimesh's ``export_ply`` including the same face
   properties (eta, bound, normalize, quality as float32) and vertex normals (given, not
   computed): the bare I/O, which runs on one core. Repeats are interleaved; medians are
   reported. Targets (issue 13): at most 1.0x the bare I/O at 1.3M faces, 0.6x at 21M.
2. ``jobs``: a folder of 20 meshes baked with ``--jobs 1`` and with ``--jobs 2``. Target: at
   least 1.7x (needs two free cores).
3. ``memory``: peak resident memory (``ru_maxrss`` of the bake process) per face on a mesh of
   about 5M faces.

For the io and memory bakes it also prints the stage times of the last run (read, normals,
bake, write) and the peak resident memory at the end of each, from ``summary.json``'s
``stages``.

Usage: ``meshtool bench bake [--faces 1000000] [--big-faces 5000000] [--folder 20x100000]
[--repeats 3] [--json PATH] [--skip io,jobs,memory]`` or ``python scripts/bench_bake.py ...``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["main", "run", "write_input_ply", "write_positions_ply", "meshes_x_faces", "report"]

_BARE_IO = r"""
import sys, numpy as np, trimesh
src, dst = sys.argv[1], sys.argv[2]
m = trimesh.load(src, process=False)
n = len(m.faces)
z = np.zeros(n, dtype=np.float32)
m.face_attributes = {"eta": z, "bound": z, "normalize": z, "quality": z}
m.vertex_normals = np.zeros((len(m.vertices), 3), dtype=np.float32)
data = trimesh.exchange.ply.export_ply(m, encoding="binary", vertex_normal=True,
                                       include_attributes=True)
with open(dst, "wb") as fh:
    fh.write(data)
"""

_PEAK = r"""
import resource, subprocess, sys
rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024, rc)
"""


def write_positions_ply(path, vertices, faces) -> None:
    """Write a binary little-endian PLY of positions (float32) and triangles (int32) only."""
    import numpy as np
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(vertices)}\n"
              "property float x\nproperty float y\nproperty float z\n"
              f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    vp = np.ascontiguousarray(vertices, dtype="<f4")
    fp = np.empty(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    fp["n"] = 3
    fp["i"] = faces
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(vp.tobytes())
        fh.write(fp.tobytes())


def write_input_ply(path, n_faces: int, *, seed: int = 0) -> int:
    """Write a bumpy sphere of about ``n_faces`` faces as binary PLY (positions only).

    Returns
    -------
    int
        The number of faces written.
    """
    from ..bench.kernels import bumpy_sphere
    v, f = bumpy_sphere(n_faces, seed=seed)
    # positions only: the bake computes the normals (angle weighted, no crease split), as for
    # a scan
    write_positions_ply(path, v, f)
    return int(len(f))


def _env():
    root = str(Path(__file__).resolve().parents[2])
    return {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _timed_cpu(cmd) -> tuple[float, float]:
    """(wall seconds, CPU seconds: user + system) of one child process."""
    import resource
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_env(), text=True)
    dt = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed ({r.returncode}): {r.stderr[-2000:]}")
    return dt, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _timed(cmd) -> float:
    return _timed_cpu(cmd)[0]


def _bake_cmd(inputs, out, jobs=1):
    # --crease-angle none: the smooth bumpy sphere's angle-weighted normals, one per vertex,
    # as the bare I/O writes them (the default 30 degree split would add a few vertices).
    # jobs=None: the command's default (every core)
    return [sys.executable, "-m", "meshtool", "bake", *map(str, inputs), "-o", str(out), "-q",
            "--overwrite", *(() if jobs is None else ("--jobs", str(jobs))),
            "--crease-angle", "none"]


def io_target(n_faces: int) -> float:
    """Issue 13's target ratio of the bake to the bare I/O: 1.0x up to 1.3M faces, 0.6x from
    21M faces (at least 5M faces: 0.6x, where the bare I/O dominates)."""
    return 1.0 if n_faces < 5_000_000 else 0.6


def bench_io(work: Path, n_faces: int, repeats: int) -> dict:
    src = work / "io_input.ply"
    n = write_input_ply(src, n_faces)
    runs = {"bake": ([], []), "bake_jobs1": ([], []), "bare_io": ([], [])}
    cmds = {"bake": _bake_cmd([src], work / "io_out", None),
            "bake_jobs1": _bake_cmd([src], work / "io_out1", 1),
            "bare_io": [sys.executable, "-c", _BARE_IO, str(src), str(work / "io_bare.ply")]}
    for cmd in cmds.values():                          # warm: numba cache, page cache
        _timed(cmd)
    for _ in range(repeats):
        for key, cmd in cmds.items():
            w, c = _timed_cpu(cmd)
            runs[key][0].append(w)
            runs[key][1].append(c)
    med = {k: (statistics.median(w), statistics.median(c)) for k, (w, c) in runs.items()}
    (b, bc), (b1, b1c), (io, ioc) = med["bake"], med["bake_jobs1"], med["bare_io"]
    # the bare I/O and --jobs 1 run one compute thread, so their CPU seconds are the wall
    # time a quiet machine would show; on a loaded one they are the steadier comparison
    return {"faces": n, "bake_s": b, "bake_jobs1_s": b1, "bare_io_s": io, "ratio": b / io,
            "ratio_jobs1": b1 / io, "target_ratio": io_target(n),
            "bake_cpu_s": bc, "bake_jobs1_cpu_s": b1c, "bare_io_cpu_s": ioc,
            "cpu_ratio_jobs1": b1c / ioc,
            "bake_runs_s": runs["bake"][0], "bake_jobs1_runs_s": runs["bake_jobs1"][0],
            "bare_io_runs_s": runs["bare_io"][0],
            "bake_runs_cpu_s": runs["bake"][1], "bake_jobs1_runs_cpu_s": runs["bake_jobs1"][1],
            "bare_io_runs_cpu_s": runs["bare_io"][1],
            "stages": _stages(work / "io_out"), "stages_jobs1": _stages(work / "io_out1"),
            "output_bytes": (work / "io_out" / "io_input.ply").stat().st_size,
            "bare_output_bytes": (work / "io_bare.ply").stat().st_size}


def bench_jobs(work: Path, n_meshes: int, n_faces: int, repeats: int) -> dict:
    folder = work / "folder"
    folder.mkdir(exist_ok=True)
    total = 0
    for i in range(n_meshes):
        total += write_input_ply(folder / f"m{i:02d}.ply", n_faces, seed=i)
    t1, t2 = [], []
    _timed(_bake_cmd([folder], work / "jobs_out", 2))
    for _ in range(repeats):
        t1.append(_timed(_bake_cmd([folder], work / "jobs_out", 1)))
        t2.append(_timed(_bake_cmd([folder], work / "jobs_out", 2)))
    a, b = statistics.median(t1), statistics.median(t2)
    return {"meshes": n_meshes, "faces_total": total, "jobs1_s": a, "jobs2_s": b,
            "speedup": a / b, "target_speedup": 1.7, "jobs1_runs_s": t1, "jobs2_runs_s": t2,
            "cpu_count": os.cpu_count()}


def bench_memory(work: Path, n_faces: int) -> dict:
    src = work / "mem_input.ply"
    n = write_input_ply(src, n_faces)
    r = subprocess.run([sys.executable, "-c", _PEAK, *_bake_cmd([src], work / "mem_out", None)],
                       capture_output=True, text=True, env=_env())
    peak, rc = r.stdout.split()
    if int(rc) != 0:
        raise RuntimeError(f"bake of the memory mesh failed ({rc})")
    base = subprocess.run([sys.executable, "-c", _PEAK, sys.executable, "-c",
                           "import meshtool.pipeline, meshtool.loading, numpy, numba"],
                          capture_output=True, text=True, env=_env()).stdout.split()[0]
    return {"faces": n, "peak_rss_bytes": int(peak), "bytes_per_face": int(peak) / n,
            "stages": _stages(work / "mem_out"),
            "baseline_rss_bytes": int(base),
            "bytes_per_face_above_baseline": (int(peak) - int(base)) / n}


def _stages(outdir: Path) -> dict:
    """The last bake's stage times and peaks (summary.json's ``stages``: read, normals, bake,
    write), {} where the summary has none."""
    try:
        (f,) = json.loads((outdir / "summary.json").read_text())["files"]
        return dict(f.get("stages") or {})
    except (OSError, ValueError, KeyError):
        return {}


def _print_stages(stages: dict, faces: int, what: str = "", peaks: bool = True) -> None:
    """The stage times; their peaks only where the bake ran from a small process (the memory
    run): a child forked from this one starts with its peak (Linux keeps ``ru_maxrss``
    across ``fork`` and ``exec``), and this one holds the input it wrote."""
    if stages:
        print(f"       stages{' of ' + what if what else ''} (last run): " + ", ".join(
            f"{k} {v['seconds']:.2f} s" + (f" (peak {v['peak_rss_bytes'] / faces:.0f} B/face)"
                                           if peaks else "")
            for k, v in stages.items()))


def run(*, faces=1_000_000, big_faces=5_000_000, folder=(20, 100_000), repeats=3,
        skip=(), workdir=None) -> dict:
    """Run the selected measurements; returns the figures as a JSON-ready dict."""
    tmp = None
    if workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="meshtool-bench-bake-")
        workdir = tmp.name
    work = Path(workdir)
    work.mkdir(parents=True, exist_ok=True)
    res = {"machine": {"python": platform.python_version(), "platform": platform.platform(),
                       "cpu_count": os.cpu_count(), "loadavg_start": list(os.getloadavg())}}
    try:
        if "io" not in skip:
            res["io"] = bench_io(work, faces, repeats)
        if "jobs" not in skip:
            res["jobs"] = bench_jobs(work, folder[0], folder[1], repeats)
        if "memory" not in skip:
            res["memory"] = bench_memory(work, big_faces)
    finally:
        if tmp is not None:
            tmp.cleanup()
    res["machine"]["loadavg_end"] = list(os.getloadavg())   # other jobs inflate wall times
    return res


def _print(res: dict) -> None:
    m = res.get("machine", {})
    if "loadavg_end" in m:
        print(f"machine {m['cpu_count']} cores, load average {m['loadavg_start'][0]:.1f} at the "
              f"start, {m['loadavg_end'][0]:.1f} at the end")
    if "io" in res:
        r = res["io"]
        print(f"io     {r['faces']:,} faces: bake {r['bake_s']:.2f} s, bare trimesh I/O "
              f"{r['bare_io_s']:.2f} s -> {r['ratio']:.2f}x (target <= {r['target_ratio']}x); "
              f"--jobs 1 {r['bake_jobs1_s']:.2f} s -> {r['ratio_jobs1']:.2f}x (CPU "
              f"{r['bake_jobs1_cpu_s']:.2f} s vs {r['bare_io_cpu_s']:.2f} s -> "
              f"{r['cpu_ratio_jobs1']:.2f}x)")
        _print_stages(r.get("stages"), r["faces"], peaks=False)
        _print_stages(r.get("stages_jobs1"), r["faces"], "--jobs 1", peaks=False)
    if "jobs" in res:
        r = res["jobs"]
        print(f"jobs   {r['meshes']} meshes, {r['faces_total']:,} faces: --jobs 1 {r['jobs1_s']:.2f} s, "
              f"--jobs 2 {r['jobs2_s']:.2f} s -> {r['speedup']:.2f}x (target >= "
              f"{r['target_speedup']}x; {r['cpu_count']} cores)")
    if "memory" in res:
        r = res["memory"]
        print(f"memory {r['faces']:,} faces: peak RSS {r['peak_rss_bytes'] / 2**20:.0f} MiB = "
              f"{r['bytes_per_face']:.0f} B/face ({r['bytes_per_face_above_baseline']:.0f} B/face "
              f"above the {r['baseline_rss_bytes'] / 2**20:.0f} MiB of the imports)")
        _print_stages(r.get("stages"), r["faces"])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="meshtool bench bake", description=__doc__.split("\n")[0])
    p.add_argument("--faces", type=int, default=1_000_000, help="faces of the I/O mesh")
    p.add_argument("--big-faces", type=int, default=5_000_000, help="faces of the memory mesh")
    p.add_argument("--folder", default="20x100000", help="MESHESxFACES of the --jobs folder")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--skip", default="", help="comma list of io, jobs, memory")
    p.add_argument("--workdir", default=None, help="keep inputs/outputs here (default: temp)")
    p.add_argument("--json", dest="json_path", default=None, help="write the figures here")
    a = p.parse_args(argv)
    folder = meshes_x_faces(p, "--folder", a.folder)
    skip = {s.strip() for s in a.skip.split(",") if s.strip()}
    res = run(faces=a.faces, big_faces=a.big_faces, folder=folder, repeats=a.repeats,
              skip=skip, workdir=a.workdir)
    return report(res, _print, a.json_path)


def meshes_x_faces(parser, option: str, text: str) -> tuple[int, int]:
    """``"20x100000"`` -> ``(20, 100000)``; anything else is the parser's usage error."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(x.strip().isdigit() and int(x) > 0 for x in parts):
        parser.error(f"{option} must look like 20x100000 (MESHESxFACES), got {text!r}")
    return int(parts[0]), int(parts[1])


def report(res: dict, print_table, json_path) -> int:
    """Print a benchmark's figures and write them as JSON when asked; the exit code."""
    print_table(res)
    if json_path:
        Path(json_path).write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
