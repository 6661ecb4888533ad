"""Bake glTF assets, pass them through gltfpack, and verify the flags (docs/verify.md's table).

    python scripts/verify_gltfpack.py ../shared/data/meshes/gltf -o out/gltfpack [--json T.json]

For every .gltf/.glb under the input: bake with no ``--normal-bits``, with 8 and with 16;
run gltfpack 1.3 (tests/js/node_modules) with ``-ke``, ``-ke -vn 16`` and its defaults on
each bake; print ``verify``'s verdict of each output (skip faces, unsafe, missing). Needs
``cd tests/js && npm install``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
GLTFPACK = REPO / "tests" / "js" / "node_modules" / ".bin" / "gltfpack"

BAKES = {"none": None, "8": 8, "16": 16}
PACKS = {"-ke": ["-ke"], "-ke -vn 16": ["-ke", "-vn", "16"], "default": []}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("input")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    import meshtool
    from meshtool.verify import verify
    out = Path(args.output)
    assets = sorted(p for p in Path(args.input).rglob("*") if p.suffix.lower() in (".gltf", ".glb"))
    rows = []
    for asset in assets:
        for bname, bits in BAKES.items():
            bdir = out / "baked" / bname
            res = meshtool.bake_files([asset], bdir, normal_bits=bits, overwrite=True,
                                      summary=False, jobs=1)[0]
            if not res.ok:
                print(f"{asset.name}: bake failed: {res.error}", file=sys.stderr)
                continue
            for pname, opts in PACKS.items():
                dst = out / "packed" / bname / pname.replace(" ", "") / (asset.stem + ".glb")
                dst.parent.mkdir(parents=True, exist_ok=True)
                p = subprocess.run([str(GLTFPACK), "-i", res.output, "-o", str(dst), *opts],
                                   capture_output=True, text=True)
                row = {"asset": asset.name, "normal_bits": bits, "gltfpack": pname,
                       "faces": res.faces, "skip_baked": res.faces - res.faces_normalize}
                if p.returncode != 0:
                    row["error"] = (p.stderr or p.stdout).strip().splitlines()[-1:]
                else:
                    try:
                        r = verify(dst)
                        row.update(skip=r.faces_skip, unsafe=r.unsafe, missing=r.missing,
                                   worst=r.worst_bound, changed=r.geometry_changed)
                    except meshtool.MeshtoolError as exc:
                        row["error"] = str(exc).split(": ", 1)[-1]
                rows.append(row)
                print(json.dumps(row), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
