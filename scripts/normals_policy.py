"""The default normals policy on the shared meshes: skip rates without and with the crease split.

For each file without usable vertex normals (CAD STLs, scans, other parts): the skip rate by
count and by area at eta <= 0.005 with ``--crease-angle none`` (smooth, angle weighted) and
with the default ``auto`` (split at edges sharper than 30 degrees, Blender's auto smooth), and
the share of vertices the split touches. docs/bake.md quotes this table.

    python scripts/normals_policy.py [--meshes ../shared/data/meshes] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

#: The files of the table: CAD parts (STL, facet normals only) and scans / smooth surfaces.
FILES = {
    "CAD": ["stl/trimesh/20mm-xyz-cube.stl", "stl/trimesh/counter.unitsmm.STL",
            "stl/trimesh/1002_tray_bottom.STL", "stl/assimp/3DSMaxExport.STL",
            "ply/trimesh/cycloidal.ply", "off/pmp/fandisk.off", "obj/odedstein/wingnut.obj"],
    "scan / smooth": ["obj/odedstein/nefertiti-lowres.obj", "obj/odedstein/hammer.obj",
                      "obj/odedstein/demosthenes-low-res.obj", "obj/odedstein/koala.obj",
                      "obj/odedstein/mountain.obj", "stl/trimesh/torus.STL",
                      "off/pmp/hemisphere.off"],
}


def measure(path: Path) -> dict:
    import meshtool
    from meshtool.io import read_mesh
    from meshtool.kernels.fans import fan_corner_normals
    from meshtool.kernels.normals import prepare, vertex_normals
    row = {}
    for crease in ("none", "auto"):
        mesh = meshtool.load(path, crease_angle_deg=crease)
        r = meshtool.bake(mesh, threshold=0.005)
        row[crease] = {"skip_rate": r.stats.skip_rate, "skip_rate_area": r.stats.skip_rate_area,
                       "normals_source": mesh.normals_source}
    raw = read_mesh(path)
    prep = prepare(raw.vertices, raw.faces)
    _, split = fan_corner_normals(None, None, 30.0, vertex_normals(None, None, "angle", prep=prep),
                                  prep=prep)
    row["faces"] = int(len(raw.faces))
    row["split_vertices"] = float(split.mean()) if len(split) else 0.0
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--meshes", default=str(Path(__file__).resolve().parents[1].parent
                                            / "shared" / "data" / "meshes"))
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    root = Path(args.meshes)
    out = {}
    print(f"{'kind':<14} {'file':<40} {'faces':>7} {'skip none':>10} {'skip auto':>10} "
          f"{'(area)':>14} {'split':>7}")
    for kind, names in FILES.items():
        for name in names:
            row = measure(root / name)
            out[name] = {"kind": kind, **row}
            n, a = row["none"], row["auto"]
            print(f"{kind:<14} {name:<40} {row['faces']:>7,} {100 * n['skip_rate']:>9.1f}% "
                  f"{100 * a['skip_rate']:>9.1f}% {100 * n['skip_rate_area']:>6.1f}->"
                  f"{100 * a['skip_rate_area']:>5.1f}% {100 * row['split_vertices']:>6.2f}%")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
