"""What the OpenUSD writer takes: a plain tree of transforms and meshes with per-face flags.

The records here are the whole interface of :func:`meshtool.io.usd_write.write_usd`; they do
not depend on :class:`~meshtool.mesh.Mesh` or the bake (``meshtool.usd_export`` builds them
from those), and nothing here imports ``pxr``. docs/schema.md (section "OpenUSD") says how
each field is written.

::

    StageInput(name, children=(UsdXform | UsdMesh, ...), materials=(UsdMaterial, ...),
               record={...}, up_axis="Y", meters_per_unit=1.0, dropped=(...))
    UsdXform(name, matrix (4, 4), children=(UsdXform | UsdMesh, ...))
    UsdMesh(name, points (V, 3), face_vertex_counts (F,), face_vertex_indices (sum counts,),
            normals (V, 3) | (C, 3) | None, face_eta, face_bound, face_normalize (F,), ...,
            primvars=(UsdPrimvar, ...), material / face_material, record={...})

Matrices are in the column-vector convention of numpy and glTF (``p_parent = M @ p``); the
writer transposes them into USD's row-vector ``Gf.Matrix4d``.

:func:`geometry_checksum` is the checksum of a mesh's stored geometry that the writer records
and that ``meshtool verify`` can recompute from any reader's arrays.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Literal, Union

import numpy as np

from ..errors import BadMeshError, BadParameterError

__all__ = ["StageInput", "UsdXform", "UsdMesh", "UsdPrimvar", "UsdMaterial", "UsdTexture",
           "Interpolation", "geometry_checksum", "interpolation_of", "CHECKSUM_PREFIX"]

Interpolation = Literal["constant", "uniform", "vertex", "faceVarying"]
_INTERPOLATIONS = ("constant", "uniform", "vertex", "faceVarying")
_ROLES = (None, "texcoord", "color", "normal", "vector", "point")
_WRAPS = ("repeat", "clamp", "mirror", "black", "useMetadata")

#: Prefix of :func:`geometry_checksum` values (the algorithm and what it covers, versioned).
CHECKSUM_PREFIX = "sha256:meshtool-usd-geometry-1:"


def _frozen(a, dtype=None, what="array"):
    try:
        a = np.ascontiguousarray(a, dtype=dtype)
    except (TypeError, ValueError) as err:
        raise BadMeshError(f"{what} cannot be read as {dtype or 'an array'} ({err})") from None
    a.setflags(write=False)
    return a


def interpolation_of(n_values: int, *, n_points: int, n_faces: int, n_corners: int):
    """The interpolation whose element count is ``n_values`` (None when none is).

    A mesh whose counts coincide (e.g. V == F) is ambiguous here: give the interpolation
    explicitly (:class:`UsdPrimvar` does).
    """
    for name, n in (("vertex", n_points), ("faceVarying", n_corners), ("uniform", n_faces),
                    ("constant", 1)):
        if n_values == n:
            return name
    return None


@dataclass(frozen=True, eq=False)
class UsdPrimvar:
    """One primvar of a mesh (``primvars:NAME``).

    Attributes
    ----------
    name : str
        Without the ``primvars:`` prefix, e.g. ``"st"``, ``"displayColor"``, ``"COLOR_1"``;
        namespaces are written as they are (``"meshtool:eta"``).
    values : (N,) or (N, k) array
        N is 1 (constant), F (uniform), V (vertex) or the corner count (faceVarying); k from 1
        to 4 (float, int or unsigned); wider rows are written with ``elementSize`` k.
    interpolation : {"constant", "uniform", "vertex", "faceVarying"}
    role : {None, "texcoord", "color", "normal", "vector", "point"}
        Gives the USD value type: ``texCoord2f``, ``color3f`` ... (floats only).
    """

    name: str
    values: np.ndarray
    interpolation: Interpolation
    role: str | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or self.name.startswith("primvars:"):
            raise BadParameterError(f"primvar name must be a non-empty string without the "
                                    f"'primvars:' prefix, got {self.name!r}")
        if self.interpolation not in _INTERPOLATIONS:
            raise BadParameterError(f"primvar {self.name}: interpolation {self.interpolation!r}"
                                    f" is not one of {', '.join(_INTERPOLATIONS)}")
        if self.role not in _ROLES:
            raise BadParameterError(f"primvar {self.name}: unknown role {self.role!r}")
        v = _frozen(self.values, what=f"primvar {self.name}")
        if v.ndim not in (1, 2) or v.dtype.kind not in "biuf":
            raise BadMeshError(f"primvar {self.name}: values must be a 1-D or 2-D numeric "
                               f"array, got shape {v.shape} of {v.dtype}")
        if self.role is not None and (v.dtype.kind != "f" or v.ndim != 2 or
                                      not 2 <= v.shape[1] <= 4):
            raise BadMeshError(f"primvar {self.name}: role {self.role} needs (N, 2..4) floats, "
                               f"got shape {v.shape} of {v.dtype}")
        object.__setattr__(self, "values", v)


@dataclass(frozen=True)
class UsdTexture:
    """An image file a material reads (copied next to the output, referenced relatively).

    Attributes
    ----------
    file_name : str
        Path of the copy relative to the output's folder (``"chair_label.png"``,
        ``"textures/a.png"``); forward slashes, no ``..``.
    source : str or None
        The image file to copy (read only when the output is written).
    data : bytes or None
        Or the image's bytes (an image embedded in a GLB).
    st : str
        The texture-coordinate primvar that maps it (``"st"``, ``"st1"``, ...).
    wrap_s, wrap_t : {"repeat", "clamp", "mirror", "black", "useMetadata"}
    scale : (4,) float
        Multiplies the texel (UsdUVTexture ``inputs:scale``): glTF's base colour factor.
    source_color_space : {"sRGB", "raw", "auto"}
    """

    file_name: str
    source: str | None = None
    data: bytes | None = None
    st: str = "st"
    wrap_s: str = "repeat"
    wrap_t: str = "repeat"
    scale: tuple = (1.0, 1.0, 1.0, 1.0)
    source_color_space: str = "sRGB"

    def __post_init__(self):
        name = str(self.file_name).replace("\\", "/")
        parts = [p for p in name.split("/") if p != "."]     # "./a.png" is "a.png"
        name = "/".join(parts)
        if not name or str(self.file_name).startswith("/") or ".." in parts or "" in parts:
            raise BadParameterError(f"texture file name {self.file_name!r} must be a relative "
                                    "path inside the output folder")
        object.__setattr__(self, "file_name", name)
        if (self.source is None) == (self.data is None):
            raise BadParameterError(f"texture {name}: give exactly one of source and data")
        for w in (self.wrap_s, self.wrap_t):
            if w not in _WRAPS:
                raise BadParameterError(f"texture {name}: wrap mode {w!r} is not one of "
                                        + ", ".join(_WRAPS))
        scale = tuple(float(x) for x in self.scale)
        if len(scale) != 4:
            raise BadParameterError(f"texture {name}: scale needs 4 numbers")
        object.__setattr__(self, "scale", scale)
        if self.source_color_space not in ("sRGB", "raw", "auto"):
            raise BadParameterError(f"texture {name}: source colour space "
                                    f"{self.source_color_space!r} is not sRGB, raw or auto")


@dataclass(frozen=True)
class UsdMaterial:
    """A UsdPreviewSurface material.

    Attributes
    ----------
    name : str
        Shown name (the prim name is made a valid, unique identifier from it).
    diffuse_color : (3,) float
        Linear RGB (glTF ``baseColorFactor`` rgb).
    opacity : float
    roughness, metallic : float
    diffuse_texture : UsdTexture or None
        Feeds ``diffuseColor`` (rgb times its ``scale``) through a UsdUVTexture and a
        UsdPrimvarReader_float2 of its ``st`` primvar.
    """

    name: str
    diffuse_color: tuple = (0.8, 0.8, 0.8)
    opacity: float = 1.0
    roughness: float = 1.0
    metallic: float = 0.0
    diffuse_texture: UsdTexture | None = None

    def __post_init__(self):
        c = tuple(float(x) for x in self.diffuse_color)
        if len(c) != 3:
            raise BadParameterError(f"material {self.name}: diffuse_color needs 3 numbers")
        object.__setattr__(self, "diffuse_color", c)
        for k in ("opacity", "roughness", "metallic"):
            object.__setattr__(self, k, float(getattr(self, k)))


@dataclass(frozen=True, eq=False)
class UsdMesh:
    """One UsdGeom.Mesh with its flags.

    Attributes
    ----------
    name : str
        Shown name (prim name made a valid, unique identifier from it).
    points : (V, 3) float
        Written as float32 (``point3f[]``).
    face_vertex_counts : (F,) int
        Corners per face, in file order (3 for triangles).
    face_vertex_indices : (C,) int
        ``C = face_vertex_counts.sum()`` point indices, face after face, in [0, V).
    normals : (V, 3) or (C, 3) float, or None
        Written as float32 as given (not made unit): ``vertex`` interpolation for V rows,
        ``faceVarying`` for C rows (e.g. crease-split corner normals). These must be the
        normals the flags were computed from.
    normals_interpolation : {"vertex", "faceVarying"} or None
        Needed only when V == C; otherwise derived from the row count.
    face_eta, face_bound : (F,) float
        ``uniform`` float primvars ``meshtool:eta`` and ``meshtool:bound`` (+inf kept).
    face_normalize : (F,) bool
        ``uniform`` int primvar ``meshtool:normalize`` (1 = renormalize) and the GeomSubset
        family ``meshtool:normalize`` (``partition``: subsets ``normalize`` and ``skip``).
    face_highlight : (F,) bool, optional
        ``uniform`` int primvar ``meshtool:highlight``.
    face_tier : (F,) int, optional
        ``uniform`` int primvar ``meshtool:tier`` and the partition ``meshtool:tier`` with one
        subset per name of ``tier_names`` (class k = ``tier_names[k]``).
    tier_names : tuple of str
    primvars : tuple of UsdPrimvar
        UVs, colours and any other arrays.
    material : int or None
        Index into ``StageInput.materials`` bound to the whole mesh.
    face_material : (F,) int, optional
        Per face an index into ``StageInput.materials`` (-1: none): a ``materialBind``
        GeomSubset per material, each bound to it. Overrides ``material``.
    double_sided : bool
    record : dict
        JSON-able per-mesh record (``customData["meshtool"]``, the checksum added).
    """

    name: str
    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    normals: np.ndarray | None
    face_eta: np.ndarray
    face_bound: np.ndarray
    face_normalize: np.ndarray
    normals_interpolation: str | None = None
    face_highlight: np.ndarray | None = None
    face_tier: np.ndarray | None = None
    tier_names: tuple = ()
    primvars: tuple = ()
    material: int | None = None
    face_material: np.ndarray | None = None
    double_sided: bool = False
    record: dict = field(default_factory=dict)

    def __post_init__(self):
        where = f"mesh {self.name!r}"
        pts = _frozen(self.points, np.float64, f"{where} points")
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise BadMeshError(f"{where}: points must have shape (V, 3), got {pts.shape}")
        counts = _frozen(self.face_vertex_counts, np.int64, f"{where} face_vertex_counts")
        idx = _frozen(self.face_vertex_indices, np.int64, f"{where} face_vertex_indices")
        if counts.ndim != 1 or idx.ndim != 1:
            raise BadMeshError(f"{where}: face vertex counts and indices must be 1-D")
        if counts.size and counts.min() < 3:
            raise BadMeshError(f"{where}: {int(np.count_nonzero(counts < 3))} faces have fewer "
                               "than 3 corners")
        n_corners = int(counts.sum())
        if n_corners != len(idx):
            raise BadMeshError(f"{where}: face vertex counts add up to {n_corners}, but there "
                               f"are {len(idx)} face vertex indices")
        if idx.size and (idx.min() < 0 or idx.max() >= len(pts)):
            bad = int(np.count_nonzero((idx < 0) | (idx >= len(pts))))
            raise BadMeshError(f"{where}: {bad} face vertex indices out of range "
                               f"[0, {len(pts)})")
        if len(pts) > np.iinfo(np.int32).max or n_corners > np.iinfo(np.int32).max:
            raise BadMeshError(f"{where}: {len(pts)} points and {n_corners} corners do not fit "
                               "USD's 32-bit face vertex indices")
        n_faces = len(counts)
        for name, a in (("points", pts), ("face_vertex_counts", counts),
                        ("face_vertex_indices", idx)):
            object.__setattr__(self, name, a)
        if self.normals is not None:
            nrm = _frozen(self.normals, np.float64, f"{where} normals")
            interp = self.normals_interpolation or interpolation_of(
                len(nrm), n_points=len(pts), n_faces=-1, n_corners=n_corners)
            want = {"vertex": len(pts), "faceVarying": n_corners}.get(interp)
            if nrm.ndim != 2 or nrm.shape[1] != 3 or want != len(nrm):
                raise BadMeshError(f"{where}: normals must be (V, 3) = ({len(pts)}, 3) per "
                                   f"vertex or (C, 3) = ({n_corners}, 3) per corner, got "
                                   f"{nrm.shape}" + (f" for {interp}" if interp else ""))
            object.__setattr__(self, "normals", nrm)
            object.__setattr__(self, "normals_interpolation", interp)
        elif self.normals_interpolation is not None:
            raise BadParameterError(f"{where}: normals_interpolation given without normals")
        for name, dt in (("face_eta", np.float64), ("face_bound", np.float64),
                         ("face_normalize", bool), ("face_highlight", bool),
                         ("face_tier", np.int64), ("face_material", np.int64)):
            a = getattr(self, name)
            if a is None:
                continue
            raw = np.asarray(a)
            if dt is bool and raw.dtype.kind == "f" and not np.isin(raw, (0.0, 1.0)).all():
                raise BadMeshError(f"{where}: {name} must hold only 0 and 1 (no NaN)")
            a = _frozen(raw, dt, f"{where} {name}")
            if a.shape != (n_faces,):
                raise BadMeshError(f"{where}: {name} must have shape ({n_faces},), got "
                                   f"{a.shape}")
            object.__setattr__(self, name, a)
        if self.face_tier is not None:
            names = tuple(str(n) for n in self.tier_names)
            if self.face_tier.size and (self.face_tier.min() < 0 or
                                        self.face_tier.max() >= len(names)):
                raise BadMeshError(f"{where}: face_tier values must index tier_names "
                                   f"({len(names)} names)")
            object.__setattr__(self, "tier_names", names)
        pvs = tuple(self.primvars)
        seen = set()
        for pv in pvs:
            if not isinstance(pv, UsdPrimvar):
                raise BadParameterError(f"{where}: primvars must be UsdPrimvar records")
            if pv.name in seen or pv.name.startswith("meshtool:") or pv.name == "normals":
                raise BadParameterError(f"{where}: primvar name {pv.name!r} is repeated or "
                                        "reserved (meshtool:*, normals)")
            seen.add(pv.name)
            n = {"constant": 1, "uniform": n_faces, "vertex": len(pts),
                 "faceVarying": n_corners}[pv.interpolation]
            if len(pv.values) != n:
                raise BadMeshError(f"{where}: primvar {pv.name} ({pv.interpolation}) needs "
                                   f"{n} values, got {len(pv.values)}")
        object.__setattr__(self, "primvars", pvs)

    @property
    def n_faces(self) -> int:
        return int(len(self.face_vertex_counts))


@dataclass(frozen=True, eq=False)
class UsdXform:
    """A transform (UsdGeom.Xform) with children.

    Attributes
    ----------
    name : str
    matrix : (4, 4) float64
        Local transform, column-vector convention (``p_parent = matrix @ p``).
    children : tuple of UsdXform or UsdMesh
    """

    name: str
    matrix: np.ndarray = field(default_factory=lambda: np.eye(4))
    children: tuple = ()

    def __post_init__(self):
        m = _frozen(self.matrix, np.float64, f"transform {self.name!r} matrix")
        if m.shape != (4, 4) or not np.isfinite(m).all():
            raise BadParameterError(f"transform {self.name!r}: matrix must be a finite 4 x 4 "
                                    f"array, got shape {m.shape}")
        object.__setattr__(self, "matrix", m)
        object.__setattr__(self, "children", _children(self.children, self.name))


Node = Union[UsdXform, UsdMesh]


def _children(children, where) -> tuple:
    out = tuple(children)
    for c in out:
        if not isinstance(c, (UsdXform, UsdMesh)):
            raise BadParameterError(f"{where}: children must be UsdXform or UsdMesh records, "
                                    f"got {type(c).__name__}")
    return out


@dataclass(frozen=True, eq=False)
class StageInput:
    """A whole USD stage: the default prim ``name`` with its children and materials.

    Attributes
    ----------
    name : str
        The default prim (an Xform with the identity transform); prim name made valid.
    children : tuple of UsdXform or UsdMesh
    materials : tuple of UsdMaterial
        Written under ``/NAME/Looks``; meshes refer to them by index.
    record : dict
        The bake record (schema, parameters, stats, input): ``customLayerData["meshtool"]``.
    up_axis : {"Y", "Z"}
    meters_per_unit : float
    dropped : tuple of str
        What the input had that this stage does not hold (recorded, and returned by the
        writer with what it dropped itself).
    """

    name: str
    children: tuple = ()
    materials: tuple = ()
    record: dict = field(default_factory=dict)
    up_axis: str = "Y"
    meters_per_unit: float = 1.0
    dropped: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "children", _children(self.children, self.name))
        mats = tuple(self.materials)
        if not all(isinstance(m, UsdMaterial) for m in mats):
            raise BadParameterError("materials must be UsdMaterial records")
        object.__setattr__(self, "materials", mats)
        if self.up_axis not in ("Y", "Z"):
            raise BadParameterError(f"up_axis must be 'Y' or 'Z', got {self.up_axis!r}")
        mpu = float(self.meters_per_unit)
        if not (np.isfinite(mpu) and mpu > 0):
            raise BadParameterError(f"meters_per_unit must be positive, got {mpu}")
        object.__setattr__(self, "meters_per_unit", mpu)
        object.__setattr__(self, "dropped", tuple(str(d) for d in self.dropped))
        for mesh in self.meshes():
            used = set() if mesh.material is None else {mesh.material}
            if mesh.face_material is not None:
                used |= set(np.unique(mesh.face_material).tolist()) - {-1}
            bad = sorted(k for k in used if not 0 <= k < len(mats))
            if bad:
                raise BadParameterError(f"mesh {mesh.name!r}: material index {bad[0]} is not "
                                        f"one of the {len(mats)} materials")

    def meshes(self):
        """Every UsdMesh of the tree, depth first."""
        todo = list(reversed(self.children))
        while todo:
            node = todo.pop()
            if isinstance(node, UsdMesh):
                yield node
            else:
                todo.extend(reversed(node.children))


def geometry_checksum(points, face_vertex_counts, face_vertex_indices, normals=None,
                      normals_interpolation: str | None = None) -> str:
    """Checksum of a mesh's geometry as stored in USD.

    SHA-256 over, in this order: the points as little-endian float32 (V, 3), the face vertex
    counts and indices as little-endian int32, then, when there are normals, the
    interpolation name in ASCII and the normals as little-endian float32 (N, 3). Any reader
    that gets the stored arrays gets the same value; a change of a point, a face or a normal
    (even one bit of a float32) changes it.

    Returns
    -------
    str
        ``CHECKSUM_PREFIX`` followed by 64 hex digits.

    Examples
    --------
    >>> a = geometry_checksum([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 1, 2])
    >>> a == geometry_checksum([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 1, 2])
    True
    >>> a == geometry_checksum([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [3], [0, 2, 1])
    False
    """
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(points, dtype="<f4").reshape(-1, 3).tobytes())
    h.update(np.ascontiguousarray(face_vertex_counts, dtype="<i4").tobytes())
    h.update(np.ascontiguousarray(face_vertex_indices, dtype="<i4").tobytes())
    if normals is not None:
        h.update(str(normals_interpolation or "").encode("ascii"))
        h.update(np.ascontiguousarray(normals, dtype="<f4").reshape(-1, 3).tobytes())
    return CHECKSUM_PREFIX + h.hexdigest()
