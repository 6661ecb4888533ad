"""LOD chain and report of a large mesh, timed per stage (``meshtool bench report``).

Generates a smooth closed surface with about ``--faces`` triangles (a bumpy torus on a regular
grid: ``2 * nu * nv`` faces), writes it as binary PLY, then runs :func:`meshtool.write_report`
on it with a chain of ``--levels`` levels (the original and simplified levels at 1/2, 1/4, ...;
no refined level) and prints where the time goes. Writes ``bench_report.json`` (the timings)
and the report itself (``index.html``, ``report.json``) into ``--out``.

    python scripts/bench_report.py --faces 1000000 --out /tmp/bench_report

With ``--library DIR``, instead: the report of the ``--largest N`` meshes of a folder (by
their bytes, a .gltf with its buffers), ``meshtool report ... --jobs J`` as whole processes
for each J of ``--jobs`` (default 1,2), interleaved, ``--repeats`` times; prints the medians
and each one's ratio to the first.

    python scripts/bench_report.py --library ../shared/data/meshes --largest 16 --jobs 1,2
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import tempfile
import time

import numpy as np

__all__ = ["main", "bumpy_torus"]


def bumpy_torus(n_faces: int = 1_000_000, *, major: float = 1.0, minor: float = 0.35):
    """A closed bumpy torus with ``2 * nu * nv`` faces close to ``n_faces`` (nu = 2 nv).

    Returns
    -------
    vertices : (nu * nv, 3) float64, faces : (2 nu nv, 3) int64
    """
    nv = max(3, int(round(np.sqrt(n_faces / 4))))
    nu = 2 * nv
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    v = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    r = minor * (1 + 0.15 * np.sin(5 * uu) * np.cos(3 * vv) + 0.05 * np.cos(11 * uu + 2 * vv))
    x = (major + r * np.cos(vv)) * np.cos(uu)
    y = (major + r * np.cos(vv)) * np.sin(uu)
    z = r * np.sin(vv)
    verts = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    return verts, faces.astype(np.int64)


class StageClock:
    """Wall and CPU seconds per stage, by wrapping module functions (exclusive of nested stages).

    ``with StageClock() as clock: ...`` patches the functions listed in :meth:`stages` for the
    duration of the block; ``clock.seconds`` is ``{stage: {"wall": s, "cpu": s, "calls": n}}``.
    CPU time is the process's (all threads: numba kernels run in parallel).
    """

    def __init__(self):
        self.seconds = {}
        self._stack = []
        self._saved = []

    @staticmethod
    def stages():
        from .. import lod
        from ..report import atomic, data, html, pictures, plots
        return [
            ("read + first normals (meshtool.load)", lod, "_load"),
            ("weld", lod, "_weld"),
            ("simplify (fast-simplification)", lod, "_simplify"),
            ("subdivide (pymeshlab Loop)", lod, "_subdivide"),
            ("normals per level (the normals policy)", lod, "_level_mesh"),
            ("criteria (of the stored normals)", lod, "stored_criteria"),
            ("statistics (rates, angles, histograms)", lod, "level_statistics"),
            ("flag picture (matplotlib)", pictures, "flag_picture"),
            ("renderer images (render_views)", pictures, "render_pictures"),
            ("report document", data, "report_document"),
            *[(f"plots ({name})", plots, name) for name in plots.__all__],
            ("page (HTML, base64)", html, "render_page"),
            ("JSON encoding (report.json)", atomic, "write_json_atomic"),
            ("atomic writes (both files)", atomic, "write_text_atomic"),
        ]

    def _wrap(self, stage, fn):
        def wrapper(*a, **k):
            w0, c0 = time.perf_counter(), time.process_time()
            self._stack.append([0.0, 0.0])
            try:
                return fn(*a, **k)
            finally:
                dw, dc = time.perf_counter() - w0, time.process_time() - c0
                child_w, child_c = self._stack.pop()
                rec = self.seconds.setdefault(stage, {"wall": 0.0, "cpu": 0.0, "calls": 0})
                rec["wall"] += dw - child_w
                rec["cpu"] += dc - child_c
                rec["calls"] += 1
                if self._stack:
                    self._stack[-1][0] += dw
                    self._stack[-1][1] += dc
        wrapper.__wrapped__ = fn
        return wrapper

    def __enter__(self):
        for stage, mod, name in self.stages():
            fn = getattr(mod, name)
            self._saved.append((mod, name, fn))
            setattr(mod, name, self._wrap(stage, fn))
        return self

    def __exit__(self, *exc):
        for mod, name, fn in reversed(self._saved):
            setattr(mod, name, fn)
        self._saved.clear()
        return False


def largest_meshes(folder, n: int) -> list:
    """The ``n`` largest mesh files of a folder (searched recursively), by their bytes (a
    .gltf counts its folder's .bin buffers), largest first."""
    from ..batch import expand_inputs
    sizes = []
    for f in expand_inputs([folder]).files:
        p = f.path
        size = os.path.getsize(p)
        if p.lower().endswith(".gltf"):
            size += sum(os.path.getsize(q) for q in
                        (os.path.join(os.path.dirname(p), x) for x in os.listdir(os.path.dirname(p)))
                        if q.lower().endswith(".bin"))
        sizes.append((size, p))
    return [p for _, p in sorted(sizes, key=lambda t: (-t[0], t[1]))[:n]]


def compare_jobs(files, jobs=(1, 2), repeats: int = 3, extra=()) -> dict:
    """Seconds of ``meshtool report FILES --jobs J`` (whole processes), interleaved."""
    import statistics
    import subprocess
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env = {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}
    times: dict = {j: [] for j in jobs}
    loads = []
    with tempfile.TemporaryDirectory(prefix="meshtool-bench-report-") as d:
        for _ in range(repeats):
            for j in jobs:
                cmd = [sys.executable, "-m", "meshtool", "report", *files, "-o",
                       os.path.join(d, f"j{j}"), "-q", "--jobs", str(j), *extra]
                loads.append(os.getloadavg()[0])
                t0 = time.perf_counter()
                r = subprocess.run(cmd, capture_output=True, text=True, env=env)
                times[j].append(time.perf_counter() - t0)
                if r.returncode not in (0, 1):
                    raise RuntimeError(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr[-2000:]}")
    med = {j: statistics.median(t) for j, t in times.items()}
    return {"files": list(files), "jobs": list(jobs), "repeats": repeats, "seconds": times,
            "median_s": med, "ratio_to_first": {j: med[j] / med[jobs[0]] for j in jobs},
            "load_average": [min(loads), max(loads)]}


def _main_library(args) -> int:
    files = largest_meshes(args.library, args.largest)
    jobs = tuple(int(j) for j in args.jobs.split(","))
    extra = ["--no-render"] if args.no_render else []
    res = compare_jobs(files, jobs, args.repeats, extra)
    res["machine"] = {"python": platform.python_version(), "cpus": os.cpu_count(),
                      "platform": platform.platform()}
    print(f"report of the {len(files)} largest meshes of {args.library}, {args.repeats} "
          f"interleaved runs, load average {res['load_average'][0]:.1f}-{res['load_average'][1]:.1f}")
    for j in jobs:
        runs = ", ".join(f"{t:.1f}" for t in res["seconds"][j])
        print(f"  --jobs {j}: median {res['median_s'][j]:.2f} s ({runs}); "
              f"{res['ratio_to_first'][j]:.2f}x of --jobs {jobs[0]}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="meshtool bench report", description=__doc__.split("\n")[0])
    ap.add_argument("--faces", type=int, default=1_000_000, help="faces of the generated mesh")
    ap.add_argument("--levels", type=int, default=5, help="levels of the chain (original + simplified)")
    ap.add_argument("--out", default=None, help="output folder (default: a temporary folder)")
    ap.add_argument("--no-render", action="store_true", help="leave out the renderer images")
    ap.add_argument("--library", default=None,
                    help="a folder of meshes: compare --jobs on its --largest meshes instead")
    ap.add_argument("--largest", type=int, default=16, help="with --library: how many meshes")
    ap.add_argument("--jobs", default="1,2", help="with --library: the --jobs values to compare")
    ap.add_argument("--repeats", type=int, default=3, help="with --library: interleaved runs")
    ap.add_argument("--json", default=None, help="with --library: write the figures here")
    args = ap.parse_args(argv)
    if args.library:
        return _main_library(args)

    from ..report import write_report

    out = args.out or tempfile.mkdtemp(prefix="meshtool-bench-report-")
    os.makedirs(out, exist_ok=True)
    t0 = time.perf_counter()
    v, f = bumpy_torus(args.faces)
    mesh_path = os.path.join(out, f"torus_{len(f)}.ply")
    from .bake import write_positions_ply
    write_positions_ply(mesh_path, v, f)
    t_gen = time.perf_counter() - t0

    ratios = tuple(0.5 ** k for k in range(1, args.levels))
    load_before = os.getloadavg()
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    with StageClock() as clock:
        res = write_report([mesh_path], out, ratios=ratios, refine=(),
                           render=not args.no_render)
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    load_after = os.getloadavg()
    doc = res.document
    if res.failures:
        print("FAILED:", res.failures, file=sys.stderr)
        return 1
    (m,) = doc["meshes"]
    stages = dict(res.seconds)
    result = {
        "faces": int(len(f)), "vertices": int(len(v)), "levels": len(m["levels"]),
        "level_faces": [lv["faces"] for lv in m["levels"]],
        "generate_and_write_ply_s": t_gen, "report_wall_s": wall, "report_cpu_s": cpu,
        "load_average_before_after": [load_before[0], load_after[0]],
        "stages": clock.seconds, "report_stages_wall_s": stages,
        "per_level_s": {lv["name"]: lv["seconds"] for lv in m["levels"]},
        "skip_rate_eta": {lv["name"]: next(r["skip_rate"] for r in lv["rates"]
                                           if r["criterion"] == "eta" and
                                           r["threshold"] == doc["parameters"]["reference_threshold"])
                          for lv in m["levels"]},
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "platform": platform.platform()},
        "html_bytes": os.path.getsize(res.html_path),
    }
    with open(os.path.join(out, "bench_report.json"), "w") as fh:
        json.dump(result, fh, indent=1)
    print(f"mesh: {len(f):,} faces, {len(v):,} vertices; chain: "
          + ", ".join(f"{lv['name']} {lv['faces']:,}" for lv in m["levels"]))
    print(f"report wall time: {wall:.2f} s, CPU time (user + sys, all threads): {cpu:.2f} s "
          f"(generating the PLY: {t_gen:.2f} s, not counted); load average "
          f"{load_before[0]:.2f} before, {load_after[0]:.2f} after")
    print(f"  {'stage':<44} {'wall s':>8} {'CPU s':>8} {'calls':>6}")
    tw = tc = 0.0
    for k, rec in clock.seconds.items():
        tw += rec["wall"]
        tc += rec["cpu"]
        print(f"  {k:<44} {rec['wall']:8.2f} {rec['cpu']:8.2f} {rec['calls']:6d}")
    print(f"  {'other (imports, glue)':<44} {wall - tw:8.2f} {cpu - tc:8.2f}")
    print(f"  {'total':<44} {wall:8.2f} {cpu:8.2f}")
    print(f"wrote {res.html_path} ({result['html_bytes']:,} bytes), {out}/bench_report.json")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
