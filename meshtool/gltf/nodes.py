"""Node traversal, the one rule: the default scene (``scene``, else scene 0, else every node
without a parent when the file has no scenes), depth first, roots in scene order, children in
their order. Nodes and meshes outside the default scene are not read (they are written back
unchanged).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BadFileError

__all__ = ["local_matrix", "scene_roots", "world_matrices", "is_similarity", "NodeInstance",
           "mesh_instances", "normal_matrix"]


def local_matrix(node: dict, index: int, path=None) -> np.ndarray:
    """(4, 4) float64 local transform of a node (``matrix``, else T * R * S), column vectors.

    Raises
    ------
    BadFileError
        A matrix without 16 numbers, or translation / rotation / scale of the wrong size.
    """
    try:
        if node.get("matrix") is not None:
            m = np.asarray(node["matrix"], dtype=np.float64)
            if m.shape != (16,):
                raise ValueError("matrix needs 16 numbers")
            return m.reshape(4, 4).T           # glTF matrices are column-major
        t = np.asarray(node.get("translation", [0, 0, 0]), dtype=np.float64)
        q = np.asarray(node.get("rotation", [0, 0, 0, 1]), dtype=np.float64)
        s = np.asarray(node.get("scale", [1, 1, 1]), dtype=np.float64)
        if t.shape != (3,) or q.shape != (4,) or s.shape != (3,):
            raise ValueError("translation/rotation/scale need 3/4/3 numbers")
    except (TypeError, ValueError) as err:
        raise BadFileError(f"node {index} has an invalid transform ({err})", path) from None
    x, y, z, w = q
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    m = np.eye(4)
    m[:3, :3] = r * s[None, :]
    m[:3, 3] = t
    return m


def scene_roots(js: dict, path=None) -> list:
    """Root node indices of the default scene."""
    nodes = js.get("nodes") if isinstance(js.get("nodes"), list) else []
    scenes = js.get("scenes") if isinstance(js.get("scenes"), list) else []
    if scenes:
        s = js.get("scene", 0)
        if not isinstance(s, int) or isinstance(s, bool) or not 0 <= s < len(scenes) or \
                not isinstance(scenes[s], dict):
            raise BadFileError(f"scene {s!r} does not exist (the file has {len(scenes)})", path)
        roots = scenes[s].get("nodes") or []
        return list(roots) if isinstance(roots, list) else []
    children = {c for n in nodes if isinstance(n, dict) for c in (n.get("children") or [])
                if isinstance(c, int)}
    return [i for i in range(len(nodes)) if i not in children]


def world_matrices(js: dict, path=None) -> dict:
    """World matrices of the default scene's nodes.

    Returns
    -------
    dict[int, (4, 4) float64]
        Node index -> ``M_root @ ... @ M_node``, in depth-first order (roots in scene order,
        children in their order).

    Raises
    ------
    BadFileError
        A node index that does not exist, a node reached twice (a cycle or two parents), or
        an invalid transform.
    """
    nodes = js.get("nodes") if isinstance(js.get("nodes"), list) else []
    world: dict = {}
    stack = [(r, np.eye(4)) for r in reversed(scene_roots(js, path))]
    while stack:
        index, parent = stack.pop()
        if not isinstance(index, int) or isinstance(index, bool) or \
                not 0 <= index < len(nodes) or not isinstance(nodes[index], dict):
            raise BadFileError(f"node {index!r} does not exist (the file has {len(nodes)})",
                               path)
        if index in world:
            raise BadFileError(f"node {index} is reached twice in the scene graph (a cycle or "
                               "two parents)", path)
        node = nodes[index]
        m = parent @ local_matrix(node, index, path)
        world[index] = m
        children = node.get("children") or []
        stack.extend((c, m) for c in reversed(children if isinstance(children, list) else []))
    return world


def is_similarity(m3, rtol: float = 1e-6) -> bool:
    """True when a (3, 3) matrix is orthogonal times a uniform scale: ``M^T M = s^2 I`` to
    ``rtol`` relative (rotations and reflections, any scale but 0)."""
    a = np.asarray(m3, dtype=np.float64)[:3, :3]
    g = a.T @ a
    s2 = np.trace(g) / 3.0
    if not np.isfinite(s2) or s2 <= 0:
        return False
    return bool(np.max(np.abs(g - s2 * np.eye(3))) <= rtol * s2)


def normal_matrix(m3):
    """``inv(M3).T`` (normals to world space), or None when M3 is singular or not finite."""
    try:
        inv = np.linalg.inv(np.asarray(m3, dtype=np.float64)[:3, :3])
    except np.linalg.LinAlgError:
        return None
    return inv.T if np.isfinite(inv).all() else None


@dataclass(frozen=True, eq=False)
class NodeInstance:
    """A node of the default scene that instances a mesh.

    Attributes
    ----------
    node, mesh : int
        glTF node and mesh indices.
    matrix : (4, 4) float64
        The node's world matrix.
    similarity : bool
        The matrix is a rotation (or reflection) times a uniform scale: the flags hold there.
    mirrored : bool
        det < 0: a world view swaps the corners of each triangle to keep the winding.
    weights : tuple of float or None
        Morph target weights of the node (else of the mesh).
    """

    node: int
    mesh: int
    matrix: np.ndarray
    similarity: bool
    mirrored: bool
    weights: tuple | None = None


def mesh_instances(js: dict, path=None) -> list:
    """The default scene's mesh instances, in :func:`world_matrices` order.

    Raises
    ------
    BadFileError
        See :func:`world_matrices`; a node's mesh that does not exist.
    """
    nodes = js.get("nodes") or []
    meshes = js.get("meshes") if isinstance(js.get("meshes"), list) else []
    out = []
    for ni, m in world_matrices(js, path).items():
        mi = nodes[ni].get("mesh")
        if mi is None:
            continue
        if not isinstance(mi, int) or isinstance(mi, bool) or not 0 <= mi < len(meshes) or \
                not isinstance(meshes[mi], dict):
            raise BadFileError(f"mesh {mi!r} does not exist (the file has {len(meshes)})", path)
        w = nodes[ni].get("weights")
        if w is None:
            w = meshes[mi].get("weights")
        weights = tuple(float(x) for x in w) if isinstance(w, list) else None
        m3 = m[:3, :3]
        with np.errstate(all="ignore"):
            det = float(np.linalg.det(m3))
        out.append(NodeInstance(node=ni, mesh=mi, matrix=m, similarity=is_similarity(m3),
                                mirrored=det < 0, weights=weights))
    return out
