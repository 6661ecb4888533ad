"""OpenUSD writer for baked flags: a :class:`~meshtool.io.usd_stage.StageInput` -> .usd/.usda/.usdc.

usd-core (``pip install meshtool[usd]``) is imported only when a file is written, never at
``import meshtool``. The layout (docs/schema.md, section "OpenUSD")::

    /NAME                      Xform, the default prim (identity)
      Looks/MATERIAL           Material -> UsdPreviewSurface [-> UsdUVTexture <- PrimvarReader]
      NODE                     Xform (UsdXform.matrix) ...
        MESH                   Mesh: points, faceVertexCounts/Indices, normals, extent,
                               subdivisionScheme "none", primvars (st, displayColor, ...),
                               uniform primvars meshtool:eta / bound / normalize [/ highlight,
                               tier], customData meshtool (record + geometry checksum)
          normalize, skip      GeomSubsets, family "meshtool:normalize" (partition)
          MATERIAL ...         GeomSubsets, family "materialBind", each bound to its material

Stage metadata: ``upAxis``, ``metersPerUnit``, ``defaultPrim``; ``customLayerData`` holds the
bake record under ``meshtool``. The stage is built in memory and exported to a temporary file
in the output's folder, then renamed (:func:`meshtool.io.atomic.atomic_path`); texture files
are written next to it first, referenced by relative asset paths (``./NAME``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from ..errors import BadFileError, BadParameterError, MeshtoolError
from .atomic import atomic_path, atomic_write_bytes
from .usd_stage import StageInput, UsdMaterial, UsdMesh, UsdPrimvar, geometry_checksum

__all__ = ["write_usd", "UsdWriteReport", "USD_FORMATS", "require_pxr", "usd_format_for",
           "record_dict", "NULLS_KEY"]

#: ``fmt`` values: ``usd`` is USD's crate (binary) encoding under the .usd extension.
USD_FORMATS = ("usd", "usda", "usdc")
_CRATE = {"usd": "usdc", "usda": "usda", "usdc": "usdc"}
#: Family name of the flag subsets, and of the tier subsets (issue 16).
NORMALIZE_FAMILY = "meshtool:normalize"
TIER_FAMILY = "meshtool:tier"


@dataclass(frozen=True)
class UsdWriteReport:
    """What :func:`write_usd` wrote.

    Attributes
    ----------
    path : Path
    format : str
        ``"usda"`` or ``"usdc"`` (the encoding inside the file).
    textures : tuple of Path
        Image files written (or found identical) next to it.
    meshes, faces : int
    dropped : tuple of str
        What the input had that the file does not hold (``StageInput.dropped``).
    """

    path: Path
    format: str
    textures: tuple
    meshes: int
    faces: int
    dropped: tuple


def require_pxr():
    """The usd-core modules, or a MeshtoolError saying how to install them."""
    try:
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, Vt
    except ImportError as err:
        raise MeshtoolError("OpenUSD needs usd-core: install meshtool[usd] "
                            f"(pip install 'meshtool[usd]'; {err})") from None
    return Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, Vt


def usd_format_for(path, fmt: str | None) -> str:
    """The encoding (``usda`` / ``usdc``) for ``path`` and an optional ``fmt``.

    ``.usda`` holds text, ``.usdc`` crate; ``.usd`` either (crate unless ``fmt="usda"``).

    Raises
    ------
    BadParameterError
        Unknown ``fmt``, an extension that is not .usd/.usda/.usdc, or a mismatch.
    """
    ext = os.path.splitext(str(path))[1].lower()
    if fmt is not None and fmt not in USD_FORMATS:
        raise BadParameterError(f"unknown USD format {fmt!r}; choose usd, usda or usdc", path)
    if ext not in (".usd", ".usda", ".usdc"):
        raise BadParameterError(f"a USD output needs the extension .usd, .usda or .usdc, not "
                                f"{ext or '(none)'!r}", path)
    if ext == ".usd":
        return "usda" if fmt == "usda" else "usdc"
    if fmt not in (None, "usd", ext[1:]):
        raise BadParameterError(f"format {fmt} does not match the extension {ext}", path)
    return ext[1:]


# ----------------------------------------------------------------------------- values
#: Key of a record dictionary listing the "/"-joined key paths whose JSON value was null.
NULLS_KEY = "nulls"


def _null_paths(value, prefix=""):
    if not isinstance(value, dict):
        return []
    out = []
    for k, v in value.items():
        path = f"{prefix}{k}"
        if v is None:
            out.append(path)
        else:
            out.extend(_null_paths(v, path + "/"))
    return out


def record_dict(record: dict):
    """A JSON record as a VtDictionary value: :func:`_vt_dict`, and the key paths of its nulls
    under ``"nulls"`` (a VtDictionary cannot hold None), so that a reader gets the record back
    exactly (:func:`meshtool.io.usd_read.read_usd_record`)."""
    from pxr import Vt
    out = _vt_dict(record)
    nulls = _null_paths(record)
    if nulls:
        out[NULLS_KEY] = Vt.StringArray(nulls)
    return out


def _vt_dict(value):
    """A JSON-able value as something a VtDictionary holds: dicts nest, None is left out,
    lists become string / int / double arrays (other lists: their JSON text)."""
    from pxr import Vt
    if isinstance(value, dict):
        return {str(k): _vt_dict(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple)):
        items = list(value)
        if all(isinstance(x, str) for x in items):
            return Vt.StringArray(items)
        if all(isinstance(x, (bool, np.bool_)) for x in items):
            return Vt.BoolArray(items)
        if all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in items):
            return Vt.Int64Array([int(x) for x in items])
        if all(isinstance(x, (int, float, np.integer, np.floating)) for x in items):
            return Vt.DoubleArray([float(x) for x in items])
        return json.dumps(items, allow_nan=False, default=str)
    if isinstance(value, np.generic):
        return value.item()
    return value


def _valid_names(names, Tf) -> list:
    """Valid, sibling-unique prim names for the given display names."""
    out, used = [], set()
    for n in names:
        n = str(n) if n else "unnamed"
        base = Tf.MakeValidIdentifier("_" + n if n[0].isdigit() else n)   # "2 a" -> "_2_a"
        name, k = base, 1
        while name in used:
            name = f"{base}_{k}"
            k += 1
        used.add(name)
        out.append(name)
    return out


def _value_type(values: np.ndarray, role: str | None, Sdf):
    """(Sdf value type name, element size, numpy dtype to write) of a primvar's values."""
    T = Sdf.ValueTypeNames
    k = 1 if values.ndim == 1 else values.shape[1]
    kind = values.dtype.kind
    if kind == "f":
        if role == "texcoord":
            return {2: T.TexCoord2fArray, 3: T.TexCoord3fArray}.get(k, T.Float4Array), 1, np.float32
        if role == "color":
            return {3: T.Color3fArray, 4: T.Color4fArray}.get(k, T.Float2Array), 1, np.float32
        if role in ("normal", "vector", "point") and k == 3:
            return {"normal": T.Normal3fArray, "vector": T.Vector3fArray,
                    "point": T.Point3fArray}[role], 1, np.float32
        if 1 <= k <= 4:
            return [T.FloatArray, T.Float2Array, T.Float3Array, T.Float4Array][k - 1], 1, np.float32
        return T.FloatArray, k, np.float32
    if kind == "b":
        return T.BoolArray, k, np.bool_
    if kind == "u" and values.dtype.itemsize == 1 and k == 1:
        return T.UCharArray, 1, np.uint8
    if values.dtype.itemsize == 8 and k == 1:
        return (T.UInt64Array, 1, np.uint64) if kind == "u" else (T.Int64Array, 1, np.int64)
    if kind == "u" and values.dtype.itemsize == 4 and k == 1:
        return T.UIntArray, 1, np.uint32
    if 1 <= k <= 4:
        return [T.IntArray, T.Int2Array, T.Int3Array, T.Int4Array][k - 1], 1, np.int32
    return T.IntArray, k, np.int32


def _vt_array(values: np.ndarray, type_name, dtype, element_size, Sdf, Vt):
    """The numpy values as the Vt array type ``type_name`` holds (flattened for elementSize)."""
    a = np.ascontiguousarray(values, dtype=dtype)
    if element_size > 1:
        a = a.reshape(-1)
    if dtype is np.int32 and values.dtype.kind in "iu" and values.size:
        lo, hi = int(values.min()), int(values.max())
        if lo < np.iinfo(np.int32).min or hi > np.iinfo(np.int32).max:
            raise BadParameterError(f"integer values {lo}..{hi} do not fit int32")
    cls = type(type_name.defaultValue)
    return cls.FromNumpy(a)


# ----------------------------------------------------------------------------- writing
def write_usd(path, stage_input: StageInput, *,
              fmt: Literal["usd", "usda", "usdc"] | None = None) -> UsdWriteReport:
    """Write a stage of baked meshes as OpenUSD, atomically.

    Parameters
    ----------
    path : str or PathLike
        ``.usd`` (crate binary unless ``fmt="usda"``), ``.usda`` (text) or ``.usdc`` (crate).
    stage_input : StageInput
    fmt : {"usd", "usda", "usdc"}, optional
        Default: from the extension.

    Returns
    -------
    UsdWriteReport

    Raises
    ------
    MeshtoolError
        usd-core is not installed ("install meshtool[usd]"), the format does not match the
        extension, a texture cannot be read or would overwrite a different file, or the
        file cannot be written.
    """
    if not isinstance(stage_input, StageInput):
        raise BadParameterError(f"stage_input must be a StageInput, got "
                                f"{type(stage_input).__name__}", path)
    path = Path(path)
    encoding = usd_format_for(path, fmt)
    Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, Vt = require_pxr()
    pxr = _Pxr(Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, Vt)
    try:
        textures = _write_textures(stage_input, path.parent)
        stage = _build_stage(stage_input, pxr)
        layer = stage.GetRootLayer()
        with atomic_path(path) as tmp:
            if not layer.Export(str(tmp), args={"format": encoding}):
                raise MeshtoolError("usd-core could not export the stage", path)
    except MeshtoolError as err:
        raise err if err.path else err.with_path(path) from err
    except OSError as err:
        raise MeshtoolError(f"cannot write: {err.strerror or err}", path) from err
    except pxr.Tf.ErrorException as err:
        raise MeshtoolError(f"usd-core failed: {str(err).strip()}", path) from err
    meshes = list(stage_input.meshes())
    return UsdWriteReport(path=path, format=encoding, textures=tuple(textures),
                          meshes=len(meshes), faces=sum(m.n_faces for m in meshes),
                          dropped=stage_input.dropped)


@dataclass(frozen=True)
class _Pxr:
    Gf: object
    Sdf: object
    Tf: object
    Usd: object
    UsdGeom: object
    UsdShade: object
    Vt: object


def _write_textures(stage_input: StageInput, folder: Path) -> list:
    """Copy or write every texture next to the output (an identical file is left alone)."""
    written = []
    done = set()
    for mat in stage_input.materials:
        tex = mat.diffuse_texture
        if tex is None or tex.file_name in done:
            continue
        done.add(tex.file_name)
        if tex.data is not None:
            data = tex.data
        else:
            try:
                data = Path(tex.source).read_bytes()
            except OSError as err:
                raise BadFileError(f"texture of material {mat.name!r} cannot be read "
                                   f"({err.strerror or err})", tex.source) from None
        dst = folder / tex.file_name
        if dst.exists():
            try:
                same = dst.read_bytes() == data
            except OSError:
                same = False
            if not same:
                raise BadParameterError(f"texture {dst} exists with other content; not "
                                        "overwriting it")
        else:
            atomic_write_bytes(dst, data)
        written.append(dst)
    return written


def _build_stage(si: StageInput, px: _Pxr):
    Usd, UsdGeom, Sdf, Tf = px.Usd, px.UsdGeom, px.Sdf, px.Tf
    stage = Usd.Stage.CreateInMemory("meshtool.usd")
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if si.up_axis == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, si.meters_per_unit)
    root_name = _valid_names([si.name], Tf)[0]
    root = UsdGeom.Xform.Define(stage, Sdf.Path("/" + root_name))
    _display_name(root.GetPrim(), si.name, root_name)
    stage.SetDefaultPrim(root.GetPrim())
    record = dict(si.record)
    if si.dropped:
        record["dropped"] = list(si.dropped)
    stage.GetRootLayer().customLayerData = {"meshtool": record_dict(record)}
    child_names = [c.name for c in si.children]
    looks = None
    if si.materials:
        looks_name = _valid_names(child_names + ["Looks"], Tf)[-1]
        looks = UsdGeom.Scope.Define(stage, root.GetPath().AppendChild(looks_name))
    materials = [_define_material(stage, looks.GetPath(), name, m, px)
                 for name, m in zip(_valid_names([m.name for m in si.materials], Tf),
                                    si.materials)]
    _define_children(stage, root.GetPath(), si.children, materials, px)
    return stage


def _display_name(prim, shown: str, name: str) -> None:
    if shown and shown != name and hasattr(prim, "SetDisplayName"):
        prim.SetDisplayName(str(shown))


def _define_children(stage, parent_path, children, materials, px: _Pxr) -> None:
    names = _valid_names([c.name for c in children], px.Tf)
    for name, child in zip(names, children):
        path = parent_path.AppendChild(name)
        if isinstance(child, UsdMesh):
            prim = _define_mesh(stage, path, child, materials, px).GetPrim()
        else:
            xf = px.UsdGeom.Xform.Define(stage, path)
            if not np.array_equal(child.matrix, np.eye(4)):
                # Gf.Matrix4d is row-vector (p' = p M): the transpose of the column convention
                xf.AddTransformOp().Set(px.Gf.Matrix4d(child.matrix.T.tolist()))
            prim = xf.GetPrim()
            _define_children(stage, path, child.children, materials, px)
        _display_name(prim, child.name, name)


def _define_material(stage, looks_path, name: str, m: UsdMaterial, px: _Pxr):
    UsdShade, Sdf, Gf = px.UsdShade, px.Sdf, px.Gf
    T = Sdf.ValueTypeNames
    mat = UsdShade.Material.Define(stage, looks_path.AppendChild(name))
    _display_name(mat.GetPrim(), m.name, name)
    surf = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("PreviewSurface"))
    surf.CreateIdAttr("UsdPreviewSurface")
    diffuse = surf.CreateInput("diffuseColor", T.Color3f)
    diffuse.Set(Gf.Vec3f(*m.diffuse_color))
    surf.CreateInput("roughness", T.Float).Set(m.roughness)
    surf.CreateInput("metallic", T.Float).Set(m.metallic)
    surf.CreateInput("opacity", T.Float).Set(m.opacity)
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    tex = m.diffuse_texture
    if tex is not None:
        reader = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("stReader"))
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", T.String).Set(tex.st)
        reader.CreateOutput("result", T.Float2)
        image = UsdShade.Shader.Define(stage, mat.GetPath().AppendChild("diffuseTexture"))
        image.CreateIdAttr("UsdUVTexture")
        image.CreateInput("file", T.Asset).Set(Sdf.AssetPath("./" + tex.file_name))
        image.CreateInput("st", T.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
        image.CreateInput("wrapS", T.Token).Set(tex.wrap_s)
        image.CreateInput("wrapT", T.Token).Set(tex.wrap_t)
        image.CreateInput("scale", T.Float4).Set(Gf.Vec4f(*tex.scale))
        image.CreateInput("sourceColorSpace", T.Token).Set(tex.source_color_space)
        image.CreateOutput("rgb", T.Float3)
        diffuse.ConnectToSource(image.ConnectableAPI(), "rgb")
    return mat


def _define_mesh(stage, path, m: UsdMesh, materials, px: _Pxr):
    UsdGeom, Sdf, Vt = px.UsdGeom, px.Sdf, px.Vt
    T = Sdf.ValueTypeNames
    mesh = UsdGeom.Mesh.Define(stage, path)
    pts32 = np.ascontiguousarray(m.points, dtype=np.float32)
    counts32 = np.ascontiguousarray(m.face_vertex_counts, dtype=np.int32)
    idx32 = np.ascontiguousarray(m.face_vertex_indices, dtype=np.int32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts32))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts32))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(idx32))
    mesh.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(_extent(pts32)))
    # without "none" the mesh is a Catmull-Clark control cage and normals are ignored
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    if m.double_sided:
        mesh.CreateDoubleSidedAttr(True)
    nrm32 = None
    if m.normals is not None:
        nrm32 = np.ascontiguousarray(m.normals, dtype=np.float32)
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(nrm32))
        mesh.SetNormalsInterpolation(m.normals_interpolation)
    api = UsdGeom.PrimvarsAPI(mesh)
    for pv in m.primvars:
        _write_primvar(api, pv, px)
    uniform = UsdGeom.Tokens.uniform
    api.CreatePrimvar("meshtool:eta", T.FloatArray, uniform).Set(
        Vt.FloatArray.FromNumpy(_float32(m.face_eta)))
    api.CreatePrimvar("meshtool:bound", T.FloatArray, uniform).Set(
        Vt.FloatArray.FromNumpy(_float32(m.face_bound)))
    api.CreatePrimvar("meshtool:normalize", T.IntArray, uniform).Set(
        Vt.IntArray.FromNumpy(m.face_normalize.astype(np.int32)))
    if m.face_highlight is not None:
        api.CreatePrimvar("meshtool:highlight", T.IntArray, uniform).Set(
            Vt.IntArray.FromNumpy(m.face_highlight.astype(np.int32)))
    # subsets are the mesh's children: one namespace for flags, tiers and materials
    mat_used = [] if m.face_material is None else [int(k) for k in np.unique(m.face_material)]
    subset_names = _valid_names(["normalize", "skip", *m.tier_names,
                                 *(materials[k].GetPrim().GetName() for k in mat_used if k >= 0)],
                                px.Tf)
    _partition(mesh, NORMALIZE_FAMILY, dict(zip(subset_names[:2], (m.face_normalize,
                                                                    ~m.face_normalize))), px)
    n_tiers = len(m.tier_names)
    if m.face_tier is not None:
        api.CreatePrimvar("meshtool:tier", T.IntArray, uniform).Set(
            Vt.IntArray.FromNumpy(m.face_tier.astype(np.int32)))
        in_use = {name: m.face_tier == k           # one subset per class in use
                  for k, name in enumerate(subset_names[2:2 + n_tiers])}
        _partition(mesh, TIER_FAMILY, {k: v for k, v in in_use.items() if v.any()}, px)
    _bind_materials(mesh, m, materials, subset_names[2 + n_tiers:], px)
    record = {"schema": "meshtool/1", **m.record, "faces": m.n_faces,
              "faces_normalize": int(np.count_nonzero(m.face_normalize)),
              "faces_skip": int(m.n_faces - np.count_nonzero(m.face_normalize)),
              **({"tiers": list(m.tier_names)} if m.face_tier is not None else {}),
              "checksum": geometry_checksum(pts32, counts32, idx32, nrm32,
                                            m.normals_interpolation)}
    mesh.GetPrim().SetCustomDataByKey("meshtool", record_dict(record))
    return mesh


def _float32(a: np.ndarray) -> np.ndarray:
    """float64 -> float32 with values beyond the float32 range as +-inf (no warning)."""
    with np.errstate(over="ignore"):
        return np.ascontiguousarray(a, dtype=np.float32)


def _extent(pts32: np.ndarray) -> np.ndarray:
    finite = pts32[np.isfinite(pts32).all(axis=1)]
    if not len(finite):
        return np.zeros((2, 3), np.float32)
    return np.stack([finite.min(axis=0), finite.max(axis=0)]).astype(np.float32)


def _write_primvar(api, pv: UsdPrimvar, px: _Pxr) -> None:
    type_name, element_size, dtype = _value_type(pv.values, pv.role, px.Sdf)
    primvar = api.CreatePrimvar(pv.name, type_name, pv.interpolation,
                                element_size if element_size > 1 else -1)
    try:
        primvar.Set(_vt_array(pv.values, type_name, dtype, element_size, px.Sdf, px.Vt))
    except BadParameterError as err:
        raise BadParameterError(f"primvar {pv.name}: {err.message}") from None


def _partition(mesh, family: str, members: dict, px: _Pxr) -> None:
    """GeomSubsets of ``family`` (familyType partition), one per member, empty ones too."""
    UsdGeom, Vt = px.UsdGeom, px.Vt
    for name, mask in members.items():
        UsdGeom.Subset.CreateGeomSubset(
            mesh, name, UsdGeom.Tokens.face,
            Vt.IntArray.FromNumpy(np.flatnonzero(mask).astype(np.int32)), family,
            UsdGeom.Tokens.partition)


def _bind_materials(mesh, m: UsdMesh, materials, subset_names, px: _Pxr) -> None:
    """Bind the mesh's material, or one materialBind GeomSubset per material of its faces
    (``subset_names``: one per material index of ``face_material`` >= 0, ascending)."""
    UsdShade, UsdGeom, Vt = px.UsdShade, px.UsdGeom, px.Vt
    fm = m.face_material
    if fm is not None:
        used = np.unique(fm)
        if len(used) == 1:
            mat_index = None if used[0] < 0 else int(used[0])
        else:
            api = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim())
            for name, k in zip(subset_names, used[used >= 0]):
                mat = materials[int(k)]
                subset = api.CreateMaterialBindSubset(
                    name,
                    Vt.IntArray.FromNumpy(np.flatnonzero(fm == k).astype(np.int32)),
                    UsdGeom.Tokens.face)
                UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(mat)
            api.SetMaterialBindSubsetsFamilyType(
                UsdGeom.Tokens.partition if used[0] >= 0 else UsdGeom.Tokens.nonOverlapping)
            return
    else:
        mat_index = m.material
    if mat_index is not None:
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(materials[mat_index])
