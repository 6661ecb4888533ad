"""Per-face normalization classes for the renderers (issue 16): the record, and reading them.

A class is an index into an ordered list of methods, cheapest first and ending with
``exact`` (:func:`meshtool.kernels.tiers.check_methods`); the renderers shade each face with
its class's method (the simulator's ``tiered``, the GL backend's one program per class).
Classes come from an array (API), from a baked file, or are computed as the bake computes
them (:func:`face_tiers`):

- PLY: the face property ``tier`` (an integer, stored as any numeric PLY type), the method
  names from the bake record in the header (``comment meshtool {...}``: ``"tiers"`` at its
  top level or under ``"parameters"``, a list of names or one comma-separated string);
- glTF / GLB, split layout: each primitive's ``extras.meshtool.tier`` (a method name); the
  methods are the names in use, ordered by cost, with ``exact`` last.

Values that are not a class (NaN, out of range, not an integer) and faces of primitives
without a class get ``exact``, the safe side, as unknown flags get normalize = 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import BadFileError, BadParameterError
from ..kernels.tiers import (DEFAULT_METHODS, METHODS, TIER_PROPERTY, check_methods,
                             method_error)

__all__ = ["FaceTiers", "as_face_tiers", "face_tiers", "proven_error", "read_ply_tiers",
           "read_gltf_tiers", "read_baked_tiers", "TIER_PROPERTY", "record_methods", "ply_record_methods",
           "class_values"]


@dataclass(frozen=True, eq=False)
class FaceTiers:
    """The normalization class of every face.

    Attributes
    ----------
    tier : (F,) int8
        Index into ``methods``.
    methods : tuple of str
        Cheapest first, ending with ``exact``.
    """

    tier: np.ndarray
    methods: tuple

    @property
    def face_method(self) -> np.ndarray:
        """(F,) object array: the method name of each face."""
        return np.asarray(self.methods, dtype=object)[self.tier.astype(np.int64)]

    def shares(self, faces=None) -> dict:
        """{method: fraction of the faces (or of the given face indices, repeats counted)}."""
        t = self.tier if faces is None else self.tier[np.asarray(faces, dtype=np.int64)]
        n = max(len(t), 1)
        counts = np.bincount(t.astype(np.int64), minlength=len(self.methods))
        return {m: float(c / n) for m, c in zip(self.methods, counts)}


def as_face_tiers(tiers, n_faces: int, methods=None, *, path=None) -> FaceTiers:
    """A checked :class:`FaceTiers` from a FaceTiers or an (F,) integer array with ``methods``.

    Raises
    ------
    BadParameterError
        Wrong length, a class outside ``methods``, non-integer values, bad methods.
    """
    if isinstance(tiers, FaceTiers):
        methods, values = tiers.methods, tiers.tier
    else:
        values = tiers
    names = check_methods(DEFAULT_METHODS if methods is None else methods)
    t = np.asarray(values)
    if t.shape != (n_faces,):
        raise BadParameterError(f"tiers must have shape ({n_faces},), got {t.shape}", path)
    if t.dtype.kind not in "iu" and not (t.dtype.kind == "f" and np.all(np.isfinite(t))
                                         and np.all(t == np.rint(t))):
        raise BadParameterError("tiers must be integer class indices", path)
    if t.size and (t.min() < 0 or t.max() >= len(names)):
        raise BadParameterError(
            f"tiers must be class indices 0..{len(names) - 1} into {', '.join(names)}", path)
    return FaceTiers(tier=np.ascontiguousarray(t, dtype=np.int8), methods=names)


def face_tiers(mesh, *, scene=None, threshold: float | None = None,
               methods=DEFAULT_METHODS, criterion: str = "bound") -> FaceTiers:
    """The classes of ``mesh`` exactly as a bake with ``tiers=methods`` decides them
    (:func:`meshtool.bake.bake`, whose :func:`meshtool.bake.core.decide_tiers` is the one
    place classes are decided): ``none`` where the flags of ``criterion`` at ``threshold``
    (default the scene's, else 0.005) say skip, elsewhere the cheapest method whose proven
    diffuse error (and specular error, where a highlight is possible) fits the budget;
    degenerate and undefined faces get ``exact``.
    """
    from ..bake import bake
    from ..scene import as_scene

    r = bake(mesh, criterion=criterion, threshold=threshold, scene=as_scene(scene),
             tiers=check_methods(methods))
    return FaceTiers(tier=r.tier, methods=r.tier_methods)


def proven_error(tiers: FaceTiers, bound, excess=None) -> np.ndarray:
    """(F,) float64: each face's proven worst relative diffuse error under its class's method
    (:func:`meshtool.kernels.tiers.method_error` of the face's bound and excess)."""
    b = np.asarray(bound, np.float64)
    out = np.zeros(len(b))
    for k, name in enumerate(tiers.methods):
        sel = tiers.tier == k
        if sel.any():
            ex = None if excess is None else np.asarray(excess, np.float64)[sel]
            out[sel] = method_error(name, b[sel], ex)
    return out


def class_values(values, n_methods) -> np.ndarray:
    """Stored class values as (n,) int8; anything that is not a class gets the last (exact)."""
    v = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(v) & (v == np.rint(v)) & (v >= 0) & (v < n_methods)
    out = np.full(v.shape, n_methods - 1, dtype=np.int8)
    out[ok] = v[ok].astype(np.int8)
    return out


def record_methods(record):
    """The method list of a bake record (``tiers`` at the top level or in ``parameters``)."""
    if not isinstance(record, dict):
        return None
    for rec in (record, record.get("parameters")):
        names = rec.get("tiers") if isinstance(rec, dict) else None
        if isinstance(names, str):
            names = [x.strip() for x in names.split(",") if x.strip()]
        if isinstance(names, (list, tuple)) and names:
            return names
    return None


def read_ply_tiers(path, ply=None) -> FaceTiers | None:
    """The ``tier`` face property of a baked PLY with its methods, or None without it.

    Parameters
    ----------
    path : PLY file
    ply : plyfile.PlyData, optional (already read)

    Raises
    ------
    BadFileError
        The PLY cannot be parsed, or has ``tier`` but no valid method list in its record.
    """
    from ..io.ply_write import read_ply_record
    from .flags import ply_header_mentions, read_ply

    p = Path(path)
    if p.suffix.lower() != ".ply":
        return None
    if ply is None:
        if not ply_header_mentions(p, TIER_PROPERTY):
            return None
        ply = read_ply(p)
    if "face" not in ply or TIER_PROPERTY not in ply["face"].data.dtype.names:
        return None
    names = ply_record_methods(read_ply_record(p), p)
    return FaceTiers(tier=class_values(ply["face"][TIER_PROPERTY], len(names)), methods=names)


def ply_record_methods(record, path) -> tuple:
    """The checked method names of a PLY's bake record, for its ``tier`` property.

    Raises
    ------
    BadFileError
        The record names no methods, or invalid ones.
    """
    names = record_methods(record)
    if names is None:
        raise BadFileError("the PLY has a 'tier' face property but its meshtool record names "
                           "no methods ('tiers')", path)
    try:
        return check_methods(names)
    except BadParameterError as exc:
        raise BadFileError(f"the PLY's tier methods are invalid: {exc}", path) from None


def _gltf_tier_names(path) -> dict:
    """{(mesh index, primitive index): method name} of the split primitives with a tier."""
    from .flags import gltf_primitive_extras

    out = {}
    for key, (mt, _prim) in gltf_primitive_extras(path).items():
        name = mt.get(TIER_PROPERTY)
        if name is None:
            continue
        if not isinstance(name, str) or name not in METHODS:
            raise BadFileError(f"mesh {key[0]} primitive {key[1]}: extras.meshtool.tier must be "
                               f"one of {', '.join(METHODS)}, got {name!r}", path)
        out[key] = name
    return out


def gltf_tier_methods(names) -> tuple:
    """The ordered methods of the tier names in use: by cost, ``exact`` always last."""
    return tuple(sorted(set(names) | {"exact"}, key=lambda m: METHODS[m].cost))


def read_gltf_tiers(path, mesh) -> FaceTiers | None:
    """Classes of a split glTF baked with tiers, in ``mesh``'s face order, or None.

    Each face's primitive (``mesh.face_source``) gives its class, by the primitive's
    ``extras.meshtool.tier``; faces of primitives without one get ``exact``.

    Raises
    ------
    BadFileError
        A tier that is not a method name.
    """
    table = _gltf_tier_names(path)
    src = getattr(mesh, "face_source", None)
    if not table or src is None:
        return None
    names = gltf_tier_methods(table.values())
    fm = np.asarray(src.face_mesh, dtype=np.int64)
    fp = np.asarray(src.face_primitive, dtype=np.int64)
    tier = np.full(len(fm), len(names) - 1, dtype=np.int8)
    for (mi, pi), name in table.items():
        tier[(fm == mi) & (fp == pi)] = names.index(name)
    return FaceTiers(tier=tier, methods=names)


def read_baked_tiers(path, mesh) -> FaceTiers | None:
    """The classes baked into a PLY or split glTF (:func:`read_ply_tiers`,
    :func:`read_gltf_tiers`), checked against ``mesh``'s face count; None without classes.

    Raises
    ------
    BadFileError
        Unreadable classes, or a count that is not the mesh's.
    """
    p = Path(path)
    t = read_ply_tiers(p) if p.suffix.lower() == ".ply" else read_gltf_tiers(p, mesh)
    if t is not None and len(t.tier) != mesh.n_faces:
        raise BadFileError(f"tier property has {len(t.tier)} values for {mesh.n_faces} faces", p)
    return t
