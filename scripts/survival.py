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
TRANSFORM_SCRIPT = JS / "transform.mjs"
#: Faces match when their centroids are this close, relative to the bounding-box diagonal
#: (gltfpack's default 14-bit positions move a vertex by up to 3e-5 of it).
MATCH_TOL = 5e-4

ROWS = ("ply", "split", "portable", "features", "usd")
GLTF_ROWS = ("split", "portable", "features")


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
    # the 4 nearest baked faces within the tolerance: where several sit at one place (within
    # quantization noise), position cannot tell them apart, and any of their flags counts
    dist, near = cKDTree(reference.centroids).query(processed.centroids, k=4,
                                                    distance_upper_bound=tol)
    within = np.isfinite(dist)
    ok = within[:, 0]
    ref = np.full(near.shape, -2, np.int8)
    ref[within] = reference.flags[near[within]]
    same = (ref == processed.flags[:, None]).any(axis=1) & (processed.flags >= 0)
    out.update(matched=int(ok.sum()), survived=int(same.sum()), fraction=float(same.mean()))
    return out
