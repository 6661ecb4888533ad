"""Settling a mesh's normals: :func:`compute_normals` turns a RawMesh into a :class:`Mesh`.

Authored normals (the file's) are kept, made unit length, and repaired where zero or NaN;
otherwise normals are computed from the positions with libigl (area, angle or uniform
weighting), optionally split at creases. The numerics live in :mod:`meshtool.kernels.normals`.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from .asset import Asset
from .errors import BadMeshError, BadParameterError
from .mesh import Mesh

__all__ = ["compute_normals", "NORMALS_CHOICES"]

#: Accepted values of ``normals=``.
NORMALS_CHOICES = ("auto", "file", "area", "angle", "uniform")


def _check_raw(raw):
    path = getattr(raw, "path", None)
    v = np.asarray(raw.vertices)
    f = np.asarray(raw.faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise BadMeshError(f"vertices must have shape (V, 3), got {v.shape}", path)
    if f.size == 0:
        f = f.reshape(0, 3)
    if f.ndim != 2 or f.shape[1] != 3:
        raise BadMeshError(f"faces must have shape (F, 3), got {f.shape}", path)
    if f.dtype.kind not in "iu":
        raise BadMeshError(f"face indices must be integers, got {f.dtype}", path)
    f = f.astype(np.int64, copy=False)   # a reader's arrays are used as they are: no copy
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        bad = int(np.count_nonzero((f < 0) | (f >= len(v))))
        raise BadMeshError(f"{bad} face vertex indices out of range [0, {len(v)})", path)
    with np.errstate(all="ignore"):
        v = v.astype(np.float64, copy=False)
    return v, f


def compute_normals(raw, *, normals: Literal["auto", "file", "area", "angle", "uniform"] = "auto",
                    crease_angle_deg: float | None = None) -> Mesh:
    """Per-corner normals for a mesh as read (:class:`~meshtool.io.base.RawMesh`).

    Parameters
    ----------
    raw : RawMesh
        ``vertices`` (V, 3), ``faces`` (F, 3), ``normals`` (V, 3) or None, ``path``, ...
    normals : {"auto", "file", "area", "angle", "uniform"}
        ``auto``: the file's normals when it has some, else computed with angle weighting.
        ``file``: the file's normals, an error when it has none. ``area`` / ``angle`` /
        ``uniform``: computed with that weighting (libigl), whatever the file holds.
        Authored normals are made unit length; those that are zero or NaN are computed with
        angle weighting, and a warning says how many (source ``"file+angle"``).
    crease_angle_deg : float in (0, 180], optional
        Computed normals only: split corner normals at edges whose dihedral angle exceeds
        this, as ``igl.per_corner_normals`` does (area-weighted within each smooth fan, source
        ``"area+crease"``); ``vertex_normals`` is then None. With authored normals it is
        ignored, with a warning (the file already says where its creases are).

    Returns
    -------
    Mesh
        ``corner_normals`` (F, 3, 3) float64 unit, except at corners of vertices that have no
        defined normal (isolated in the sense of no valid incident face, a non-finite
        position, or cancelling face normals): NaN there, so that face's criteria are +inf
        and it normalizes. Degenerate faces take the normals of their vertices.

    Raises
    ------
    BadParameterError
        An unknown ``normals`` choice or a crease angle outside (0, 180].
    BadMeshError
        Bad shapes or indices, or ``normals="file"`` on a file without normals.
    """
    from .kernels import normals as kn

    path = getattr(raw, "path", None)
    if normals not in NORMALS_CHOICES:
        raise BadParameterError(
            f"normals must be one of {', '.join(NORMALS_CHOICES)}; got {normals!r}", path)
    if crease_angle_deg is not None:
        try:
            ok = math.isfinite(float(crease_angle_deg)) and 0 < float(crease_angle_deg) <= 180
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise BadParameterError(
                f"crease angle must be a number of degrees in (0, 180]; got {crease_angle_deg!r}",
                path)
    v, f = _check_raw(raw)
    warnings = list(getattr(raw, "warnings", None) or [])

    # the file's normals, made unit (NaN where zero / NaN / infinite)
    authored = None
    authored_ok = None
    if raw.normals is not None:
        n = np.asarray(raw.normals)
        if n.shape != v.shape:
            raise BadMeshError(f"vertex normals must have shape {v.shape}, got {n.shape}", path)
        authored, authored_ok = kn.unit_rows(n)
        with np.errstate(all="ignore"):
            length = np.sqrt(np.einsum("ij,ij->i", n.astype(np.float64), n.astype(np.float64)))
        n_off = int(np.count_nonzero(authored_ok & ~(np.abs(length - 1) <= 1e-2)))
        if n_off:   # more than quantization (int8: < 0.7 %) can explain
            warnings.append(f"{n_off} authored normals were not unit length (off by more "
                            "than 1 %); made unit")
    if normals == "file" and authored is None:
        raise BadMeshError("the file has no vertex normals (normals='file')", path)

    finite = np.isfinite(v).all(axis=1)
    if not finite.all():
        touching = int((~finite[f]).any(axis=1).sum()) if len(f) else 0
        warnings.append(f"{int((~finite).sum())} vertices have non-finite coordinates; the "
                        f"{touching} faces using them are degenerate and always normalize")
    prep = kn.prepare(v, f)
    valid = prep.valid
    n_degenerate = int((~valid).sum())
    if n_degenerate:
        warnings.append(f"{n_degenerate} degenerate faces (zero area, repeated vertex or "
                        "non-finite position): corners take their vertices' normals, "
                        "the faces always normalize")

    use_file = authored is not None and normals in ("auto", "file")
    vertex_normals = None
    if use_file:
        source = "file"
        vertex_normals = authored.copy()
        bad = ~authored_ok
        if bad.any():
            angle = kn.vertex_normals(v, f, "angle", prep=prep)
            vertex_normals[bad] = angle[bad]
            source = "file+angle"
            warnings.append(f"{int(bad.sum())} authored normals were zero or NaN; "
                            "computed with angle weighting")
        if crease_angle_deg is not None:
            warnings.append(f"crease angle {crease_angle_deg:g} deg ignored: the file's "
                            "normals are used (pass normals='angle' to compute them)")
        corner = None                       # Mesh gathers vertex_normals[faces] when read
    else:
        weighting = "angle" if normals in ("auto", "file") else normals
        vn = kn.vertex_normals(v, f, weighting, prep=prep)
        if crease_angle_deg is None:
            source = weighting
            vertex_normals = vn
            corner = None
        else:
            source = "area+crease"
            corner = kn.crease_corner_normals(v, f, float(crease_angle_deg),
                                              fallback_vertex_normals=vn, prep=prep)

    if len(f):
        used = np.zeros(len(v), dtype=bool)
        used[f.ravel()] = True
        vbad = np.zeros(len(v), dtype=bool)
        if vertex_normals is not None:
            vbad = ~np.isfinite(vertex_normals).all(axis=1)
        else:
            cbad = ~np.isfinite(corner).all(axis=2)
            vbad[f[cbad]] = True
        undefined = used & vbad & finite
        if undefined.any():
            faces_hit = int(undefined[f].any(axis=1).sum())
            warnings.append(f"{int(undefined.sum())} vertices have no defined normal (only "
                            f"degenerate faces or cancelling face normals); the {faces_hit} "
                            "faces using them get undefined criteria and always normalize")

    return Mesh(vertices=v, faces=f, corner_normals=corner, vertex_normals=vertex_normals,
                normals_source=source, authored_normals=authored,
                vertex_attributes=dict(getattr(raw, "vertex_attributes", None) or {}),
                face_source=getattr(raw, "face_source", None), path=path,
                format=getattr(raw, "format", None), warnings=tuple(warnings),
                asset=raw if isinstance(raw, Asset) else getattr(raw, "asset", None))
