"""Reading a mesh for rendering (glTF in world space) and the baked ``normalize`` flags of a
PLY or glTF file (through the one glTF layer, :mod:`meshtool.gltf`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import BadFileError, MeshtoolError
from ..gltf import read_accessor, read_document, read_json

__all__ = ["read_baked_flags", "read_gltf_flags", "load_for_render", "load_mesh", "read_ply",
           "flag_values", "bake_for_render", "gltf_primitive_extras", "ply_header_mentions"]


def load_mesh(path, *, normals: str = "auto", crease_angle_deg="auto"):
    """:func:`meshtool.load` with the normals policy of every command, a glTF scene expanded to
    world space (:func:`meshtool.loading.world_mesh`): what a renderer draws. Imported here, so
    that this module stays cheap to import.

    Raises
    ------
    MeshtoolError
        The file cannot be read.
    """
    from ..loading import load, world_mesh
    return world_mesh(load(path, normals=normals, crease_angle_deg=crease_angle_deg),
                      normals=normals, crease_angle_deg=crease_angle_deg)


def bake_for_render(path, *, normals: str = "auto", crease_angle_deg="auto",
                    criterion: str = "eta", threshold: float = 0.005, scene=None):
    """The flags ``meshtool bake`` writes for a file, on the mesh a renderer draws.

    The flags are decided once, by :func:`meshtool.bake.bake`, per canonical face (a glTF's
    mesh-space faces, over every instance); each world face of :func:`load_mesh` takes its
    canonical face's flag.

    Returns
    -------
    (Mesh, (Fw,) bool, (F,) bool)
        The world mesh, the flags of its faces, and the bake's flags (canonical faces: what
        :func:`meshtool.guard.flags_digest` of the bake is taken of).
    """
    from ..asset import world_view
    from ..bake import bake
    from ..loading import load, world_mesh
    mesh = load(path, normals=normals, crease_angle_deg=crease_angle_deg)
    result = bake(mesh, criterion=criterion, threshold=threshold, scene=scene)
    canonical = np.asarray(result.normalize, dtype=bool)
    world = world_mesh(mesh, normals=normals, crease_angle_deg=crease_angle_deg)
    if world is mesh:
        return mesh, canonical, canonical
    return world, canonical[world_view(mesh.asset, morph=False).face_canonical], canonical


def read_baked_flags(path) -> np.ndarray | None:
    """The ``normalize`` face property of a baked PLY (SCHEMA.md) as (F,) bool, or None.

    Returns None when the file is not a PLY or has no ``normalize`` face property. Values
    other than 0 and 1 (and NaN) count as 1, the safe side.

    Raises
    ------
    BadFileError
        The PLY cannot be parsed.
    """
    p = Path(path)
    if p.suffix.lower() != ".ply" or not ply_header_mentions(p, "normalize"):
        return None
    ply = read_ply(p)
    if "face" not in ply or "normalize" not in ply["face"].data.dtype.names:
        return None
    return flag_values(ply["face"]["normalize"])


def ply_header_mentions(path, word: str) -> bool:
    """Whether a PLY's header (its first 64 KiB, up to ``end_header``) contains ``word``: a
    cheap test before parsing the file for a property.

    Raises
    ------
    BadFileError
        The file cannot be read.
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(65536)
    except OSError as exc:
        raise BadFileError(f"cannot read file: {exc.strerror or exc}", path) from exc
    end = head.find(b"end_header")
    return end >= 0 and word.encode("ascii") in head[:end]


def read_ply(path):
    """A PLY as plyfile reads it (the fast fixed-length triangle list first).

    Raises
    ------
    BadFileError
        The PLY cannot be parsed.
    """
    from plyfile import PlyData
    try:
        return PlyData.read(str(path), known_list_len={"face": {"vertex_indices": 3}})
    except Exception:  # noqa: BLE001 - not all triangles: the generic list reader
        try:
            return PlyData.read(str(path))
        except Exception as exc:  # noqa: BLE001 - plyfile raises many types
            raise BadFileError(f"cannot parse PLY: {exc}", path) from exc


def flag_values(values) -> np.ndarray:
    """Stored ``normalize`` values as (n,) bool: 0 is False, anything else (1, NaN, other
    values) True, the safe side."""
    return ~(np.asarray(values, dtype=np.float64) == 0.0)


def _gltf_primitive_flags(path, *, values: bool = False) -> dict:
    """{(mesh index, primitive index): flag} of a baked glTF ({} when none).

    Split layout: the flag is the primitive's ``extras.meshtool.normalize`` (bool). Portable
    layout: with ``values=True``, the (n,) bool per local face read from the unwelded
    ``_NORMALIZE`` vertex attribute (one value per corner, the first corner's is used), else
    True as a placeholder.
    """
    p = Path(path)
    table = {}
    src = None
    for (mi, pi), (mt, prim) in gltf_primitive_extras(p).items():
        flag = mt.get("normalize")
        acc = (prim.get("attributes") or {}).get("_NORMALIZE")
        if isinstance(flag, bool):
            table[(mi, pi)] = flag
        elif mt.get("layout") == "portable" and isinstance(acc, int):
            if not values:
                table[(mi, pi)] = True
                continue
            src = read_document(p) if src is None else src
            v = np.asarray(read_accessor(src, acc), dtype=np.float64).reshape(-1)
            table[(mi, pi)] = flag_values(v[0::3])
    return table


def gltf_primitive_extras(path) -> dict:
    """{(mesh index, primitive index): (extras.meshtool dict, primitive JSON)} of the
    primitives of a glTF / GLB that carry ``extras.meshtool`` ({} for other files)."""
    p = Path(path)
    if p.suffix.lower() not in (".gltf", ".glb"):
        return {}
    doc = read_json(p)
    out = {}
    for mi, m in enumerate(doc.get("meshes") or []):
        prims = m.get("primitives") if isinstance(m, dict) else None
        for pi, prim in enumerate(prims or []):
            ex = prim.get("extras") if isinstance(prim, dict) else None
            mt = ex.get("meshtool") if isinstance(ex, dict) else None
            if isinstance(mt, dict):
                out[(mi, pi)] = (mt, prim)
    return out


def read_gltf_flags(path, mesh) -> np.ndarray | None:
    """Flags of a glTF baked by meshtool, (F,) bool in ``mesh``'s face order, or None.

    Split layout: every primitive carries ``extras.meshtool.normalize`` (SCHEMA.md) and the
    face's primitive (``mesh.face_source``) gives its flag. Portable layout: the unwelded
    ``_NORMALIZE`` vertex attribute, per local face. None when the file is not a meshtool
    bake; faces of primitives without flags count as normalize = 1.
    """
    src = getattr(mesh, "face_source", None)
    table = _gltf_primitive_flags(path, values=True)
    if not table or src is None:
        return None
    fm = np.asarray(src.face_mesh, dtype=np.int64)
    fp = np.asarray(src.face_primitive, dtype=np.int64)
    fl = np.asarray(src.face_local, dtype=np.int64)
    flags = np.ones(len(fm), dtype=bool)
    for (mi, pi), flag in table.items():
        sel = (fm == mi) & (fp == pi)
        if isinstance(flag, np.ndarray):
            local = fl[sel]
            ok = (local >= 0) & (local < len(flag))
            vals = np.ones(len(local), dtype=bool)          # unknown -> normalize
            vals[ok] = flag[local[ok]]
            flags[sel] = vals
        elif not flag:
            flags[sel] = False
    return flags


def load_for_render(path, *, normals: str = "auto", crease_angle_deg="auto"):
    """Load a mesh with :func:`meshtool.load`, and the flags baked into it, if any.

    With baked flags (a PLY with a ``normalize`` face property, or a glTF in the "split"
    layout) the file's normals are used (``normals="file"``): the flags are valid only for the
    normals they were baked from. Returns ``(mesh, flags or None)``.
    """
    flags = read_baked_flags(path)
    if flags is not None:
        mesh = load_mesh(path, normals="file")
        if len(flags) != mesh.n_faces:
            raise MeshtoolError(
                f"normalize property has {len(flags)} values for {mesh.n_faces} faces", path)
        return mesh, flags
    if _gltf_primitive_flags(path):
        mesh = load_mesh(path, normals="file")
        return mesh, read_gltf_flags(path, mesh)
    return load_mesh(path, normals=normals, crease_angle_deg=crease_angle_deg), None
