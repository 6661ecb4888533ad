"""OpenUSD reader for baked files: every mesh with its stored normals, flags, subsets and record.

:func:`read_usd` opens any .usd/.usda/.usdc/.usdz with usd-core (not only meshtool's own
files: verify reads what other tools wrote) and returns the arrays exactly as stored, float32
and int32 as USD holds them: nothing is made unit, triangulated or welded. Indexed primvars are
flattened (``ComputeFlattened``); ``primvars:normals`` wins over ``normals`` as the UsdGeom
schema says. Attributes with time samples are read at their earliest sample.

:func:`usd_validation_errors` runs usd-core's own checks (docs/integration.md, "OpenUSD").
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import BadFileError, MeshtoolError
from .usd_stage import geometry_checksum
from .usd_write import NORMALIZE_FAMILY, NULLS_KEY, require_pxr

__all__ = ["read_usd", "read_usd_record", "UsdFile", "UsdMeshData", "UsdPrimvarData",
           "usd_validation_errors", "UsdValidation"]

_MESHTOOL_PRIMVARS = {"meshtool:eta": "face_eta", "meshtool:bound": "face_bound",
                      "meshtool:normalize": "face_normalize",
                      "meshtool:highlight": "face_highlight", "meshtool:tier": "face_tier"}


@dataclass(frozen=True, eq=False)
class UsdPrimvarData:
    """A primvar as stored: ``values`` (N,) or (N, k), its interpolation and USD type name."""

    values: np.ndarray
    interpolation: str
    type_name: str
    element_size: int = 1


@dataclass(frozen=True, eq=False)
class UsdMeshData:
    """One UsdGeom.Mesh of a file, as stored.

    Attributes
    ----------
    path : str
        Prim path (``/root/node/mesh``).
    points : (V, 3) float32
    face_vertex_counts : (F,) int32
    face_vertex_indices : (C,) int32
    normals : (N, 3) float32 or None
        ``primvars:normals`` (flattened) if authored, else ``normals``.
    normals_interpolation : str or None
        ``"vertex"``, ``"faceVarying"``, ``"uniform"``, ``"constant"`` or ``"varying"``.
    face_eta, face_bound : (F,) float32 or None
        The ``meshtool:eta`` / ``meshtool:bound`` primvars (None when absent).
    face_normalize, face_highlight, face_tier : (F,) int32 or None
    primvars : dict[str, UsdPrimvarData]
        Every other primvar, by name without ``primvars:``.
    subsets : dict[str, dict]
        Per family name: ``{"type": familyType, "subsets": {name: (n,) int32 indices},
        "element_type": "face", "valid": bool, "reason": str}`` (``valid`` from
        ``UsdGeom.Subset.ValidateFamily``).
    material_bindings : dict[str, str]
        Bound material path per subset name (``""``: the mesh itself).
    world_matrix : (4, 4) float64
        Local-to-world transform, column-vector convention (``p_world = M @ p``).
    record : dict or None
        ``customData["meshtool"]`` (None when absent).
    geometry_changed : bool or None
        Whether the stored geometry differs from the record's checksum (None: no checksum).
    """

    path: str
    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    normals: np.ndarray | None
    normals_interpolation: str | None
    face_eta: np.ndarray | None = None
    face_bound: np.ndarray | None = None
    face_normalize: np.ndarray | None = None
    face_highlight: np.ndarray | None = None
    face_tier: np.ndarray | None = None
    primvars: dict = field(default_factory=dict)
    subsets: dict = field(default_factory=dict)
    material_bindings: dict = field(default_factory=dict)
    world_matrix: np.ndarray = field(default_factory=lambda: np.eye(4))
    record: dict | None = None
    geometry_changed: bool | None = None

    @property
    def n_faces(self) -> int:
        return int(len(self.face_vertex_counts))

    def subset_faces(self, family: str = NORMALIZE_FAMILY) -> dict:
        """``{subset name: face indices}`` of one family (empty dict when absent)."""
        return dict((self.subsets.get(family) or {}).get("subsets", {}))


@dataclass(frozen=True, eq=False)
class UsdFile:
    """What :func:`read_usd` returns.

    Attributes
    ----------
    path : str
    up_axis : str
    meters_per_unit : float
    default_prim : str or None
    record : dict or None
        ``customLayerData["meshtool"]`` of the root layer (the bake record).
    meshes : tuple of UsdMeshData
        Every mesh prim reached by a traversal (instance proxies included), in stage order.
    """

    path: str
    up_axis: str
    meters_per_unit: float
    default_prim: str | None
    record: dict | None
    meshes: tuple


def _plain(value):
    """VtDictionary contents as plain Python (Vt arrays -> lists)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if hasattr(value, "__len__") and not isinstance(value, (str, bytes)) and \
            type(value).__module__.startswith("pxr"):
        return [_plain(v) for v in value]
    return value


def _record(value):
    """A record dictionary as written by ``usd_write.record_dict``: plain Python, its nulls
    put back (None when there is no record)."""
    if value is None:
        return None
    rec = _plain(value)
    if not isinstance(rec, dict):
        return rec
    for path in rec.pop(NULLS_KEY, None) or []:
        *parents, last = str(path).split("/")
        d = rec
        for k in parents:
            d = d.setdefault(k, {})
        if isinstance(d, dict):
            d[last] = None
    return rec


def read_usd_record(path) -> dict | None:
    """The bake record of a USD file (``customLayerData["meshtool"]`` of its root layer), read
    without composing the stage; None when the file has none or cannot be opened (what a
    rerun checks to skip up-to-date outputs, like ``read_ply_record``)."""
    Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, Vt = require_pxr()
    try:
        layer = Sdf.Layer.FindOrOpen(os.fspath(path))
    except Tf.ErrorException:
        return None
    if layer is None:
        return None
    return _record(layer.customLayerData.get("meshtool"))


def _array(value, dtype, width=None):
    if value is None:
        return None
    a = np.array(value, dtype=dtype)
    if width is not None:
        a = a.reshape(-1, width)
    return a


def _get(attr, Usd):
    if not attr or not attr.HasAuthoredValue():
        return None
    samples = attr.GetTimeSamples()
    return attr.Get(Usd.TimeCode(samples[0]) if samples else Usd.TimeCode.Default())


def read_usd(path) -> UsdFile:
    """Read every mesh of a USD file with its stored normals, flags, subsets and records.

    Parameters
    ----------
    path : str or PathLike
        .usd, .usda, .usdc or .usdz.

    Returns
    -------
    UsdFile

    Raises
    ------
    BadFileError
        Missing file, not a USD file, or one usd-core cannot open or compose.
    MeshtoolError
        usd-core is not installed ("install meshtool[usd]").
    """
    p = os.fspath(path)
    if not os.path.isfile(p):
        raise BadFileError("file not found" if not os.path.exists(p) else
                           "is a directory, not a USD file", p)
    Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, Vt = require_pxr()
    try:
        stage = Usd.Stage.Open(p, Usd.Stage.LoadAll)
    except Tf.ErrorException as err:
        raise BadFileError(f"cannot open USD file ({_first_line(err)})", p) from None
    if stage is None:
        raise BadFileError("cannot open USD file", p)
    try:
        meshes = tuple(_read_mesh(prim, Usd, UsdGeom, UsdShade)
                       for prim in stage.Traverse(Usd.TraverseInstanceProxies())
                       if prim.IsA(UsdGeom.Mesh))
        layer = stage.GetRootLayer()
        record = layer.customLayerData.get("meshtool")
        default = stage.GetDefaultPrim()
        return UsdFile(path=p, up_axis=str(UsdGeom.GetStageUpAxis(stage)),
                       meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(stage)),
                       default_prim=str(default.GetPath()) if default else None,
                       record=_record(record), meshes=meshes)
    except MeshtoolError as err:
        raise err if err.path else err.with_path(p) from err
    except (Tf.ErrorException, ValueError, TypeError) as err:
        raise BadFileError(f"cannot read USD file ({_first_line(err)})", p) from None


def _first_line(err) -> str:
    text = " ".join(str(err).split())
    return text[:300] or type(err).__name__


def _read_mesh(prim, Usd, UsdGeom, UsdShade) -> UsdMeshData:
    mesh = UsdGeom.Mesh(prim)
    where = str(prim.GetPath())
    points = _array(_get(mesh.GetPointsAttr(), Usd), np.float32, 3)
    counts = _array(_get(mesh.GetFaceVertexCountsAttr(), Usd), np.int32)
    indices = _array(_get(mesh.GetFaceVertexIndicesAttr(), Usd), np.int32)
    points = np.zeros((0, 3), np.float32) if points is None else points
    counts = np.zeros(0, np.int32) if counts is None else counts
    indices = np.zeros(0, np.int32) if indices is None else indices
    if int(counts.sum()) != len(indices):
        raise BadFileError(f"mesh {where}: face vertex counts add up to {int(counts.sum())}, "
                           f"but it has {len(indices)} face vertex indices")
    api = UsdGeom.PrimvarsAPI(prim)
    normals, interp = None, None
    pv_normals = api.GetPrimvar("normals")
    if pv_normals and pv_normals.HasAuthoredValue():
        normals = _array(pv_normals.ComputeFlattened(), np.float32, 3)
        interp = str(pv_normals.GetInterpolation())
    else:
        normals = _array(_get(mesh.GetNormalsAttr(), Usd), np.float32, 3)
        interp = None if normals is None else str(mesh.GetNormalsInterpolation())
    flags = {}
    primvars = {}
    for pv in api.GetPrimvarsWithAuthoredValues():
        name = str(pv.GetPrimvarName())
        if name == "normals":
            continue
        values = pv.ComputeFlattened()
        if values is None:
            continue
        if name in _MESHTOOL_PRIMVARS:
            dt = np.float32 if name in ("meshtool:eta", "meshtool:bound") else np.int32
            flags[_MESHTOOL_PRIMVARS[name]] = np.array(values, dtype=dt).reshape(-1)
            continue
        arr = np.array(values)
        es = pv.GetElementSize()
        if es > 1 and arr.ndim == 1:
            arr = arr.reshape(-1, es)
        primvars[name] = UsdPrimvarData(values=arr, interpolation=str(pv.GetInterpolation()),
                                        type_name=str(pv.GetTypeName()), element_size=es)
    subsets = {}
    bindings = {}
    for family in UsdGeom.Subset.GetAllGeomSubsetFamilyNames(mesh):
        members = UsdGeom.Subset.GetGeomSubsets(mesh, UsdGeom.Tokens.face, family)
        valid, reason = UsdGeom.Subset.ValidateFamily(mesh, UsdGeom.Tokens.face, family)
        subsets[str(family)] = {
            "type": str(UsdGeom.Subset.GetFamilyType(mesh, family)), "element_type": "face",
            "valid": bool(valid), "reason": str(reason),
            "subsets": {s.GetPrim().GetName(): _array(_get(s.GetIndicesAttr(), Usd) or [],
                                                      np.int32) for s in members}}
        for s in members:
            bound = UsdShade.MaterialBindingAPI(s.GetPrim()).GetDirectBinding().GetMaterial()
            if bound:
                bindings[s.GetPrim().GetName()] = str(bound.GetPath())
    own = UsdShade.MaterialBindingAPI(prim).GetDirectBinding().GetMaterial()
    if own:
        bindings[""] = str(own.GetPath())
    world = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(
        Usd.TimeCode.Default()), dtype=np.float64).T
    record = _record(prim.GetCustomDataByKey("meshtool"))
    changed = None
    if isinstance(record, dict) and isinstance(record.get("checksum"), str):
        changed = record["checksum"] != geometry_checksum(points, counts, indices, normals,
                                                          interp)
    return UsdMeshData(path=where, points=points, face_vertex_counts=counts,
                       face_vertex_indices=indices, normals=normals, normals_interpolation=interp,
                       primvars=primvars, subsets=subsets, material_bindings=bindings,
                       world_matrix=world, record=record, geometry_changed=changed, **flags)


# ----------------------------------------------------------------------------- validation
@dataclass(frozen=True)
class UsdValidation:
    """usd-core's verdict on a file.

    Attributes
    ----------
    errors, warnings : tuple of str
    checkers : tuple of str
        What ran: ``"UsdValidation"`` (every validator usd-core registers; the framework
        that replaced ComplianceChecker) and/or ``"ComplianceChecker(arkit=False)"``
        (``UsdUtils.ComplianceChecker``, present in usd-core up to 25.x).
    """

    errors: tuple
    warnings: tuple
    checkers: tuple

    @property
    def ok(self) -> bool:
        return not self.errors


def usd_validation_errors(path) -> UsdValidation:
    """Run usd-core's checks on a file: its validation framework, and ComplianceChecker where
    usd-core still has it (arkit rules off: meshtool writes assets, not AR Quick Look usdz).

    Returns
    -------
    UsdValidation

    Raises
    ------
    MeshtoolError
        usd-core is missing, or cannot run its own checks (the 25.x wheels lack the shader
        definitions the UsdPreviewSurface checks read).
    """
    Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, Vt = require_pxr()
    p = os.fspath(path)
    try:
        return _validate(p, Usd)
    except Tf.ErrorException as err:
        version = "%d.%d" % Usd.GetVersion()[1:]
        raise MeshtoolError(f"usd-core {version} cannot run its checks ({_first_line(err)}); "
                            "usd-core 26.11 can", p) from None


def _validate(p: str, Usd) -> UsdValidation:
    errors, warnings, checkers = [], [], []
    try:
        from pxr import UsdValidation as UV
    except ImportError:
        UV = None
    if UV is not None:
        stage = Usd.Stage.Open(p)
        context = UV.ValidationContext(UV.ValidationRegistry().GetOrLoadAllValidators())
        for e in context.Validate(stage):
            text = f"{e.GetIdentifier()}: {e.GetMessage()}"
            if e.GetType() == UV.ValidationErrorType.Error:
                errors.append(text)
            elif e.GetType() == UV.ValidationErrorType.Warn:
                warnings.append(text)
        checkers.append("UsdValidation")
    from pxr import UsdUtils
    checker_cls = getattr(UsdUtils, "ComplianceChecker", None)
    if checker_cls is not None:
        checker = checker_cls(arkit=False, skipARKitRootLayerCheck=False, rootPackageOnly=False,
                              skipVariants=False, verbose=False)
        checker.CheckCompliance(p)
        errors.extend(checker.GetErrors() + checker.GetFailedChecks())
        warnings.extend(checker.GetWarnings())
        checkers.append("ComplianceChecker(arkit=False)")
    return UsdValidation(errors=tuple(errors), warnings=tuple(warnings), checkers=tuple(checkers))

