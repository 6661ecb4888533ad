"""Reading the flags of a PLY with plyfile: the face property ``normalize`` and the vertex
normals ``nx ny nz`` as stored (docs/schema.md), whatever tool wrote the file last."""

from __future__ import annotations

import json

import numpy as np

from ..errors import BadFileError
from .parts import Part, fan_triangles, tier_indices

__all__ = ["read_ply_parts", "ply_record"]

#: Header comments of the bake record: ``comment meshtool {json...}`` (split into lines).
RECORD_COMMENT = "meshtool "


def ply_record(comments) -> dict | None:
    """The bake record from a PLY's header comments (None when there is none)."""
    text = "".join(c[len(RECORD_COMMENT):] for c in comments if c.startswith(RECORD_COMMENT))
    if not text:
        return None
    try:
        rec = json.loads(text)
    except ValueError:
        return None
    return rec if isinstance(rec, dict) else None


def _read(path):
    from plyfile import PlyData, PlyParseError
    try:
        try:
            return PlyData.read(str(path), known_list_len={"face": {"vertex_indices": 3}})
        except Exception:  # noqa: BLE001 - not all triangles, or another list name
            return PlyData.read(str(path))
    except (PlyParseError, ValueError, KeyError, IndexError, EOFError) as exc:
        raise BadFileError(f"cannot read PLY ({type(exc).__name__}: "
                           f"{' '.join(str(exc).split())[:200]})", path) from None
    except OSError as exc:
        raise BadFileError(f"cannot read: {exc.strerror or exc}", path) from None


def read_ply_parts(path) -> tuple[list, dict | None]:
    """The faces of a PLY with their ``normalize`` flags, and the bake record.

    Raises
    ------
    BadFileError
        Not a PLY, no vertex or face element, no vertex normals.
    """
    ply = _read(path)
    names = [e.name for e in ply.elements]
    if "vertex" not in names or "face" not in names:
        raise BadFileError("not a mesh: no vertex and face elements", path)
    v, f = ply["vertex"].data, ply["face"].data
    vn = set(v.dtype.names or ())
    if not {"x", "y", "z"} <= vn:
        raise BadFileError("the vertex element has no x y z", path)
    if not {"nx", "ny", "nz"} <= vn:
        raise BadFileError("no vertex normals (nx ny nz): nothing to verify the flags "
                           "against", path)
    positions = np.stack([np.asarray(v[k], dtype=np.float32) for k in "xyz"], axis=1)
    normals = np.stack([np.asarray(v[k], dtype=np.float32) for k in ("nx", "ny", "nz")], axis=1)
    fn = f.dtype.names or ()
    key = "vertex_indices" if "vertex_indices" in fn else ("vertex_index" if "vertex_index" in fn
                                                           else None)
    if key is None:
        raise BadFileError("the face element has no vertex_indices", path)
    col = f[key]
    if col.dtype != object and col.ndim == 2:
        tri = np.asarray(col, dtype=np.int64).reshape(-1, col.shape[1])
        counts = np.full(len(tri), tri.shape[1], dtype=np.int64)
        flat = tri.reshape(-1)
    else:
        lists = [np.asarray(x, dtype=np.int64) for x in col]
        counts = np.array([len(x) for x in lists], dtype=np.int64)
        flat = np.concatenate(lists) if lists else np.zeros(0, np.int64)
    if flat.size and (flat.min() < 0 or flat.max() >= len(positions)):
        raise BadFileError(f"a face's vertex index is out of range [0, {len(positions)})", path)
    n = len(counts)
    if len(counts) and (counts == 3).all():
        tris, tri_face = flat.reshape(-1, 3), None
    else:
        corners, tri_face = fan_triangles(counts)
        tris = flat[corners]
    flags = np.full(n, -1, dtype=np.int8)
    if "normalize" in fn:
        val = np.asarray(f["normalize"], dtype=np.float64)
        ok = np.isfinite(val)
        flags[ok] = np.where(val[ok] == 0, 0, 1)
    record = ply_record(ply.comments)
    tiers, names = _tiers(f, fn, record, path)
    part = Part(name="face", flags=flags, tri_vertices=tris, tri_normals=tris,
                positions=positions, normals=normals, tri_face=tri_face,
                source="ply" if "normalize" in fn else "none", tiers=tiers, tier_names=names)
    return [part], record


def _tiers(f, fn, record, path):
    """(classes, method names) of the face property ``tier`` with the record's ``tiers``;
    (None, ()) without the property."""
    from ..kernels.tiers import TIER_PROPERTY
    from ..render.tiers import ply_record_methods
    if TIER_PROPERTY not in fn:
        return None, ()
    names = ply_record_methods(record, path)
    return tier_indices(f[TIER_PROPERTY], len(names)), names
