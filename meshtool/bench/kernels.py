"""Throughput of the per-face criteria kernels against a memory ceiling.

In one run, for float32 and float64 corner normals of a 1M-face and a 5M-face mesh (a bumpy
UV sphere, normals computed with angle weighting by :mod:`meshtool.kernels.normals`), time
every compiled criterion kernel and the *ceiling*: a compiled kernel of the same shape that
only reads the nine numbers of every face and writes their sum, i.e. the fastest any
per-face criterion can be on this machine. Repeats are paired and interleaved (every repeat
runs every kernel once, in a rotating order), outputs are preallocated, and each kernel is
called once before timing (compilation, first-touch page faults). Reported: median faces/s
with the spread (min..max over repeats) and the median over repeats of ceiling time /
kernel time ("% of ceiling"). It also records accuracy figures a smoke test can check:
compiled == numpy reference on a sample, and float32 against float64.

Usage: ``meshtool bench kernels [--sizes 1000000,5000000] [--repeats 7] [--json PATH]``
(or ``python scripts/bench_kernels.py ...``).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

__all__ = ["main", "run", "bumpy_sphere", "corner_normals_for", "KERNELS"]

#: Timed kernels: name -> (criteria_fast kernel attribute, number of outputs).
KERNELS = {
    "ceiling": "_ceiling_kernel",
    "eta": "_eta_kernel",
    "bound": "_bound_kernel",
    "eta_quadratic": "_quadratic_kernel",
    "eta_linear": "_linear_kernel",
    "eta_naive": "_naive_kernel",
    "all_five": "_all_kernel",
}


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


def corner_normals_for(n_faces: int, *, seed: int = 0) -> np.ndarray:
    """(F, 3, 3) float64 angle-weighted corner normals of :func:`bumpy_sphere`."""
    from ..kernels import normals as kn
    v, f = bumpy_sphere(n_faces, seed=seed)
    return np.ascontiguousarray(kn.corner_normals_from_vertices(kn.vertex_normals(v, f, "angle"), f))


def _call(fast, name, cn, outs, k):
    kern = getattr(fast, KERNELS[name])
    if name == "ceiling":
        kern(cn, outs[0])
    elif name == "all_five":
        kern(cn, *outs, k)
    else:
        kern(cn, outs[0], k)


def _accuracy(cn64, sample: int = 200_000) -> dict:
    """Compiled vs reference (max ulps) and float32 vs float64 (max relative error)."""
    from ..kernels import criteria as ref
    from ..kernels import criteria_fast as fast
    x = cn64[:sample]
    out = {}
    for name in ("face_eta", "face_bound", "face_eta_quadratic", "face_eta_linear"):
        for dt in (np.float32, np.float64):
            xd = x.astype(dt)
            a, b = getattr(ref, name)(xd), getattr(fast, name)(xd)
            fin = np.isfinite(a)
            ulps = 0 if not fin.any() else int(np.max(
                np.abs(a[fin] - b[fin]) / np.spacing(np.abs(a[fin]).astype(dt))))
            out[f"{name}_{np.dtype(dt).name}_max_ulps_vs_reference"] = ulps
        x32 = x.astype(np.float32)
        v32 = getattr(fast, name)(x32).astype(np.float64)
        v64 = getattr(fast, name)(x32.astype(np.float64))
        if name == "face_eta_linear":   # crosses zero by design: only absolute error means anything
            out[f"{name}_float32_max_abs_error"] = float(np.max(np.abs(v32 - v64), initial=0))
            continue
        big = np.abs(v64) > 1e-7
        rel = np.abs(v32[big] - v64[big]) / np.abs(v64[big])
        out[f"{name}_float32_max_rel_error"] = float(rel.max()) if rel.size else 0.0
    return out


def run(sizes=(1_000_000, 5_000_000), *, repeats: int = 7, dtypes=("float32", "float64"),
        reference: bool = True, seed: int = 0, log=print) -> dict:
    """Run the benchmark; returns the results record (also what ``--json`` writes).

    Parameters
    ----------
    sizes : sequence of int
        Approximate face counts.
    repeats : int
        Paired, interleaved repeats per (size, dtype).
    reference : bool
        Also time the numpy reference (eta and bound) once per size and dtype.

    Returns
    -------
    dict
        ``{"machine", "config", "results": [{"faces", "dtype", "kernels": {name: {"faces_per_s",
        "faces_per_s_min", "faces_per_s_max", "seconds_median", "pct_of_ceiling"}}}],
        "accuracy": {faces: {...}}}``.
    """
    import numba

    from ..kernels import criteria as ref
    from ..kernels import criteria_fast as fast

    record = {
        "benchmark": "kernels",
        "machine": {"python": platform.python_version(), "numpy": np.__version__,
                    "numba": numba.__version__, "cpu": platform.processor() or platform.machine(),
                    "threads": numba.get_num_threads(),
                    "threading_layer": str(numba.config.THREADING_LAYER)},
        "config": {"sizes": list(sizes), "repeats": repeats, "dtypes": list(dtypes),
                   "mesh": "bumpy UV sphere, angle-weighted vertex normals (libigl)"},
        "results": [], "accuracy": {},
    }
    names = list(KERNELS)
    for size in sizes:
        t0 = time.perf_counter()
        cn64 = corner_normals_for(size, seed=seed)
        log(f"mesh: {len(cn64):,} faces ({time.perf_counter() - t0:.1f} s to build)")
        record["accuracy"][str(len(cn64))] = _accuracy(cn64)
        for dt in dtypes:
            cn, _, k = fast._prepare(cn64.astype(dt))
            outs = tuple(np.empty(len(cn), dtype=cn.dtype) for _ in range(5))
            for name in names:                         # compile / load cache, touch pages
                _call(fast, name, cn, outs, k)
            times = {name: [] for name in names}
            for r in range(repeats):
                order = names[r % len(names):] + names[:r % len(names)]
                for name in order:
                    t = time.perf_counter()
                    _call(fast, name, cn, outs, k)
                    times[name].append(time.perf_counter() - t)
            ceil = np.asarray(times["ceiling"])
            res = {"faces": len(cn), "dtype": dt, "kernels": {}}
            for name in names:
                t = np.asarray(times[name])
                res["kernels"][name] = {
                    "faces_per_s": len(cn) / float(np.median(t)),
                    "faces_per_s_min": len(cn) / float(t.max()),
                    "faces_per_s_max": len(cn) / float(t.min()),
                    "seconds_median": float(np.median(t)),
                    "pct_of_ceiling": 100 * float(np.median(ceil / t)),
                }
            if reference:
                for name, fn in (("numpy_eta", ref.face_eta), ("numpy_bound", ref.face_bound)):
                    t = time.perf_counter()
                    fn(cn)
                    dtm = time.perf_counter() - t
                    res["kernels"][name] = {
                        "faces_per_s": len(cn) / dtm, "faces_per_s_min": len(cn) / dtm,
                        "faces_per_s_max": len(cn) / dtm, "seconds_median": dtm,
                        "pct_of_ceiling": 100 * float(np.median(ceil)) / dtm}
            record["results"].append(res)
            del cn, outs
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
    return "\n".join(lines)


def main(argv=None) -> int:
    """``meshtool bench kernels``: print the table, optionally write JSON. Returns 0."""
    ap = argparse.ArgumentParser(prog="meshtool bench kernels",
                                 description="Criteria kernels: faces/s against a read-only ceiling.")
    ap.add_argument("--sizes", default="1000000,5000000",
                    help="comma-separated approximate face counts (default: 1000000,5000000)")
    ap.add_argument("--repeats", type=int, default=7, help="paired repeats (default: 7)")
    ap.add_argument("--dtypes", default="float32,float64", help="default: float32,float64")
    ap.add_argument("--no-reference", action="store_true", help="skip the numpy reference timings")
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    ap.add_argument("--json", dest="json_path", default=None, help="write the results record here")
    args = ap.parse_args(argv)
    try:
        sizes = [int(float(s)) for s in args.sizes.split(",") if s.strip()]
        dtypes = [d.strip() for d in args.dtypes.split(",") if d.strip()]
    except ValueError:
        ap.error(f"--sizes must be comma-separated integers, got {args.sizes!r}")
    if not sizes or min(sizes) < 8 or args.repeats < 1 or set(dtypes) - {"float32", "float64"}:
        ap.error("--sizes must be >= 8, --repeats >= 1, --dtypes float32 and/or float64")
    if args.threads:
        import numba
        numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
    record = run(sizes, repeats=args.repeats, dtypes=dtypes, reference=not args.no_reference)
    print(format_table(record))
    acc = record["accuracy"]
    worst = max((v for a in acc.values() for k, v in a.items() if k.endswith("rel_error")),
                default=0.0)
    ulps = max((v for a in acc.values() for k, v in a.items() if k.endswith("ulps_vs_reference")),
               default=0)
    print(f"\naccuracy: compiled vs numpy reference <= {ulps} ulp; float32 vs float64 "
          f"max relative error {worst:.2e} (values > 1e-7)")
    print(f"threads: {record['machine']['threads']} ({record['machine']['threading_layer']})")
    if args.json_path:
        with open(args.json_path, "w") as fh:
            json.dump(record, fh, indent=1)
            fh.write("\n")
        print(f"wrote {args.json_path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
