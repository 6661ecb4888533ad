"""The faces of a downstream tool's output and the flags they still carry, matched against the
bake's (the survival matrix's cells, docs/integration.md).

    ref = face_flags("baked/default.ply.glb")          # FaceFlags: world centroids, flags
    survival(ref, face_flags("gltfpack.glb"))          # {"faces", "matched", "survived", ...}
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..loading import load, world_mesh
from ..render.flags import _gltf_primitive_flags

__all__ = ["FaceFlags", "face_flags", "survival", "MATCH_TOL", "Z_UP_TO_Y_UP"]

#: Faces match when their centroids are this close, relative to the bounding-box diagonal
#: (gltfpack's default 14-bit positions move a vertex by up to 3e-5 of it).
MATCH_TOL = 5e-4

#: Blender's Z-up coordinates back to glTF's Y up (x, y, z) -> (x, z, -y).
Z_UP_TO_Y_UP = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])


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
    from plyfile import PlyData, PlyElementParseError
    try:                          # all triangles (meshtool's outputs): fixed-length records
        ply = PlyData.read(str(path), known_list_len={"face": {"vertex_indices": 3,
                                                               "vertex_index": 3}})
    except PlyElementParseError:  # polygons: the generic list reader
        ply = PlyData.read(str(path))
    v = ply["vertex"]
    pos = np.column_stack([v["x"], v["y"], v["z"]]).astype(np.float64)
    face = ply["face"]
    names = face.data.dtype.names
    key = "vertex_indices" if "vertex_indices" in names else "vertex_index"
    tris, rows = _fan_triangles(face[key])
    flags = np.full(len(tris), -1, np.int8)
    if "normalize" in names:
        vals = np.asarray(face["normalize"], dtype=np.float64)
        flags[:] = np.where(vals[rows] == 0, 0, 1)
    return FaceFlags(pos[tris].mean(axis=1), flags, _extent(pos))


def _fan_triangles(polys):
    """Fan triangles (0, k, k + 1) of PLY face lists, and the face of each: (T, 3), (T,).

    ``polys``: (F, k) int array (fixed-length lists) or an object array of (n_i,) arrays."""
    polys = np.asarray(polys)
    if polys.dtype != object:
        idx = polys.astype(np.int64).reshape(len(polys), -1)
        n = idx.shape[1]
        tris = np.concatenate([idx[:, [0, k, k + 1]] for k in range(1, n - 1)]) if n >= 3 \
            else np.zeros((0, 3), np.int64)
        rows = np.tile(np.arange(len(idx)), max(n - 2, 0))
        return tris, rows
    counts = np.fromiter(map(len, polys), dtype=np.int64, count=len(polys))
    flat = np.concatenate(polys).astype(np.int64, copy=False) if len(polys) \
        else np.zeros(0, np.int64)
    per = np.maximum(counts - 2, 0)                    # triangles of each polygon
    rows = np.repeat(np.arange(len(counts)), per)
    start = np.repeat(np.cumsum(counts) - counts, per)
    k = np.arange(len(rows)) - np.repeat(np.cumsum(per) - per, per) + 1
    tris = np.stack([flat[start], flat[start + k], flat[start + k + 1]], axis=1)
    return tris, rows


def _gltf_flags(path) -> FaceFlags:
    mesh = world_mesh(load(path, normals="area", crease_angle_deg=None),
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
    for turn in (np.eye(3), Z_UP_TO_Y_UP):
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
