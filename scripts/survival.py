"""The survival matrix: which downstream steps keep meshtool's flags, per encoding (docs/integration.md).

    python scripts/survival.py [INPUT...] -o out/survival [--json T.json] [--rows R,..]
                               [--steps S,..] [--markdown]

Default inputs: data/default.ply and every glTF asset of the shared set
(``$MESHTOOL_SHARED_MESHES``, default ../shared/data/meshes). Each input is baked in every
row's encoding (PLY; glTF split, portable and features; USD where usd-core imports), then
passed through every column's step; a cell holds, summed over the inputs:

* ``survived``: the fraction of the step's output faces that still carry a flag equal to the
  flag of the baked face at the same place (face centroids matched in world space within
  5e-4 of the bounding-box diagonal, any of the 4 nearest where baked faces overlap; faces
  that moved, e.g. by simplification, or carry no flag do not survive);
* ``unsafe``: the skip faces ``meshtool verify`` finds unsafe in the step's output (normals as
  the file stores them, dequantized), when verify is importable (else "-").

Steps that do not apply to a row (gltfpack reads no PLY) are "n/a"; a step that fails is "err"
(with its message in the JSON). Tools: gltfpack 1.3 and gltf-transform 4.5 from tests/js
(``cd tests/js && npm ci``), Blender's bpy in .venv-blender, trimesh and pymeshlab in this
venv: scripts/setup.sh --test installs them all.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
JS = REPO / "tests" / "js"
GLTFPACK = JS / "node_modules" / ".bin" / "gltfpack"
BLENDER_PY = REPO / ".venv-blender" / "bin" / "python"
BLENDER_SCRIPT = REPO / "scripts" / "survival_blender.py"
TRANSFORM_SCRIPT = JS / "decode.mjs"
#: Faces match when their centroids are this close, relative to the bounding-box diagonal
#: (gltfpack's default 14-bit positions move a vertex by up to 3e-5 of it).
MATCH_TOL = 5e-4

ROWS = ("ply", "split", "portable", "features", "usd")
GLTF_ROWS = ("split", "portable", "features")
#: Blender's Z-up coordinates back to glTF's Y up (x, y, z) -> (x, z, -y).
_Z_UP_TO_Y_UP = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])


@dataclass(frozen=True)
class FaceFlags:
    """The faces of a file in world space and the flag each carries.

    Attributes
    ----------
    centroids : (F, 3) float64
    flags : (F,) int8
        1 normalize, 0 may skip, -1 no flag.
    extent : float
        The diagonal of the vertices' bounding box.
    """

    centroids: np.ndarray
    flags: np.ndarray
    extent: float = 0.0


def face_flags(path) -> FaceFlags:
    """The world-space faces of a PLY, glTF/GLB or USD file and their flags, in any of
    meshtool's encodings, as another tool may have left them (a tool that dropped the flags
    gives -1)."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".ply":
        return _ply_flags(path)
    if ext in (".usd", ".usda", ".usdc"):
        return _usd_flags(path)
    return _gltf_flags(path)


def _ply_flags(path) -> FaceFlags:
    from plyfile import PlyData
    ply = PlyData.read(str(path))
    v = ply["vertex"]
    pos = np.column_stack([v["x"], v["y"], v["z"]]).astype(np.float64)
    face = ply["face"]
    key = "vertex_indices" if "vertex_indices" in face.data.dtype.names else "vertex_index"
    polys = face[key]
    counts = np.array([len(p) for p in polys])
    names = face.data.dtype.names
    vals = np.asarray(face["normalize"], dtype=np.float64) if "normalize" in names else None
    tris, rows = [], []
    for n in np.unique(counts):              # fan-triangulate each polygon size at once
        sel = np.flatnonzero(counts == n)
        idx = np.stack([np.asarray(polys[i], dtype=np.int64) for i in sel])
        for k in range(1, n - 1):
            tris.append(idx[:, [0, k, k + 1]])
            rows.append(sel)
    tris = np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)
    rows = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    flags = np.full(len(tris), -1, np.int8)
    if vals is not None:
        flags[:] = np.where(vals[rows] == 0, 0, 1)
    return FaceFlags(pos[tris].mean(axis=1), flags, _extent(pos))


def _gltf_flags(path) -> FaceFlags:
    import meshtool
    from meshtool.loading import world_mesh
    from meshtool.render.flags import _gltf_primitive_flags
    mesh = world_mesh(meshtool.load(path, normals="area", crease_angle_deg=None),
                      normals="area", crease_angle_deg=None)
    cent = mesh.vertices[mesh.faces].mean(axis=1)
    flags = np.full(mesh.n_faces, -1, np.int8)
    src = mesh.face_source
    table = _gltf_primitive_flags(path, values=True)
    ext = _extent(mesh.vertices)
    if src is None or not table:
        return FaceFlags(cent, flags, ext)
    fm, fp, fl = (np.asarray(a, dtype=np.int64) for a in
                  (src.face_mesh, src.face_primitive, src.face_local))
    for (mi, pi), flag in table.items():
        sel = np.flatnonzero((fm == mi) & (fp == pi))
        if isinstance(flag, np.ndarray):
            local = fl[sel]
            ok = (local >= 0) & (local < len(flag))
            flags[sel[ok]] = flag[local[ok]]
        else:
            flags[sel] = int(flag)
    return FaceFlags(cent, flags, ext)


def _usd_flags(path) -> FaceFlags:
    from pxr import Usd, UsdGeom
    stage = Usd.Stage.Open(str(path))
    cents, flags, allpts = [], [], []
    cache = UsdGeom.XformCache()
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        m = UsdGeom.Mesh(prim)
        pts = np.asarray(m.GetPointsAttr().Get(), dtype=np.float64)
        counts = np.asarray(m.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
        idx = np.asarray(m.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
        xf = np.asarray(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
        pts = pts @ xf[:3, :3] + xf[3, :3]             # USD matrices act on row vectors
        allpts.append(pts)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar("meshtool:normalize")
        vals = np.asarray(pv.Get(), dtype=np.float64) if pv and pv.HasValue() else None
        for n in np.unique(counts):
            sel = np.flatnonzero(counts == n)
            corners = idx[starts[sel, None] + np.arange(n)]
            cents.append(pts[corners].mean(axis=1))
            f = np.full(len(sel), -1, np.int8) if vals is None else \
                np.where(vals[sel] == 0, 0, 1).astype(np.int8)
            flags.append(f)
    if not cents:
        return FaceFlags(np.zeros((0, 3)), np.zeros(0, np.int8))
    return FaceFlags(np.concatenate(cents), np.concatenate(flags),
                     _extent(np.concatenate(allpts)))


def _extent(points) -> float:
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return float(np.linalg.norm(p.max(axis=0) - p.min(axis=0))) if len(p) else 0.0


def survival(reference: FaceFlags, processed: FaceFlags) -> dict:
    """How many of the processed file's faces carry the flag of the reference face at their
    place: ``{"faces", "faces_reference", "matched", "survived", "fraction"}`` (fraction =
    survived / faces; 0 for a file without faces)."""
    from scipy.spatial import cKDTree
    n = len(processed.flags)
    out = {"faces": int(n), "faces_reference": int(len(reference.flags)), "matched": 0,
           "survived": 0, "fraction": 0.0}
    if n == 0 or not len(reference.flags):
        return out
    tol = MATCH_TOL * max(reference.extent, 1e-12)
    tree = cKDTree(reference.centroids)
    # Blender's PLY and USD exporters write Z up (its glTF importer turned Y up into Z up):
    # the processed faces as they are, or turned back, whichever matches more
    best = None
    for turn in (np.eye(3), _Z_UP_TO_Y_UP):
        cent = processed.centroids @ turn.T
        d = tree.query(cent, k=4, distance_upper_bound=tol)
        if best is None or np.isfinite(d[0][:, 0]).sum() > np.isfinite(best[0][:, 0]).sum():
            best = d
    # the 4 nearest baked faces within the tolerance: where several sit at one place (within
    # quantization noise), position cannot tell them apart, and any of their flags counts
    dist, near = best
    within = np.isfinite(dist)
    ok = within[:, 0]
    ref = np.full(near.shape, -2, np.int8)
    ref[within] = reference.flags[near[within]]
    same = (ref == processed.flags[:, None]).any(axis=1) & (processed.flags >= 0)
    out.update(matched=int(ok.sum()), survived=int(same.sum()), fraction=float(same.mean()))
    return out


# ---------------------------------------------------------------------------------------------
# rows: the encodings

def bake_row(src: Path, row: str, out: Path) -> Path:
    """``src`` baked in one row's encoding into ``out``; the output path."""
    import meshtool
    out.mkdir(parents=True, exist_ok=True)
    mesh = meshtool.load(src)
    result = meshtool.bake(mesh)
    if row == "usd":
        from meshtool.io.usd_write import write_usd
        from meshtool.usd_export import stage_input_from_bake
        return Path(write_usd(out / (src.stem + ".usd"),
                              stage_input_from_bake(mesh, result)).path)
    dst = out / (src.stem + (".ply" if row == "ply" else ".glb"))
    kw = {} if row == "ply" else {"gltf_layout": row}
    return Path(meshtool.save(result, dst, **kw).path)


def usd_available() -> bool:
    try:
        import pxr  # noqa: F401
    except ImportError:
        return False
    return True


# ---------------------------------------------------------------------------------------------
# columns: the downstream steps. Each takes (input, output folder) and returns the output.

def _run(cmd, **kw):
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=900, **kw)
    if p.returncode != 0:
        raise RuntimeError(((p.stderr or p.stdout).strip().splitlines() or ["failed"])[-1][:300])
    return p


def _gltfpack(*opts):
    def step(src: Path, out: Path) -> Path:
        dst = out / "gltfpack.glb"
        _run([GLTFPACK, "-i", src, "-o", dst, *opts])
        return dst
    return step


def _gltf_transform(op, *opts):
    def step(src: Path, out: Path) -> Path:
        dst = out / f"{op}.glb"
        _run([JS / "node_modules" / ".bin" / "gltf-transform", op, src, dst, *opts], cwd=JS)
        if op == "optimize":          # its default compresses with meshopt: decode it first
            _run(["node", TRANSFORM_SCRIPT, dst, dst], cwd=JS)
        return dst
    return step


def _blender(name):
    def step(src: Path, out: Path) -> Path:
        if not (out / name).is_file():          # one Blender run writes all three
            p = _run([BLENDER_PY, BLENDER_SCRIPT, src, out])
            rep = [json.loads(x) for x in p.stdout.splitlines() if x.startswith('{"file"')]
            if rep and name in rep[0]["errors"]:
                raise RuntimeError(rep[0]["errors"][name])
        if not (out / name).is_file():
            raise RuntimeError(f"Blender wrote no {name}")
        return out / name
    return step


def _trimesh(ext):
    def step(src: Path, out: Path) -> Path:
        import trimesh
        dst = out / f"trimesh.{ext}"
        scene = trimesh.load(str(src), force="scene" if ext == "glb" else None)
        if ext == "ply" and isinstance(scene, trimesh.Scene):
            scene = scene.to_geometry()          # one mesh in world space: what PLY holds
        scene.export(str(dst))
        return dst
    return step


def _pymeshlab(src: Path, out: Path) -> Path:
    import pymeshlab
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(src))
    dst = out / "pymeshlab.ply"
    ms.save_current_mesh(str(dst))
    return dst


GLTF_IN = {"split", "portable", "features"}
#: column -> (step, rows it applies to)
STEPS = {
    "gltfpack": (_gltfpack(), GLTF_IN),
    "gltfpack -ke": (_gltfpack("-ke"), GLTF_IN),
    "gltfpack -kn": (_gltfpack("-kn"), GLTF_IN),
    "gltfpack -vn 8": (_gltfpack("-vn", "8"), GLTF_IN),
    "gltfpack -vn 12": (_gltfpack("-vn", "12"), GLTF_IN),
    "gltfpack -vn 16": (_gltfpack("-vn", "16"), GLTF_IN),
    "gltfpack -si 0.5": (_gltfpack("-si", "0.5"), GLTF_IN),
    "gt optimize": (_gltf_transform("optimize", "--texture-compress", "false"), GLTF_IN),
    "gt weld": (_gltf_transform("weld"), GLTF_IN),
    "gt quantize": (_gltf_transform("quantize"), GLTF_IN),
    "gt simplify": (_gltf_transform("simplify", "--ratio", "0.5"), GLTF_IN),
    "gt dedup": (_gltf_transform("dedup"), GLTF_IN),
    "gt join": (_gltf_transform("join"), GLTF_IN),
    "blender glTF": (_blender("blender.glb"), GLTF_IN | {"ply", "usd"}),
    "blender PLY": (_blender("blender.ply"), GLTF_IN | {"ply", "usd"}),
    "blender USD": (_blender("blender.usdc"), GLTF_IN | {"ply", "usd"}),
    "trimesh PLY": (_trimesh("ply"), GLTF_IN | {"ply"}),
    "trimesh GLB": (_trimesh("glb"), GLTF_IN | {"ply"}),
    "pymeshlab PLY": (_pymeshlab, GLTF_IN | {"ply"}),
}


# ---------------------------------------------------------------------------------------------
# verify's unsafe count

def verify_unsafe(paths, verify_path=None) -> dict:
    """{path: unsafe skip faces} by ``meshtool verify`` (in this tree, else in the meshtool
    tree ``verify_path`` through its CLI); {} when neither has verify."""
    paths = [str(p) for p in paths]
    if not paths:
        return {}
    if verify_path is None:
        try:
            from meshtool.verify import verify
        except ImportError:
            return {}
        out = {}
        for p in paths:
            try:
                out[p] = verify(p).unsafe
            except Exception as exc:  # noqa: BLE001 - an unreadable output is a cell
                out[p] = f"err: {str(exc).split(': ', 1)[-1][:80]}"
        return out
    tmp = Path(paths[0]).parent / "verify.json"
    env = {**os.environ, "PYTHONPATH": str(verify_path)}
    subprocess.run([sys.executable, "-m", "meshtool", "verify", *paths, "--json", str(tmp),
                    "-j", "1"], capture_output=True, text=True, env=env, timeout=3600,
                   cwd=verify_path)                  # not this tree's meshtool
    if not tmp.is_file():
        return {}
    got = {}
    for rec in json.loads(tmp.read_text())["files"]:
        got[rec["path"]] = rec["unsafe"] if rec.get("error") is None else \
            f"err: {rec['error'].split(': ', 1)[-1][:80]}"
    return got


# ---------------------------------------------------------------------------------------------
# the matrix

def run_matrix(inputs, outdir: Path, rows=ROWS, steps=tuple(STEPS), verify_path=None,
               log=print, json_path=None) -> dict:
    """Every input in every row through every step: ``{"cells": [...], "rows", "steps"}``,
    one cell per (input, row, step) with the survival counts, the output and any error
    (written to ``json_path`` after each input as well)."""
    rows = [r for r in rows if r != "usd" or usd_available()]
    cells = []
    found_verify = False
    for src in inputs:
        first = len(cells)
        src = Path(src)
        for row in rows:
            base = outdir / src.stem / row
            try:
                baked = bake_row(src, row, base / "baked")
                ref = face_flags(baked)
            except Exception as exc:  # noqa: BLE001 - a row that cannot bake is reported
                log(f"{src.name} {row}: bake failed: {exc}")
                continue
            for name in steps:
                step, applies = STEPS[name]
                cell = {"input": src.name, "row": row, "step": name}
                if row not in applies:
                    cells.append({**cell, "status": "n/a"})
                    continue
                folder = base / name.replace(" ", "_").replace(".", "")
                folder.mkdir(parents=True, exist_ok=True)
                try:
                    dst = step(baked, folder)
                    cell.update(status="ok", output=str(dst), **survival(ref, face_flags(dst)))
                except Exception as exc:  # noqa: BLE001 - a failing tool is a cell
                    cell.update(status="err", error=str(exc)[:300])
                log(f"{src.name} {row} {name}: {cell.get('fraction', cell['status'])}")
                cells.append(cell)
        unsafe = verify_unsafe([c["output"] for c in cells[first:] if c.get("output")],
                               verify_path)
        found_verify |= bool(unsafe)
        for c in cells[first:]:
            if c.get("output") in unsafe:
                c["unsafe"] = unsafe[c["output"]]
        matrix = {"rows": list(rows), "steps": list(steps), "cells": cells,
                  "verify": found_verify}
        if json_path:
            Path(json_path).write_text(json.dumps(matrix, indent=1))
    return {"rows": list(rows), "steps": list(steps), "cells": cells, "verify": found_verify}


def table(matrix: dict) -> str:
    """The matrix as a markdown table: per row and step, survived / faces summed over the
    inputs (as a percentage) and the unsafe count."""
    lines = ["| encoding | " + " | ".join(matrix["steps"]) + " |",
             "|---|" + "---|" * len(matrix["steps"])]
    for row in matrix["rows"]:
        out = []
        for step in matrix["steps"]:
            cs = [c for c in matrix["cells"] if c["row"] == row and c["step"] == step]
            if not cs or all(c["status"] == "n/a" for c in cs):
                out.append("n/a")
                continue
            ok = [c for c in cs if c["status"] == "ok"]
            if not ok:
                out.append("err")
                continue
            faces = sum(c["faces"] for c in ok)
            frac = sum(c["survived"] for c in ok) / faces if faces else 0.0
            txt = f"{100 * frac:.1f}%" if frac not in (0.0, 1.0) else f"{int(100 * frac)}%"
            if len(ok) < len(cs):
                txt += f" ({len(cs) - len(ok)} err)"
            if matrix.get("verify"):
                uns = [c.get("unsafe") for c in ok]
                n = sum(u for u in uns if isinstance(u, int))
                txt += f" / {n}" if any(isinstance(u, int) for u in uns) else " / -"
            out.append(txt)
        lines.append(f"| {row} | " + " | ".join(out) + " |")
    return "\n".join(lines)


def default_inputs() -> list:
    shared = Path(os.environ.get("MESHTOOL_SHARED_MESHES", REPO.parent / "shared" / "data" /
                                 "meshes"))
    gltf = sorted(p for p in (shared / "gltf").rglob("*") if p.suffix.lower() in (".gltf", ".glb")) \
        if (shared / "gltf").is_dir() else []
    return [REPO / "data" / "default.ply", *gltf]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("inputs", nargs="*", help="default: data/default.ply and the shared glTF set")
    ap.add_argument("-o", "--output", required=True, help="working folder")
    ap.add_argument("--json", default=None, help="write the cells here")
    ap.add_argument("--rows", default=",".join(ROWS))
    ap.add_argument("--steps", default=",".join(STEPS), help="columns, comma-separated")
    ap.add_argument("--verify-path", default=None,
                    help="a meshtool tree with `meshtool verify` (default: this one)")
    args = ap.parse_args(argv)
    steps = [s.strip() for s in args.steps.split(",") if s.strip()]
    unknown = [s for s in steps if s not in STEPS]
    if unknown:
        ap.error(f"unknown steps {unknown}; choose from {list(STEPS)}")
    m = run_matrix([Path(p) for p in args.inputs] or default_inputs(), Path(args.output),
                   rows=[r for r in args.rows.split(",") if r], steps=steps,
                   verify_path=args.verify_path, json_path=args.json)
    print(table(m))
    return 0


if __name__ == "__main__":
    sys.exit(main())
