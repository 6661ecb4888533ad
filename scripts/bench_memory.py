#!/usr/bin/env python
"""Peak memory per face of a whole ``meshtool bake`` (issue 7), measured, not estimated.

Writes a binary PLY grid of about FACES triangles (curved, so flags vary), bakes it with
``python -m meshtool bake --jobs 1`` in a child process, and reports the child's peak RSS
(``ru_maxrss``) minus the peak RSS of the same command on a 2-face mesh (interpreter and
libraries), per face. The figure is what ``meshtool.resources.BYTES_PER_FACE`` must cover.

    python scripts/bench_memory.py --faces 1000000 5000000 20000000 [--normals file]
    python scripts/bench_memory.py --faces 20000000 --json bench_memory.json

Nothing is asserted (a benchmark, not a test); figures go into docs/robustness.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def write_grid_ply(path: Path, n_faces: int, with_normals: bool) -> tuple[int, int]:
    """A curved n x n grid with about n_faces triangles, binary little-endian PLY."""
    n = max(2, int(round((n_faces / 2) ** 0.5)) + 1)
    t = np.linspace(-1.0, 1.0, n, dtype=np.float64)
    nv, nf = n * n, 2 * (n - 1) ** 2
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if with_normals:
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
    vert = np.empty(nv, dtype=fields)
    for r in range(n):                       # row by row: bounded temporary memory
        x, y = t, np.full(n, t[r])
        s = slice(r * n, (r + 1) * n)
        vert["x"][s], vert["y"][s] = x, y
        vert["z"][s] = 0.3 * (x * x + y * y) + 0.01 * np.sin(40 * x) * np.cos(37 * y)
        if with_normals:
            g = np.stack([-0.6 * x, -0.6 * y, np.ones(n)], 1)
            g /= np.linalg.norm(g, axis=1, keepdims=True)
            vert["nx"][s], vert["ny"][s], vert["nz"][s] = g.T
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {nv}"]
    header += [f"property float {name}" for name, _ in fields]
    header += [f"element face {nf}", "property list uchar int vertex_indices", "end_header", ""]
    face = np.empty(2 * (n - 1), dtype=[("k", "u1"), ("i", "<i4", (3,))])
    face["k"] = 3
    with open(path, "wb") as fh:
        fh.write("\n".join(header).encode())
        fh.write(vert.tobytes())
        del vert
        i = np.arange(n - 1)
        for r in range(n - 1):
            a = r * n + i
            face["i"][0::2] = np.stack([a, a + 1, a + n + 1], 1)
            face["i"][1::2] = np.stack([a, a + n + 1, a + n], 1)
            fh.write(face.tobytes())
    return nf, nv


def peak_rss_of(cmd) -> tuple[int, float, int]:
    """(peak RSS in bytes, wall seconds, exit code) of a child command, measured alone."""
    code = ("import resource, subprocess, sys, time, json\n"
            "t = time.perf_counter()\n"
            "rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode\n"
            "dt = time.perf_counter() - t\n"
            "print(json.dumps([resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, dt, rc]))\n")
    out = subprocess.run([sys.executable, "-c", code, *cmd], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).resolve().parent.parent).stdout
    kb, dt, rc = json.loads(out.strip().splitlines()[-1])
    return int(kb) * 1024, float(dt), int(rc)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--faces", type=int, nargs="+", default=[1_000_000, 5_000_000])
    ap.add_argument("--normals", choices=["computed", "file"], default="computed",
                    help="computed: the file has no normals (angle-weighted, the default path)")
    ap.add_argument("--workdir", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    work = Path(args.workdir or tempfile.mkdtemp(prefix="meshtool-bench-memory-"))
    work.mkdir(parents=True, exist_ok=True)
    bake = [sys.executable, "-m", "meshtool", "bake", "--jobs", "1", "--quiet", "--overwrite"]
    rows = []
    tiny = work / "tiny.ply"
    write_grid_ply(tiny, 2, args.normals == "file")
    base, _, rc = peak_rss_of(bake + [str(tiny), "-o", str(work / "out_tiny")])
    print(f"baseline (2 faces): peak RSS {base / 2**20:.0f} MiB (exit {rc})")
    for nf_target in args.faces:
        path = work / f"grid_{nf_target}.ply"
        t = time.perf_counter()
        nf, nv = write_grid_ply(path, nf_target, args.normals == "file")
        gen = time.perf_counter() - t
        peak, wall, rc = peak_rss_of(bake + [str(path), "-o", str(work / f"out_{nf_target}")])
        per_face = (peak - base) / nf
        row = {"faces": nf, "vertices": nv, "normals": args.normals, "exit_code": rc,
               "peak_rss_bytes": peak, "baseline_rss_bytes": base,
               "bytes_per_face": round(per_face, 1),
               "bytes_per_face_incl_baseline": round(peak / nf, 1),
               "bake_seconds": round(wall, 2), "input_bytes": path.stat().st_size,
               "generate_seconds": round(gen, 2)}
        rows.append(row)
        print(f"{nf:>11,} faces {nv:>11,} vertices: peak RSS {peak / 2**30:.2f} GiB, "
              f"{per_face:.0f} B/face above baseline, bake {wall:.1f} s (exit {rc})")
        path.unlink()
        for p in (work / f"out_{nf_target}").glob("*.ply"):
            p.unlink()
    doc = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                       "platform": platform.platform()}, "results": rows}
    if args.json:
        args.json.write_text(json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
