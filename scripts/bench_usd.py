#!/usr/bin/env python
"""OpenUSD writer benchmark: seconds and file size of .usd (crate), .usdc and .usda.

A bumpy UV sphere of about ``--faces`` triangles (meshtool.bench.kernels.bumpy_sphere,
angle-weighted normals) or the mesh files given with ``--input`` is baked once; then, best of
``--repeats`` runs each: ``stage_input_from_bake`` (convert), ``write_usd`` per encoding,
``read_usd`` of the crate file, and ``meshtool.save`` as binary PLY for scale. Prints a table
and writes ``--json``.

Usage: python scripts/bench_usd.py [--faces 1000000] [--input FILE ...] [--repeats 3]
       [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

import meshtool  # noqa: E402
from meshtool.io.usd_read import read_usd  # noqa: E402
from meshtool.io.usd_write import write_usd  # noqa: E402
from meshtool.usd_export import stage_input_from_bake  # noqa: E402


def _best(fn, repeats):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def sphere_mesh(n_faces: int):
    from meshtool.bench.kernels import bumpy_sphere
    from meshtool.kernels import normals as kn
    from meshtool.mesh import Mesh
    v, f = bumpy_sphere(n_faces)
    vn = kn.vertex_normals(v, f, "angle")
    return Mesh(vertices=v, faces=f, corner_normals=None, vertex_normals=vn,
                normals_source="angle", path=None)


def run(mesh, label, repeats, folder: Path) -> dict:
    result = meshtool.bake(mesh)
    si = stage_input_from_bake(mesh, result)
    row = {"mesh": label, "faces": mesh.n_faces, "vertices": mesh.n_vertices,
           "usd_meshes": len(list(si.meshes())),
           "convert_s": _best(lambda: stage_input_from_bake(mesh, result), repeats)}
    for ext in ("usd", "usdc", "usda"):
        path = folder / f"out.{ext}"
        row[f"write_{ext}_s"] = _best(lambda: write_usd(path, si), repeats)
        row[f"size_{ext}_mb"] = path.stat().st_size / 1e6
    row["read_usd_s"] = _best(lambda: read_usd(folder / "out.usd"), repeats)
    ply = folder / "out.ply"
    row["write_ply_s"] = _best(lambda: meshtool.save(mesh, result, ply, source=None), repeats)
    row["size_ply_mb"] = ply.stat().st_size / 1e6
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--faces", type=int, default=1_000_000)
    ap.add_argument("--input", nargs="*", default=[], help="mesh files instead of the sphere")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        if args.input:
            for p in args.input:
                rows.append(run(meshtool.load(p), Path(p).name, args.repeats, Path(tmp)))
        else:
            rows.append(run(sphere_mesh(args.faces), f"bumpy sphere {args.faces}",
                            args.repeats, Path(tmp)))
    cols = ["faces", "convert_s", "write_usd_s", "write_usdc_s", "write_usda_s", "read_usd_s",
            "write_ply_s", "size_usd_mb", "size_usda_mb", "size_ply_mb"]
    print("| mesh | " + " | ".join(cols) + " |")
    print("|---|" + "---:|" * len(cols))
    for r in rows:
        print(f"| {r['mesh']} | " + " | ".join(
            f"{r[c]:,}" if isinstance(r[c], int) else f"{r[c]:.2f}" for c in cols) + " |")
    if args.json:
        import pxr.Usd
        args.json.write_text(json.dumps({"rows": rows, "python": platform.python_version(),
                                         "usd_core": "%d.%d" % pxr.Usd.GetVersion()[1:],
                                         "numpy": np.__version__, "machine": platform.machine()},
                                        indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
