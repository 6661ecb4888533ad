"""Throughput of the fused criteria pass against memory ceilings, and against MeshLab.

In one run, for float32 and float64 normals of a 1M-face and a 5M-face mesh (a bumpy UV
sphere, angle-weighted vertex normals from :mod:`meshtool.kernels.normals`), time what
:func:`meshtool.face_criteria` and the bake run, each against the *ceiling* of its input
layout: a compiled kernel that only reads the nine numbers of every face the same way and
writes their sum, i.e. the fastest any per-face criterion can be on this machine:

- ``ceiling``: reads (F, 3, 3) corner normals; ``gather_ceiling``: reads (V, 3) vertex normals
  through (F, 3) faces;
- ``all_five``, ``all_five_gather``: the five criteria of the paper (eta, eta_naive,
  eta_linear, eta_quadratic, bound) in one pass from corner normals / through the faces;
- ``eta_bound``, ``eta_bound_gather``: eta and the bound only (the bake's pass);
- ``bake_pass`` (float32 rows): the bake's own call, float32 vertex normals through the faces
  evaluated in float64.

Repeats are paired and interleaved (every repeat runs every kernel once, in a rotating order),
outputs are allocated by the calls as in use, and each is called once before timing
(compilation or cache load, first-touch page faults). Reported: median faces/s with the
spread (min..max over repeats) and the median over repeats of ceiling time / kernel time ("%
of ceiling", against the ceiling of the same layout).

**MeshLab** (``--meshlab-faces``, default 1.3M; 0 skips): the same mesh with the same float32
vertex normals, loaded by pymeshlab from a PLY (its ``Mesh`` constructor recomputes normals),
and eq. (1) as MeshLab's per-face expression filter ``compute_scalar_by_function_per_face``
with the face's vertex normals ``nx0 .. nz2``, against the whole fused set, same process,
interleaved. MeshLab's values are checked against ``eta_naive`` of the same numbers.

Accuracy figures a smoke test can check: compiled == numpy reference on a sample (ulps), and
float32 against float64.

Usage: ``meshtool bench kernels [--sizes 1000000,5000000] [--repeats 7] [--json PATH]``
(or ``python scripts/bench_kernels.py ...``).
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from .bake import report

__all__ = ["main", "run", "bumpy_sphere", "corner_normals_for", "KERNELS", "meshlab_eq1"]

FIVE = ("eta", "eta_naive", "eta_linear", "eta_quadratic", "bound")

#: Timed rows: name -> (layout, what the call computes, compute dtype or None = the input's).
KERNELS = {
    "ceiling": ("corner", "ceiling", None),
    "gather_ceiling": ("vertex", "ceiling", None),
    "all_five": ("corner", FIVE, None),
    "all_five_gather": ("vertex", FIVE, None),
    "eta_bound": ("corner", ("eta", "bound"), None),
    "eta_bound_gather": ("vertex", ("eta", "bound"), None),
    "bake_pass": ("vertex", ("eta", "bound"), "float64"),
}
_CEILING_OF = {"corner": "ceiling", "vertex": "gather_ceiling"}


def bumpy_sphere(n_faces: int, *, seed: int = 0):
    """A closed-ish bumpy UV sphere with about ``n_faces`` triangles (poles left open).

    Returns
    -------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    """
    nv = max(4, int(round(np.sqrt(n_faces / 4))))       # rings; 2 nv segments per ring
    nu = max(8, int(round(n_faces / (2 * (nv - 1)))))
    theta = np.linspace(0.02, np.pi - 0.02, nv)
    phi = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    rng = np.random.default_rng(seed)
    r = 1 + 0.03 * np.sin(6 * th) * np.cos(5 * ph) + 2e-4 * rng.normal(size=th.shape)
    v = np.stack([r * np.sin(th) * np.cos(ph), r * np.sin(th) * np.sin(ph), r * np.cos(th)],
                 axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nv - 1), np.arange(nu), indexing="ij")
    a = i * nu + j
    b = i * nu + (j + 1) % nu
    c = a + nu
    d = b + nu
    f = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3),
                        np.stack([b, c, d], -1).reshape(-1, 3)])
    return v, f.astype(np.int64)


def vertex_normals_for(n_faces: int, *, seed: int = 0):
    """(vertices, faces, (V, 3) float64 angle-weighted vertex normals) of :func:`bumpy_sphere`."""
    from ..kernels import normals as kn
    v, f = bumpy_sphere(n_faces, seed=seed)
    return v, f, kn.vertex_normals(v, f, "angle")


def corner_normals_for(n_faces: int, *, seed: int = 0) -> np.ndarray:
    """(F, 3, 3) float64 angle-weighted corner normals of :func:`bumpy_sphere`."""
    from ..kernels import normals as kn
    _, f, vn = vertex_normals_for(n_faces, seed=seed)
    return np.ascontiguousarray(kn.corner_normals_from_vertices(vn, f))


def _call(name, cn, vn, faces):
    from ..kernels import criteria_fast as fast
    layout, what, dtype = KERNELS[name]
    src = {"corner_normals": cn} if layout == "corner" else {"vertex_normals": vn, "faces": faces}
    if what == "ceiling":
        return fast.face_read_ceiling(**src)
    return fast.fused(**src, want=what, dtype=dtype, check_faces=False)


def _accuracy(cn64, sample: int = 200_000) -> dict:
    """Compiled vs reference (max ulps) and float32 vs float64 (max relative error)."""
    from ..kernels import criteria as ref
    from ..kernels import criteria_fast as fast
    x = cn64[:sample]
    out = {}
    for name in FIVE:
        for dt in (np.float32, np.float64):
            xd = x.astype(dt)
            a, b = getattr(ref, "face_" + name)(xd), fast.fused(xd, want=FIVE)[name]
            fin = np.isfinite(a)
            ulps = 0 if not fin.any() else int(np.max(
                np.abs(a[fin] - b[fin]) / np.spacing(np.abs(a[fin]).astype(dt))))
            out[f"face_{name}_{np.dtype(dt).name}_max_ulps_vs_reference"] = ulps
        if name == "eta_naive":          # cancels in float32 by design (PAPER.md weakness 2)
            continue
        x32 = x.astype(np.float32)
        v32 = fast.fused(x32, want=(name,))[name].astype(np.float64)
        v64 = fast.fused(x32, want=(name,), dtype=np.float64)[name]
        if name == "eta_linear":   # crosses zero by design: only absolute error means anything
            out[f"face_{name}_float32_max_abs_error"] = float(np.max(np.abs(v32 - v64), initial=0))
            continue
        big = np.abs(v64) > 1e-7
        rel = np.abs(v32[big] - v64[big]) / np.abs(v64[big])
        out[f"face_{name}_float32_max_rel_error"] = float(rel.max()) if rel.size else 0.0
    return out


def _timing(times, ceil, n):
    t = np.asarray(times)
    return {"faces_per_s": n / float(np.median(t)), "faces_per_s_min": n / float(t.max()),
            "faces_per_s_max": n / float(t.min()), "seconds_median": float(np.median(t)),
            "pct_of_ceiling": 100 * float(np.median(np.asarray(ceil) / t))}


#: ``--clock``: wall time, or the CPU time of the process (with ``--threads 1`` the kernel
#: thread's own time, which other processes on a loaded machine do not inflate)
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


def _time_interleaved(calls: dict, repeats: int, clock=time.perf_counter) -> dict:
    """name -> list of seconds; every repeat runs every call once, in a rotating order."""
    names = list(calls)
    for name in names:                         # compile / load the cache, touch pages
        calls[name]()
    times = {name: [] for name in names}
    for r in range(repeats):
        for name in names[r % len(names):] + names[:r % len(names)]:
            t = clock()
            calls[name]()
            times[name].append(clock() - t)
    return times


def meshlab_eq1() -> str:
    """Eq. (1) as printed, in MeshLab's per-face expression language (muparser), from the
    face's vertex normals ``nxK, nyK, nzK``."""
    def edge(i, j):
        return f"(1-sqrt((1+(nx{i}*nx{j}+ny{i}*ny{j}+nz{i}*nz{j}))/2))"
    return "+".join(edge(i, j) for i, j in ((0, 1), (0, 2), (1, 2)))


def _write_normals_ply(path, v, f, vn32) -> None:
    from plyfile import PlyData, PlyElement
    vert = np.empty(len(v), dtype=[(c, "<f4") for c in ("x", "y", "z", "nx", "ny", "nz")])
    for k, c in enumerate("xyz"):
        vert[c] = v[:, k]
        vert["n" + c] = vn32[:, k]
    face = np.empty(len(f), dtype=[("vertex_indices", "<i4", (3,))])
    face["vertex_indices"] = f
    PlyData([PlyElement.describe(vert, "vertex"), PlyElement.describe(face, "face")]).write(path)


def bench_meshlab(n_faces: int, repeats: int, *, seed: int = 0, clock=time.perf_counter,
                  log=print) -> dict:
    """MeshLab's per-face expression filter for eq. (1) against the fused five criteria
    (evaluated in float32, and in float64), same mesh, same float32 normals, one process,
    interleaved."""
    import pymeshlab

    from ..kernels import criteria_fast as fast
    v, f, vn = vertex_normals_for(n_faces, seed=seed)
    vn32 = vn.astype(np.float32)
    ms = pymeshlab.MeshSet()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sphere.ply"
        _write_normals_ply(path, v, f, vn32)
        ms.load_new_mesh(str(path))
    got = ms.current_mesh().vertex_normal_matrix()
    same_normals = bool(np.array_equal(got, vn32.astype(np.float64)))
    expr = meshlab_eq1()
    calls = {
        "meshlab_eq1": lambda: ms.compute_scalar_by_function_per_face(q=expr),
        "all_five_gather": lambda: _call("all_five_gather", None, vn32, f),
        "all_five_gather_float64": lambda: fast.fused(vertex_normals=vn32, faces=f, want=FIVE,
                                                      dtype=np.float64, check_faces=False),
    }
    times = _time_interleaved(calls, repeats, clock)
    ml = ms.current_mesh().face_scalar_array()
    ours = calls["all_five_gather_float64"]()["eta_naive"]
    ml_s = float(np.median(times["meshlab_eq1"]))
    res = {"faces": len(f), "same_normals": same_normals, "expression": expr,
           "meshlab_vs_eta_naive_max_abs_diff": float(np.max(np.abs(ml - ours))),
           "seconds_median": {k: float(np.median(t)) for k, t in times.items()},
           "speedup_vs_meshlab": {k: ml_s / float(np.median(t)) for k, t in times.items()
                                  if k != "meshlab_eq1"}}
    log(f"meshlab: {len(f):,} faces, eq. (1) in {ml_s:.3f} s; the five criteria "
        f"{res['speedup_vs_meshlab']['all_five_gather']:.1f}x faster (float32), "
        f"{res['speedup_vs_meshlab']['all_five_gather_float64']:.1f}x (float64)")
    return res


def run(sizes=(1_000_000, 5_000_000), *, repeats: int = 7, dtypes=("float32", "float64"),
        reference: bool = True, meshlab_faces: int = 1_300_000, seed: int = 0,
        clock: str = "wall", log=print) -> dict:
    """Run the benchmark; returns the results record (also what ``--json`` writes).

    Parameters
    ----------
    sizes : sequence of int
        Approximate face counts.
    repeats : int
        Paired, interleaved repeats per (size, dtype).
    reference : bool
        Also time the numpy reference (eta and bound) once per size and dtype.
    meshlab_faces : int
        Faces of the MeshLab comparison (0: skipped).
    clock : {"wall", "cpu"}
        What is timed (:data:`CLOCKS`).

    Returns
    -------
    dict
        ``{"machine", "config", "results": [{"faces", "dtype", "kernels": {name: {"faces_per_s",
        "faces_per_s_min", "faces_per_s_max", "seconds_median", "pct_of_ceiling"}}}],
        "accuracy": {faces: {...}}, "meshlab": {...} or None}``.
    """
    import numba

    from ..kernels import criteria as ref
    from ..kernels import jit

    tick = CLOCKS[clock]
    record = {
        "benchmark": "kernels",
        "machine": {"python": platform.python_version(), "numpy": np.__version__,
                    "numba": numba.__version__, "cpu": platform.processor() or platform.machine(),
                    "threads": jit.get_num_threads()},
        "config": {"sizes": list(sizes), "repeats": repeats, "dtypes": list(dtypes),
                   "mesh": "bumpy UV sphere, angle-weighted vertex normals",
                   "meshlab_faces": meshlab_faces, "clock": clock},
        "results": [], "accuracy": {}, "meshlab": None,
    }
    for size in sizes:
        t0 = time.perf_counter()
        _, faces, vn64 = vertex_normals_for(size, seed=seed)
        cn64 = np.ascontiguousarray(vn64[faces])
        log(f"mesh: {len(faces):,} faces ({time.perf_counter() - t0:.1f} s to build)")
        record["accuracy"][str(len(faces))] = _accuracy(cn64)
        for dt in dtypes:
            cn, vn = cn64.astype(dt), vn64.astype(dt)
            # bake_pass: float32 stored normals (the bake's input) evaluated in float64
            names = [k for k, (_, _, cdt) in KERNELS.items() if cdt is None or dt == "float32"]
            calls = {name: (lambda name=name: _call(name, cn, vn, faces)) for name in names}
            times = _time_interleaved(calls, repeats, tick)
            res = {"faces": len(faces), "dtype": dt, "kernels": {}}
            for name in names:
                ceil = times[_CEILING_OF[KERNELS[name][0]]]
                res["kernels"][name] = _timing(times[name], ceil, len(faces))
            if reference:
                for name, fn in (("numpy_eta", ref.face_eta), ("numpy_bound", ref.face_bound)):
                    t = tick()
                    fn(cn)
                    res["kernels"][name] = _timing([tick() - t], times["ceiling"], len(faces))
            record["results"].append(res)
            del cn, vn
    if meshlab_faces:
        try:
            record["meshlab"] = bench_meshlab(meshlab_faces, repeats, seed=seed, clock=tick,
                                              log=log)
        except ImportError as exc:          # pymeshlab is a dependency; say so if it is missing
            record["meshlab"] = {"error": f"pymeshlab not available: {exc}"}
    return record


def format_table(record: dict) -> str:
    """Markdown table of a :func:`run` record."""
    lines = ["| faces | dtype | kernel | Mfaces/s (median) | spread (min..max) | % of ceiling |",
             "|---:|---|---|---:|---|---:|"]
    for res in record["results"]:
        for name, k in res["kernels"].items():
            lines.append(f"| {res['faces']:,} | {res['dtype']} | {name} | "
                         f"{k['faces_per_s'] / 1e6:.1f} | {k['faces_per_s_min'] / 1e6:.1f}.."
                         f"{k['faces_per_s_max'] / 1e6:.1f} | {k['pct_of_ceiling']:.0f} % |")
    ml = record.get("meshlab")
    if ml and "error" not in ml:
        lines += ["", "| MeshLab comparison | faces | seconds (median) | faster than MeshLab |",
                  "|---|---:|---:|---:|"]
        for name, s in ml["seconds_median"].items():
            x = ml["speedup_vs_meshlab"].get(name)
            lines.append(f"| {name} | {ml['faces']:,} | {s:.4f} | "
                         f"{'1.0x' if x is None else f'{x:.1f}x'} |")
        lines.append(f"\nMeshLab eq. (1) vs eta_naive of the same float32 normals (float64): "
                     f"max |difference| {ml['meshlab_vs_eta_naive_max_abs_diff']:.2e}; "
                     f"normals identical after pymeshlab's load: {ml['same_normals']}")
    elif ml:
        lines.append(f"\nMeshLab comparison skipped: {ml['error']}")
    acc = record["accuracy"]
    worst = max((v for a in acc.values() for k, v in a.items() if k.endswith("rel_error")),
                default=0.0)
    ulps = max((v for a in acc.values() for k, v in a.items() if k.endswith("ulps_vs_reference")),
               default=0)
    lines.append(f"\naccuracy: compiled vs numpy reference <= {ulps} ulp; float32 vs float64 "
                 f"max relative error {worst:.2e} (values > 1e-7)")
    lines.append(f"threads: {record['machine']['threads']}, clock: "
                 f"{record['config'].get('clock', 'wall')}")
    return "\n".join(lines)


def main(argv=None) -> int:
    """``meshtool bench kernels``: print the table, optionally write JSON. Returns 0."""
    ap = argparse.ArgumentParser(prog="meshtool bench kernels",
                                 description="Criteria kernels: faces/s against a read-only "
                                             "ceiling, and against MeshLab's expression filter.")
    ap.add_argument("--sizes", default="1000000,5000000",
                    help="comma-separated approximate face counts (default: 1000000,5000000)")
    ap.add_argument("--repeats", type=int, default=7, help="paired repeats (default: 7)")
    ap.add_argument("--dtypes", default="float32,float64", help="default: float32,float64")
    ap.add_argument("--no-reference", action="store_true", help="skip the numpy reference timings")
    ap.add_argument("--meshlab-faces", type=int, default=1_300_000,
                    help="faces of the MeshLab comparison (default 1300000; 0 skips it)")
    ap.add_argument("--threads", type=int, default=None, help="kernel threads (default: all)")
    ap.add_argument("--clock", choices=list(CLOCKS), default="wall",
                    help="wall time, or the process's CPU time (use with --threads 1 on a "
                         "loaded machine); default wall")
    ap.add_argument("--json", dest="json_path", default=None, help="write the results record here")
    args = ap.parse_args(argv)
    try:
        sizes = [int(float(s)) for s in args.sizes.split(",") if s.strip()]
        dtypes = [d.strip() for d in args.dtypes.split(",") if d.strip()]
    except ValueError:
        ap.error(f"--sizes must be comma-separated integers, got {args.sizes!r}")
    if not sizes or min(sizes) < 8 or args.repeats < 1 or set(dtypes) - {"float32", "float64"}:
        ap.error("--sizes must be >= 8, --repeats >= 1, --dtypes float32 and/or float64")
    if args.meshlab_faces and args.meshlab_faces < 8:
        ap.error("--meshlab-faces must be 0 or >= 8")
    if args.threads:
        from ..kernels import jit
        jit.set_num_threads(args.threads)
    record = run(sizes, repeats=args.repeats, dtypes=dtypes, reference=not args.no_reference,
                 meshlab_faces=args.meshlab_faces, clock=args.clock)
    return report(record, lambda r: print(format_table(r)), args.json_path)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
