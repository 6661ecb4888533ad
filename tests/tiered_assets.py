"""Hand-made meshes and files with tier classes, for the renderer tests (no bake involved).

``cone_face_mesh(thetas)``: one separate triangle per angle, its three corner normals tilted
by ``theta`` from +z at azimuths 0, 120 and 240 degrees. By symmetry the point of the triangle
of corner normals closest to the origin is their centroid (0, 0, cos theta), so the face's
exact bound is ``1 - cos(theta)`` (unit normals: no excess).

``write_tier_ply`` writes a PLY with a ``tier`` face property and the record comment with the
method names, directly with plyfile; ``write_tier_glb`` a split GLB with one primitive per
class sharing one vertex buffer, each marked ``extras.meshtool.tier``, directly with pygltflib.
"""

from __future__ import annotations

import base64
import json

import numpy as np

from meshtool.mesh import Mesh


def cone_normals(theta):
    """(3, 3) unit corner normals at angle ``theta`` from +z, azimuths 0, 120, 240 degrees."""
    phi = np.radians([0.0, 120.0, 240.0])
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi),
                     np.full(3, np.cos(theta))], axis=1)


def theta_of_bound(b):
    """The tilt whose face bound is ``b``: ``arccos(1 - b)``."""
    return float(np.arccos(1.0 - b))


def cone_face_mesh(bounds, *, spacing=1.2) -> Mesh:
    """One triangle per bound in a row along x (unwelded), corner normals by :func:`cone_normals`."""
    n = len(bounds)
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.9, 0.0]])
    verts = np.concatenate([tri + [spacing * i, 0.0, 0.0] for i in range(n)])
    faces = np.arange(3 * n).reshape(n, 3)
    cn = np.stack([cone_normals(theta_of_bound(b)) for b in bounds])
    return Mesh(vertices=verts, faces=faces, corner_normals=cn, vertex_normals=cn.reshape(-1, 3),
                face_degenerate=np.zeros(n, bool), path="cones")


def write_tier_ply(path, mesh, tier, methods, *, dtype="f4", record=True, normalize=True):
    """A PLY of ``mesh`` (unwelded vertices with their normals) with a ``tier`` face property."""
    from plyfile import PlyData, PlyElement

    v = np.asarray(mesh.vertices, np.float32)
    vn = np.asarray(mesh.vertex_normals, np.float32)
    vert = np.empty(len(v), dtype=[(k, "f4") for k in ("x", "y", "z", "nx", "ny", "nz")])
    for k, col in zip(("x", "y", "z"), v.T):
        vert[k] = col
    for k, col in zip(("nx", "ny", "nz"), vn.T):
        vert[k] = col
    fields = [("vertex_indices", "i4", (3,)), ("tier", dtype)]
    if normalize:
        fields.append(("normalize", "f4"))
    face = np.empty(mesh.n_faces, dtype=fields)
    face["vertex_indices"] = mesh.faces
    face["tier"] = tier
    if normalize:
        face["normalize"] = ~((np.asarray(tier) == 0) & (methods[0] == "none"))
    comments = []
    if record:
        comments = ["meshtool " + json.dumps({"schema": "meshtool/1",
                                              "parameters": {"tiers": list(methods)}})]
    PlyData([PlyElement.describe(vert, "vertex"), PlyElement.describe(face, "face")],
            comments=comments).write(str(path))
    return path


def write_tier_glb(path, mesh, tier, methods):
    """A split GLB: one node, one mesh, one primitive per class in use (costliest first, as
    the bake orders the normalize group first), all sharing the POSITION and NORMAL accessors,
    each with ``extras.meshtool = {"tier", "normalize", "source_primitive": 0}``; the mesh's
    ``extras.meshtool.primitives[0].face_order``: the source face of each face, in file order.
    """
    import pygltflib as g

    pos = np.asarray(mesh.vertices, np.float32)
    nrm = np.asarray(mesh.vertex_normals, np.float32)
    tier = np.asarray(tier)
    blobs, views, accessors, prims, order = [], [], [], [], []
    offset = 0

    def add(arr, target, **acc):
        nonlocal offset
        data = np.ascontiguousarray(arr).tobytes()
        views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=len(data), target=target))
        blobs.append(data + b"\0" * (-len(data) % 4))
        offset += len(blobs[-1])
        accessors.append(g.Accessor(bufferView=len(views) - 1, **acc))
        return len(accessors) - 1

    a_pos = add(pos, g.ARRAY_BUFFER, componentType=g.FLOAT, count=len(pos), type=g.VEC3,
                min=pos.min(0).tolist(), max=pos.max(0).tolist())
    a_nrm = add(nrm, g.ARRAY_BUFFER, componentType=g.FLOAT, count=len(nrm), type=g.VEC3)
    for k in reversed(range(len(methods))):
        sel = np.flatnonzero(tier == k)
        if not len(sel):
            continue
        idx = np.asarray(mesh.faces, np.uint32)[sel].reshape(-1)
        a_idx = add(idx, g.ELEMENT_ARRAY_BUFFER, componentType=g.UNSIGNED_INT, count=len(idx),
                    type=g.SCALAR)
        prims.append(g.Primitive(attributes=g.Attributes(POSITION=a_pos, NORMAL=a_nrm),
                                 indices=a_idx, mode=4,
                                 extras={"meshtool": {"tier": methods[k],
                                                      "normalize": methods[k] != "none",
                                                      "source_primitive": 0}}))
        order.append(sel)
    face_order = base64.b64encode(np.concatenate(order).astype("<u4").tobytes()).decode()
    doc = g.GLTF2(asset=g.Asset(version="2.0"), scene=0, scenes=[g.Scene(nodes=[0])],
                  nodes=[g.Node(mesh=0)],
                  meshes=[g.Mesh(primitives=prims, extras={"meshtool": {
                      "schema": "meshtool/1",
                      "primitives": [{"source_primitive": 0, "face_order": face_order}]}})],
                  accessors=accessors, bufferViews=views,
                  buffers=[g.Buffer(byteLength=offset)])
    doc.set_binary_blob(b"".join(blobs))
    doc.save_binary(str(path))
    return path
