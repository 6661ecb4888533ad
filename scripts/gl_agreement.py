"""How the OpenGL reference renderer agrees with the software renderer (docs/gl.md).

Bakes each mesh to a PLY and a split GLB in a temporary folder, renders each with the GL
path (split draws and per-face) and with the software renderer (``adaptive``, the file's
flags), same camera and size, and prints one row per case: coverage mismatch, fraction of
pixels where both drew the same triangle, and over those pixels the max and 99.9th
percentile of |GL - CPU| and the fraction above the tests' tolerance.

    python scripts/gl_agreement.py [--size 512x512] [--no-shared] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared" / "data" / "meshes" / "gltf"
#: shared glTF assets measured (when present): smooth, crease-split, instanced, transformed
SHARED_ASSETS = ("Suzanne-glTF/Suzanne.gltf", "OrientationTest-glTF-Binary/OrientationTest.glb",
                 "SheenChair-glTF/SheenChair.gltf", "ToyCar-glTF/ToyCar.gltf",
                 "MetalRoughSpheresNoTextures-glTF-Binary/MetalRoughSpheresNoTextures.glb")


def scenes():
    from meshtool.scene import DirectionalLight, Material, PointLight, Scene

    spec = Scene(lights=(DirectionalLight(direction=np.array([-0.3, -0.5, -0.8])),
                         PointLight(position=np.array([2.0, 3.0, 4.0]), intensity=0.6)),
                 default_material=Material(kd=0.7, ks=0.4, shininess=40.0), ambient=0.05,
                 gltf_materials="default")
    return {"default": None, "specular-point (n=40)": spec}


def measure(paths, size, tol):
    import meshtool
    from meshtool.render import render_views
    from meshtool.render.flags import load_for_render
    from meshtool.render.gl import agreement, read_gl_asset, render_gl

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for src in paths:
            mesh = meshtool.load(src)
            res = meshtool.bake(mesh)
            for ext in ("ply", "glb"):
                if ext == "ply" and Path(src).suffix.lower() in (".gltf", ".glb"):
                    continue                  # a glTF scene flattened to PLY: same as above
                out = Path(tmp) / f"{Path(src).stem}.{ext}"
                meshtool.save(mesh, res, out)
                m, flags = load_for_render(out)
                for sname, scene in scenes().items():
                    rr = render_views(m, normalize=flags, scene=scene, size=size,
                                      methods=("exact", "adaptive"), check=False)
                    asset = read_gl_asset(out, scene=scene)
                    for variant in ("split", "per-face"):
                        img = render_gl(asset, scene=scene, camera=rr.camera, size=size,
                                        variant=variant, face_ids=True)
                        r = agreement(img, rr.intensity["adaptive"], rr.face_id, tol=tol)
                        r.update(mesh=out.name, faces=int(m.n_faces), scene=sname,
                                 variant=variant, renderer=img.renderer,
                                 draw_calls=img.draw_calls)
                        rows.append(r)
    return rows


def table(rows) -> str:
    lines = ["| file | faces | scene | variant | draws | coverage mismatch | same face | "
             "max abs | p99.9 abs | > tol |", "|" + "---|" * 10]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['faces']} | {r['scene']} | {r['variant']} | "
                     f"{r['draw_calls']} | {100 * r['coverage_mismatch']:.3f} % | "
                     f"{100 * r['same_face']:.2f} % | {r['max_abs']:.2g} | {r['p999_abs']:.2g} | "
                     f"{100 * r['frac_over_tol']:.3f} % |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--tol", type=float, default=None, help="default: the tests' TOL")
    ap.add_argument("--no-shared", action="store_true", help="only the bundled default mesh")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    from meshtool.render.gl import gl_available

    renderer = gl_available()
    if renderer is None:
        print("no OpenGL 4.3 EGL context: nothing to measure", file=sys.stderr)
        return 1
    sys.path.insert(0, str(REPO / "tests"))
    from test_render_gl import TOL

    tol = TOL if a.tol is None else a.tol
    w, h = (int(x) for x in a.size.lower().split("x"))
    paths = [REPO / "data" / "default.ply"]
    if not a.no_shared:
        paths += [SHARED / p for p in SHARED_ASSETS if (SHARED / p).is_file()]
    rows = measure(paths, (w, h), tol)
    print(f"GL: {renderer}; {w}x{h}; tolerance {tol:g} (intensity 1 = white)\n")
    print(table(rows))
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
