"""``meshtool verify --fix`` for OpenUSD files: the flags re-decided for the geometry as the
file stores it, written into a copy of the stage, everything else kept.

    res = fix_usd("chair.usda", "fixed/chair.usda")      # FileResult

Per UsdGeom.Mesh, from the points and normals as stored (the reader :mod:`.usd` that verify
uses): the bake's criteria (:func:`meshtool.bake.stored.criteria_from_stored`) and decision
(:func:`meshtool.bake.decide_flags`, with the record's criterion, threshold and normal bits);
a polygon normalizes when any triangle of its fan does. Written: the uniform primvars
``meshtool:eta``, ``meshtool:bound``, ``meshtool:normalize``, the GeomSubset family
``meshtool:normalize`` (``normalize`` / ``skip``, replaced), the mesh record's counts and
checksum. Points, normals, other primvars, other subsets, transforms, materials, layer
metadata are the source stage's, written in the source's encoding (usda or usdc) under the
same name; files the stage references inside its folder (textures, sublayers) are copied
beside the output with the same relative path.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np

from ..errors import BadFileError, MeshtoolError
from .parts import face_owner, part_mesh
from .usd import read_usd_parts

__all__ = ["fix_usd", "USD_FIX_EXTENSIONS"]

#: What fix_usd re-bakes (usdz is a zip package: not rewritten in place).
USD_FIX_EXTENSIONS = (".usd", ".usda", ".usdc")


def _decide(part, params, scene=None):
    """(eta, bound, normalize) per face of a :class:`~.parts.Part` (the file's
    faces; a polygon takes the largest value and normalizes if any triangle does)."""
    from ..bake import decide_flags
    from ..bake.stored import criteria_from_stored
    mesh, vn32, cn32 = part_mesh(part)
    crit = criteria_from_stored(mesh.faces, vn32, cn32, criterion=params.criterion)
    d = decide_flags(mesh, crit, criterion=params.criterion, threshold=params.threshold,
                     scene=scene, vn32=vn32, cn32=cn32, params=params)
    n = part.n_faces
    owner = face_owner(part)
    eta = np.full(n, -np.inf)
    bound = np.full(n, -np.inf)
    np.maximum.at(eta, owner, np.asarray(crit.eta, np.float64))
    np.maximum.at(bound, owner, np.asarray(crit.bound, np.float64))
    normalize = np.zeros(n, bool)
    np.logical_or.at(normalize, owner, d.normalize)
    normalize |= ~np.isin(np.arange(n), owner)        # no triangle: nothing to skip
    eta[eta == -np.inf] = np.inf
    bound[bound == -np.inf] = np.inf
    return eta, bound, normalize


def _write_flags(prim, eta, bound, normalize, px) -> dict:
    """The flags on one mesh prim of the stage; its record with the new counts and checksum."""
    from ..io.usd_stage import geometry_checksum
    from ..io.usd_write import NORMALIZE_FAMILY, record_dict
    UsdGeom, Sdf, Vt = px["UsdGeom"], px["Sdf"], px["Vt"]
    T = Sdf.ValueTypeNames
    mesh = UsdGeom.Mesh(prim)
    api = UsdGeom.PrimvarsAPI(mesh)
    uniform = UsdGeom.Tokens.uniform
    with np.errstate(over="ignore"):
        api.CreatePrimvar("meshtool:eta", T.FloatArray, uniform).Set(
            Vt.FloatArray.FromNumpy(eta.astype(np.float32)))
        api.CreatePrimvar("meshtool:bound", T.FloatArray, uniform).Set(
            Vt.FloatArray.FromNumpy(bound.astype(np.float32)))
    api.CreatePrimvar("meshtool:normalize", T.IntArray, uniform).Set(
        Vt.IntArray.FromNumpy(normalize.astype(np.int32)))
    stage = prim.GetStage()
    for old in UsdGeom.Subset.GetGeomSubsets(mesh, UsdGeom.Tokens.face, NORMALIZE_FAMILY):
        stage.RemovePrim(old.GetPath())
    for name, mask in (("normalize", normalize), ("skip", ~normalize)):
        UsdGeom.Subset.CreateGeomSubset(
            mesh, name, UsdGeom.Tokens.face,
            Vt.IntArray.FromNumpy(np.flatnonzero(mask).astype(np.int32)), NORMALIZE_FAMILY,
            UsdGeom.Tokens.partition)
    record = dict(_plain(prim.GetCustomDataByKey("meshtool")) or {})
    nrm = mesh.GetNormalsAttr().Get()
    record.update(faces=int(len(normalize)), faces_normalize=int(normalize.sum()),
                  faces_skip=int((~normalize).sum()),
                  checksum=geometry_checksum(
                      np.asarray(mesh.GetPointsAttr().Get(), np.float32),
                      np.asarray(mesh.GetFaceVertexCountsAttr().Get(), np.int32),
                      np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), np.int32),
                      None if nrm is None else np.asarray(nrm, np.float32),
                      None if nrm is None else str(mesh.GetNormalsInterpolation())))
    record.setdefault("schema", "meshtool/1")
    prim.SetCustomDataByKey("meshtool", record_dict(record))
    return record


def _plain(value):
    """A USD dictionary (VtDictionary, nested) as plain Python."""
    if hasattr(value, "items"):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _copy_dependencies(src: Path, dst: Path, UsdUtils) -> None:
    """Files the stage references inside its own folder, beside the output (same relative
    path); files outside it are not read (an input reads only inside its folder)."""
    layers, assets, _ = UsdUtils.ComputeAllDependencies(str(src))
    root = src.parent.resolve()
    paths = [lay.realPath for lay in layers] + [str(a) for a in assets]
    for p in paths:
        if not p:
            continue
        p = Path(p).resolve()
        if p == src.resolve() or not p.is_file() or root not in p.parents:
            continue
        target = dst.parent / p.relative_to(root)
        if target.resolve() != p and not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(p, target)


def fix_usd(src, dst, *, threshold: float | None = None, scene=None):
    """Re-bake the flags of a USD file into ``dst`` (same encoding), keeping the rest.

    Parameters
    ----------
    src, dst : path
        ``dst`` is written atomically; it may be ``src`` itself.
    threshold : float, optional
        Default: the record's threshold, else the bake's default.
    scene : Scene, path or dict, optional
        The specular guard's scene (as ``bake --scene``).

    Returns
    -------
    FileResult
        ``baked``, or ``failed`` with the reason (never raises for a bad file).
    """
    from ..bake.records import BakeParameters
    from ..batch import BAKED, FAILED, FileResult
    t0 = time.perf_counter()
    src, dst = Path(src), Path(dst)
    try:
        from ..io.usd_write import require_pxr
        require_pxr()
        from pxr import Sdf, Usd, UsdGeom, UsdUtils, Vt
        if src.suffix.lower() not in USD_FIX_EXTENSIONS:
            raise BadFileError("a .usdz package is not re-baked; re-bake its source file "
                               "or unpack it", str(src))
        from ..scene import as_scene
        scene = as_scene(scene)
        parts, record, _ = read_usd_parts(str(src))
        prm = dict((record or {}).get("parameters") or {})
        params = BakeParameters(
            criterion=prm.get("criterion", "eta"),
            threshold=threshold if threshold is not None else prm.get("threshold", 0.005),
            normal_bits=prm.get("normal_bits"),
            scene=None if scene is None else scene.source_hash)
        stage = Usd.Stage.Open(str(src))
        if stage is None:
            raise BadFileError("cannot open as a USD stage", str(src))
        px = {"UsdGeom": UsdGeom, "Sdf": Sdf, "Vt": Vt}
        faces = normalize_total = 0
        for part in parts:
            eta, bound, normalize = _decide(part, params, scene)
            _write_flags(stage.GetPrimAtPath(part.name), eta, bound, normalize, px)
            faces += part.n_faces
            normalize_total += int(normalize.sum())
        layer = stage.GetRootLayer()
        data = dict(_plain(layer.customLayerData) or {})
        rec = dict(_plain(data.get("meshtool")) or {})
        rec["parameters"] = dict(rec.get("parameters") or {}, **params.to_json())
        rec["fixed_by"] = "meshtool verify --fix"
        from ..io.usd_write import record_dict
        data["meshtool"] = record_dict(rec)
        layer.customLayerData = data
        fmt = layer.GetFileFormat().formatId          # "usda" or "usdc": the source's
        dst.parent.mkdir(parents=True, exist_ok=True)
        tmp = dst.with_name(f".{dst.name}.{os.getpid()}.tmp{dst.suffix}")
        try:
            if not layer.Export(str(tmp), args={"format": fmt} if dst.suffix.lower() == ".usd"
                                else {}):
                raise BadFileError("cannot write the USD file", str(dst))
            os.replace(tmp, dst)
        finally:
            if tmp.exists():
                tmp.unlink()
        _copy_dependencies(src, dst, UsdUtils)
    except MeshtoolError as exc:
        return FileResult(input=str(src), output=None, status=FAILED,
                          error=str(exc if exc.path else exc.with_path(str(src))),
                          seconds=time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - one line per file, the batch goes on
        return FileResult(input=str(src), output=None, status=FAILED,
                          error=f"{src}: cannot re-bake: {type(exc).__name__}: "
                                f"{' '.join(str(exc).split())}", seconds=time.perf_counter() - t0)
    return FileResult(input=str(src), output=str(dst), status=BAKED, faces=faces,
                      faces_normalize=normalize_total,
                      skip_rate=(faces - normalize_total) / faces if faces else None,
                      seconds=time.perf_counter() - t0)
