"""``meshtool.load``: read a file and settle its normals, giving a :class:`~meshtool.mesh.Mesh`."""

from __future__ import annotations

from typing import Literal

import numpy as np

from .asset import FaceSource, world_view
from .io import read_asset
from .io.base import RawMesh
from .mesh import Mesh
from .normals import CreaseAngle, check_crease_angle, compute_normals
from .resolve import ResourcePolicy

__all__ = ["load", "world_mesh"]


def load(path, *, normals: Literal["auto", "file", "area", "angle", "uniform"] = "auto",
         crease_angle_deg: CreaseAngle = "auto", asset_root=None,
         skip_outside_resources: bool = False) -> Mesh:
    """Load a mesh file (PLY, OBJ, STL, OFF, glTF, GLB) with per-corner normals.

    Parameters
    ----------
    path : str or PathLike
    normals : {"auto", "file", "area", "angle", "uniform"}
        ``auto``: authored normals where the file has usable ones (made unit; zero/NaN ones
        computed with angle weighting, with a warning), else computed (see below). ``file``:
        authored normals required (error if absent). Others: computed with that weighting
        (libigl).
    crease_angle_deg : "auto", None or float, optional
        Split computed corner normals at edges whose dihedral angle exceeds this. ``"auto"``
        (default): 30 degrees where normals are computed for lack of file normals (not glTF),
        else none; None: never (:func:`meshtool.normals.effective_crease_angle`).
    asset_root : path, optional
        The folder the file's resources (glTF buffers and images, OBJ ``mtllib`` and maps,
        PLY ``TextureFile``) must lie in; default: the file's own folder.
    skip_outside_resources : bool
        A resource outside that folder is left out (listed in ``mesh.asset.dropped``) instead
        of failing the file.

    Returns
    -------
    Mesh
        ``vertices`` (V, 3), ``faces`` (F, 3) and ``corner_normals`` (F, 3, 3), in file face
        order; a glTF file gives its canonical mesh-space faces (every triangle primitive of
        every mesh the default scene instances, once), ``mesh.asset`` the rest
        (:func:`meshtool.asset.world_view` for the instances in world space).

    Raises
    ------
    MeshtoolError
        With a message naming the file and the problem.
    """
    check_crease_angle(crease_angle_deg)      # the options before the file is read
    resolver = ResourcePolicy(asset_root, skip_outside_resources).resolver(path)
    asset = read_asset(path, resolver=resolver)
    return compute_normals(asset, normals=normals, crease_angle_deg=crease_angle_deg)


def world_mesh(mesh: Mesh, *, normals: Literal["auto", "file", "area", "angle", "uniform"] = "auto",
               crease_angle_deg: CreaseAngle = "auto") -> Mesh:
    """The world-space view of a mesh loaded from glTF, for renderers (the mesh itself for
    every other format).

    Every instance of the default scene becomes a copy of its mesh's faces
    (:func:`meshtool.asset.world_view`: positions by the world matrix, the file's normals by
    the inverse transpose, winding kept under mirroring); the normals are then settled in
    world space as :func:`load` settles them. ``face_source`` names each world face's node,
    mesh, primitive and local index.
    """
    asset = mesh.asset
    if asset is None or not asset.instances:
        return mesh
    wv = world_view(asset)
    fs = asset.face_source
    fc = wv.face_canonical
    nodes = np.array([inst.node for inst in asset.instances], dtype=np.int64)
    src = FaceSource(face_node=nodes[wv.face_instance], face_mesh=fs.face_mesh[fc],
                     face_primitive=fs.face_primitive[fc], face_local=fs.face_local[fc],
                     face_material=fs.face_material[fc], node_similarity=fs.node_similarity,
                     materials=fs.materials, mesh_names=fs.mesh_names)
    warnings = list(asset.warnings)
    mirrored = [inst.node for inst in asset.instances if inst.mirrored]
    if mirrored:
        warnings.append(f"{len(mirrored)} mesh nodes (first: {mirrored[0]}) mirror (det < 0): "
                        "their triangles' corners 1 and 2 are swapped to keep the winding")
    raw = RawMesh(vertices=wv.vertices, faces=wv.faces, normals=wv.normals, format=asset.format,
                  path=asset.path, face_source=src, warnings=warnings)
    return compute_normals(raw, normals=normals, crease_angle_deg=crease_angle_deg)
