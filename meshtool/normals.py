"""Settling a mesh's normals: :func:`compute_normals` turns a RawMesh into a :class:`Mesh`.

Authored normals (the file's) are kept, made unit length, and repaired where zero or NaN;
otherwise normals are computed from the positions with libigl (area, angle or uniform
weighting), optionally split at creases. The numerics live in :mod:`meshtool.kernels.normals`.

The default policy (``normals="auto"``, ``crease_angle_deg="auto"``), the same in every
command and in the API: a file's own normals where it has usable ones; otherwise normals
computed and split at edges sharper than :data:`DEFAULT_CREASE_ANGLE_DEG` (Blender's 30 degree
auto smooth), so that a CAD part keeps its hard edges and a scan stays smooth. STL facet
normals are not vertex normals (an STL has none). glTF is the exception: its split layout
stores one normal per vertex, so a glTF primitive without NORMAL gets smooth angle-weighted
normals (no split). :class:`NormalsPolicy` is that choice as a record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Union

import numpy as np

from .asset import Asset
from .errors import BadMeshError, BadParameterError, describe_value
from .kernels.geometry import finite_rows, index_dtype, indices_within
from .mesh import Mesh

__all__ = ["compute_normals", "NORMALS_CHOICES", "NormalsPolicy", "DEFAULT_CREASE_ANGLE_DEG",
           "check_crease_angle", "effective_crease_angle"]

#: Accepted values of ``normals=``.
NORMALS_CHOICES = ("auto", "file", "area", "angle", "uniform")

#: The crease angle of the default policy for files without usable vertex normals (degrees).
DEFAULT_CREASE_ANGLE_DEG = 30.0

#: ``crease_angle_deg=``: ``"auto"`` (the default policy), None (never split) or degrees.
CreaseAngle = Union[float, None, Literal["auto"]]

#: Formats whose computed normals are never crease-split by ``"auto"`` (one normal per vertex).
_NO_AUTO_CREASE = ("gltf", "glb")


def check_crease_angle(value, name: str = "crease angle") -> "float | None | str":
    """A valid ``crease_angle_deg``: ``"auto"``, None, or a number of degrees in (0, 180].

    Strings are read as the command line writes them: ``"auto"``, ``"none"`` (never split)
    or a number.

    Raises
    ------
    BadParameterError
        Anything else (booleans, NaN, 0, negative, above 180).
    """
    if value is None or (isinstance(value, str) and value.strip().lower() == "none"):
        return None
    if isinstance(value, str):
        text = value.strip().lower()
        if text == "auto":
            return "auto"
        try:
            value = float(text)
        except ValueError:
            raise BadParameterError(f"{name} must be auto, none or a number of degrees in "
                                    f"(0, 180]; got {describe_value(value)}") from None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise BadParameterError(f"{name} must be auto, none or a number of degrees in (0, 180]; "
                                f"got {describe_value(value)}")
    deg = float(value)
    if not (math.isfinite(deg) and 0 < deg <= 180):
        hint = " (none turns the split off)" if deg == 0 else ""
        raise BadParameterError(f"{name} must be a number of degrees in (0, 180]{hint}; "
                                f"got {describe_value(value)}")
    return deg


def effective_crease_angle(crease_angle_deg, normals: str, *, has_normals: bool,
                           format: str | None = None) -> float | None:
    """The crease angle a file gets: ``"auto"`` resolved for it (None: no split).

    ``"auto"`` is :data:`DEFAULT_CREASE_ANGLE_DEG` when the normals are computed because the
    file has no usable ones (``normals="auto"``), else None: a file's own normals are kept,
    an explicit weighting (``area``, ``angle``, ``uniform``) is smooth, and glTF keeps one
    normal per vertex.
    """
    if crease_angle_deg != "auto":
        return crease_angle_deg
    if normals == "auto" and not has_normals and (format or "").lower() not in _NO_AUTO_CREASE:
        return DEFAULT_CREASE_ANGLE_DEG
    return None


@dataclass(frozen=True)
class NormalsPolicy:
    """How every command settles a file's normals (one record, one rule).

    Attributes
    ----------
    normals : {"auto", "file", "area", "angle", "uniform"}
    crease_angle_deg : "auto", None or float
        See :func:`effective_crease_angle`.
    """

    normals: str = "auto"
    crease_angle_deg: CreaseAngle = "auto"

    def __post_init__(self):
        if self.normals not in NORMALS_CHOICES:
            raise BadParameterError(f"normals must be one of {', '.join(NORMALS_CHOICES)}; "
                                    f"got {describe_value(self.normals)}")
        object.__setattr__(self, "crease_angle_deg", check_crease_angle(self.crease_angle_deg))

    def apply(self, raw) -> Mesh:
        """:func:`compute_normals` of a RawMesh with this policy."""
        return compute_normals(raw, normals=self.normals, crease_angle_deg=self.crease_angle_deg)

    def load(self, path) -> Mesh:
        """:func:`meshtool.load` of a file with this policy."""
        from .loading import load
        return load(path, normals=self.normals, crease_angle_deg=self.crease_angle_deg)

    def derived(self) -> "NormalsPolicy":
        """The policy of a level derived from the file's geometry (simplified, refined):
        no authored normals exist there, so ``file`` becomes ``auto``."""
        return NormalsPolicy("auto" if self.normals == "file" else self.normals,
                             self.crease_angle_deg)

    def describe(self) -> str:
        """In words, for reports: e.g. ``"auto, crease auto (30 deg without file normals)"``."""
        c = self.crease_angle_deg
        if c == "auto":
            crease = f"crease auto ({DEFAULT_CREASE_ANGLE_DEG:g} deg where computed for lack of normals)"
        elif c is None:
            crease = "no crease split"
        else:
            crease = f"crease {c:g} deg"
        return f"normals {self.normals}, {crease}"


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
    f = f.astype(index_dtype(f), copy=False)   # a reader's arrays as they are: no copy
    if not indices_within(f, len(v)):
        bad = int(np.count_nonzero((f < 0) | (f >= len(v))))
        raise BadMeshError(f"{bad} face vertex indices out of range [0, {len(v)})", path)
    with np.errstate(all="ignore"):
        v = v.astype(np.float64, copy=False)
    return v, f


def compute_normals(raw, *, normals: Literal["auto", "file", "area", "angle", "uniform"] = "auto",
                    crease_angle_deg: CreaseAngle = "auto") -> Mesh:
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
    crease_angle_deg : "auto", None or float in (0, 180]
        Computed normals only: split corner normals at edges whose dihedral angle exceeds
        this, as Blender's auto smooth does (:func:`meshtool.kernels.fans.fan_corner_normals`:
        corner-angle-weighted within each smooth fan, source ``"angle+crease"``);
        ``vertex_normals`` is then None. Where no vertex is split, the normals are the
        angle-weighted ones, bit for bit (source ``"angle"``). ``"auto"`` (default):
        :data:`DEFAULT_CREASE_ANGLE_DEG` where normals are computed for lack of usable file
        normals (not for glTF), else no split (:func:`effective_crease_angle`). None: never.
        An explicit angle with authored normals is ignored, with a warning (the file already
        says where its creases are).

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
    from .kernels.fans import fan_corner_normals

    path = getattr(raw, "path", None)
    if normals not in NORMALS_CHOICES:
        raise BadParameterError(
            f"normals must be one of {', '.join(NORMALS_CHOICES)}; got {describe_value(normals)}",
            path)
    try:
        crease_angle_deg = check_crease_angle(crease_angle_deg)
    except BadParameterError as exc:
        raise exc.with_path(path) from None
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
    usable = authored is not None and bool(authored_ok.any())
    auto_crease = crease_angle_deg == "auto"
    crease_angle_deg = effective_crease_angle(crease_angle_deg, normals, has_normals=usable,
                                              format=getattr(raw, "format", None))

    finite = finite_rows(v)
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

    # authored normals that are all zero or NaN are no normals (auto); `file` repairs them
    use_file = authored is not None and (normals == "file" or (normals == "auto" and usable))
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
        if crease_angle_deg is not None and not auto_crease:
            warnings.append(f"crease angle {crease_angle_deg:g} deg ignored: the file's "
                            "normals are used (pass normals='angle' to compute them)")
        corner = None                       # Mesh gathers vertex_normals[faces] when read
    else:
        if authored is not None and normals == "auto":
            warnings.append(f"the file's {len(authored)} vertex normals are all zero or NaN; "
                            "computed instead")
        weighting = "angle" if normals in ("auto", "file") else normals
        vn = kn.vertex_normals(v, f, weighting, prep=prep)
        if crease_angle_deg is None:
            source = weighting
            vertex_normals = vn
            corner = None
        else:
            # vertices that are one fan keep the smooth normal, bit for bit
            corner, split = fan_corner_normals(v, f, float(crease_angle_deg), vn, prep=prep)
            if split.any():
                source = "angle+crease"
            else:                 # nothing is sharp: the smooth normals, one per vertex
                source = "angle"
                vertex_normals = vn
                corner = None

    if len(f):
        if vertex_normals is not None:
            vbad = ~finite_rows(vertex_normals)
        else:
            vbad = np.zeros(len(v), dtype=bool)
            # three column ANDs on the kernel threads (21M faces: 0.14 s against 1.0 s)
            vbad[f[~finite_rows(corner.reshape(-1, 3)).reshape(len(f), 3)]] = True
        undefined = vbad & finite
        if undefined.any():             # only then the (F, 3) scatter of the used vertices
            used = np.zeros(len(v), dtype=bool)
            used[f.ravel()] = True
            undefined &= used
        if undefined.any():
            faces_hit = int(undefined[f].any(axis=1).sum())
            warnings.append(f"{int(undefined.sum())} vertices have no defined normal (only "
                            f"degenerate faces or cancelling face normals); the {faces_hit} "
                            "faces using them get undefined criteria and always normalize")

    del prep, valid             # the prepared positions (V, 3) go before the Mesh's areas come
    return Mesh(vertices=v, faces=f, corner_normals=corner, vertex_normals=vertex_normals,
                normals_source=source, authored_normals=authored,
                vertex_attributes=dict(getattr(raw, "vertex_attributes", None) or {}),
                face_source=getattr(raw, "face_source", None), path=path,
                format=getattr(raw, "format", None), warnings=tuple(warnings),
                asset=raw if isinstance(raw, Asset) else getattr(raw, "asset", None))
