"""glTF instances in the bake: the per-instance and per-transform decisions (docs/schema.md,
Transforms), made on the canonical mesh-space faces of a glTF asset.

* A mesh instanced under a node transform that is not a rotation times a uniform scale gets
  ``normalize = 1`` on every face (such a transform changes the lengths of the interpolated
  normals the renderer sees; the flags would hold for one instance only).
* With a scene, lights and cameras live in world space: each mesh is decided under each of
  its instances (positions and the stored normals transformed), and a face normalizes (or
  may show a highlight) where it does under any instance. eta and bound stay the mesh-space
  values of the stored normals.
"""

from __future__ import annotations

import numpy as np

from ..asset import FaceSource
from ..guard import decide_normalize, merge_effects
from ..mesh import Mesh
from .stored import criteria_from_stored

__all__ = ["decide_instances", "world_normals32"]


def _mesh_faces(fs: FaceSource, mesh_index: int) -> np.ndarray:
    return np.flatnonzero(np.asarray(fs.face_mesh) == mesh_index)


def decide_instances(mesh: Mesh, vn32, cn32, normalize, highlight, params, scene):
    """Apply the instance rules to the flags of a glTF asset's canonical faces.

    Parameters
    ----------
    mesh : Mesh
        With ``mesh.asset.instances`` and ``mesh.face_source``.
    vn32 : (V, 3) float32 or None
    cn32 : (F, 3, 3) float32 or None
        The stored normals (one of the two).
    normalize : (F,) bool
        The mesh-space decision.
    highlight : (F,) bool or None
    params : BakeParameters
    scene : Scene or None

    Returns
    -------
    normalize : (F,) bool
    highlight : (F,) bool or None
    effects : dict
    meshes_transform_warning : tuple of int
    warnings : list of str
    """
    asset = mesh.asset
    fs = mesh.face_source
    effects = {}
    warnings = []
    normalize = np.array(normalize, dtype=bool)
    by_mesh: dict = {}
    for inst in asset.instances:
        by_mesh.setdefault(inst.mesh, []).append(inst)
    if scene is not None:
        # with normal_bits the mesh-space decision stays (gltfpack quantizes mesh-space normals)
        if params.normal_bits is None:
            normalize[:] = False
        highlight = None
        for mi, insts in by_mesh.items():
            sel = _mesh_faces(fs, mi)
            if not len(sel):
                continue
            for inst in insts:
                r_norm, r_high, r_eff = _decide_world(mesh, sel, vn32, cn32, inst.matrix,
                                                      params, scene)
                normalize[sel] |= r_norm
                if r_high is not None:
                    if highlight is None:
                        highlight = np.zeros(len(normalize), dtype=bool)
                    highlight[sel] |= r_high
                effects = merge_effects((effects, r_eff))
    bad = tuple(sorted(mi for mi, insts in by_mesh.items()
                       if any(not inst.similarity for inst in insts)))
    names = fs.mesh_names
    for mi in bad:
        normalize[_mesh_faces(fs, mi)] = True
        name = names[mi] if mi < len(names) and names[mi] else f"#{mi}"
        warnings.append(f"mesh {name}: a node transform is not a rotation times a uniform "
                        "scale; the flags do not hold for the normals it deforms, so all its "
                        "faces are set to normalize")
    return normalize, highlight, effects, bad, warnings


def _sub_source(fs: FaceSource, sel) -> FaceSource:
    return FaceSource(face_node=fs.face_node[sel], face_mesh=fs.face_mesh[sel],
                      face_primitive=fs.face_primitive[sel], face_local=fs.face_local[sel],
                      face_material=fs.face_material[sel], node_similarity=fs.node_similarity,
                      materials=fs.materials, mesh_names=fs.mesh_names)


def world_normals32(normals32, matrix) -> np.ndarray:
    """Stored (float32) normals to world space as unit float64: ``n @ inv(M3)`` normalized
    (rows; NaN where singular or zero)."""
    m3 = np.asarray(matrix, dtype=np.float64)[:3, :3]
    with np.errstate(invalid="ignore", divide="ignore"):
        try:
            inv = np.linalg.inv(m3)
        except np.linalg.LinAlgError:
            return np.full(np.shape(normals32), np.nan)
        w = np.asarray(normals32, dtype=np.float64) @ inv     # rows: (M^-T n)^T
        return w / np.linalg.norm(w, axis=-1, keepdims=True)


def _decide_world(mesh: Mesh, sel, vn32, cn32, matrix, params, scene):
    """The guard's decision for the faces ``sel`` of ``mesh`` under one instance's matrix."""
    m = np.asarray(matrix, dtype=np.float64)
    faces = mesh.faces[sel]
    used, local = np.unique(faces, return_inverse=True)
    local = local.reshape(-1, 3)
    verts = mesh.vertices[used] @ m[:3, :3].T + m[:3, 3]
    # as a bake of the world-space mesh would: the world normals stored as float32
    if vn32 is not None:
        nw32 = world_normals32(vn32[used], m).astype(np.float32)
        cn = nw32.astype(np.float64)[local]
        crit = criteria_from_stored(local, nw32, None, criterion=params.criterion)
    else:
        cw32 = world_normals32(cn32[sel], m).astype(np.float32)
        cn = cw32.astype(np.float64)
        crit = criteria_from_stored(local, None, cw32, criterion=params.criterion)
    pm = Mesh(vertices=verts, faces=local, corner_normals=cn, vertex_normals=None,
              face_source=_sub_source(mesh.face_source, sel), path=mesh.path,
              format=mesh.format)
    d = decide_normalize(crit, criterion=params.criterion, threshold=params.threshold,
                         face_degenerate=pm.face_degenerate, scene=scene, mesh=pm,
                         corner_normals=cn)
    high = None if d.highlight is None else np.asarray(d.highlight, dtype=bool)
    return np.asarray(d.normalize, dtype=bool), high, dict(d.effects)
