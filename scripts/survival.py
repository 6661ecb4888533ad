"""The survival matrix: which downstream steps keep meshtool's flags, per encoding (docs/integration.md).

    python scripts/survival.py [INPUT...] -o out/survival [--json T.json] [--rows R,..]
                               [--steps S,..] [--jobs N]

A thin command line over :mod:`meshtool.downstream` (the engine ``meshtool report
--downstream`` uses too). Default inputs: data/default.ply and every glTF asset of the shared
set (``$MESHTOOL_SHARED_MESHES``, default ../shared/data/meshes). Each input is baked in every
row's encoding (PLY; glTF split, portable and features; USD), then passed through every
column's step; a cell holds, summed over the inputs:

* ``survived``: the fraction of the step's output faces that still carry a flag equal to the
  flag of the baked face at the same place (face centroids matched in world space within
  5e-4 of the bounding-box diagonal, any of the 4 nearest where baked faces overlap; faces
  that moved, e.g. by simplification, or carry no flag do not survive);
* ``unsafe``: the skip faces ``meshtool verify`` finds unsafe in the step's output (normals as
  the file stores them, dequantized); "-" where verify cannot read it (no flag survived).

Steps that do not apply to a row (gltfpack reads no PLY) are "n/a"; a step whose tool is not
installed is "n/a (tool missing)" (the reason in the JSON); a step that fails is "err" (its
message in the JSON). Tools: gltfpack 1.3 and gltf-transform 4.5 from tests/js
(``cd tests/js && npm ci``), Blender's bpy in .venv-blender, trimesh and pymeshlab in this
venv: scripts/setup.sh --test installs them all.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from meshtool.downstream import MATCH_TOL, ROWS, STEPS, Z_UP_TO_Y_UP, FaceFlags, \
    face_flags, run_matrix, summary, survival, table, tool_paths  # noqa: E402
from meshtool.errors import BadParameterError  # noqa: E402

__all__ = ["FaceFlags", "face_flags", "survival", "run_matrix", "table", "MATCH_TOL",
           "Z_UP_TO_Y_UP", "default_inputs", "main"]


def default_inputs() -> list:
    shared = Path(os.environ.get("MESHTOOL_SHARED_MESHES", REPO.parent / "shared" / "data" /
                                 "meshes"))
    gltf = sorted(p for p in (shared / "gltf").rglob("*") if p.suffix.lower() in (".gltf", ".glb")) \
        if (shared / "gltf").is_dir() else []
    return [REPO / "data" / "default.ply", *gltf]


def joined(matrices) -> dict:
    """Several runs' matrices as one (their cells together; rows and steps of the first)."""
    m = {"rows": matrices[0]["rows"], "steps": matrices[0]["steps"],
         "cells": [c for x in matrices for c in x["cells"]],
         "inputs": [i for x in matrices for i in x.get("inputs", [])]}
    m["table"] = summary(m)
    return m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("inputs", nargs="*", help="default: data/default.ply and the shared glTF set")
    ap.add_argument("-o", "--output", required=True, help="working folder")
    ap.add_argument("--json", default=None, help="write the cells here")
    ap.add_argument("--rows", default=",".join(ROWS))
    ap.add_argument("--steps", default=",".join(STEPS), help="columns, comma-separated")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="inputs at once (default 1)")
    ap.add_argument("--by-step", action="store_true", help="a line per step (the docs' table)")
    ap.add_argument("--from-json", nargs="+", default=None, metavar="T.json",
                    help="print the table of earlier runs' --json files (cells joined), run "
                         "nothing")
    args = ap.parse_args(argv)
    if args.from_json:
        print(table(joined([json.loads(Path(p).read_text()) for p in args.from_json]),
                    by_step=args.by_step))
        return 0
    try:
        m = run_matrix([Path(p) for p in args.inputs] or default_inputs(), Path(args.output),
                       rows=args.rows, steps=args.steps, jobs=args.jobs, json_path=args.json)
    except BadParameterError as exc:
        ap.error(str(exc))
    print(table(m, by_step=args.by_step))
    print(f"tools: {tool_paths()}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
