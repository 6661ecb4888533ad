"""Writing a bake: :func:`save` writes exactly a :class:`BakeResult`'s flags, with everything
else its asset carries, as PLY, glTF or GLB (atomically: temporary file, then rename).

The flags are decided before this module (:func:`meshtool.bake.bake`); here they are laid out
for the output:

* PLY from a glTF asset: the world expansion (every instance's faces, positions by the world
  matrix, normals by the inverse transpose), each face with its canonical face's flag, ORed
  with the criterion recomputed from the world-space normals as written (float32 rounding
  can push a face over the threshold; such faces are counted in the record);
* crease-split normals: vertices split so that each corner's normal is a vertex normal;
* glTF from a glTF asset: the document edited (:mod:`meshtool.io.gltf_edit`); glTF from any
  other asset: a document built from it (:mod:`meshtool.io.gltf_build`).
"""

from __future__ import annotations

import os
import warnings as _warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from ..asset import Asset, Attribute, Provenance, world_view
from ..errors import BadParameterError, MeshtoolError
from ..guard import flags_digest, skip_allowed
from ..io import gltf_build, gltf_edit
from ..io.asset_ply import WriteReport, write_asset_ply
from ..io.checksum import face_geometry_checksum
from ..io.ply_write import Blockwise
from ..io.vertex_split import split_corners, unit_placeholder
from ..mesh import Mesh
from ..kernels.tiers import TIER_PROPERTY
from .core import tiers_within
from .instances import world_normals32
from .records import SCHEMA_VERSION, BakeResult, json_safe, record_stats
from .stored import criteria_from_stored

__all__ = ["save", "SaveReport", "output_format", "split_corners", "bake_record",
           "ply_vertex_properties", "asset_of", "GLTF_LAYOUTS", "check_gltf_layout"]

OutFormat = Literal["ply", "glb", "gltf", "usd", "usda", "usdc", "same"]
GltfLayout = Literal["split", "portable", "features"]
#: The glTF layouts (docs/schema.md).
GLTF_LAYOUTS = ("split", "portable", "features")
#: PLY face properties written as another type than float32: the class as uchar.
_PLY_FACE_DTYPES = {TIER_PROPERTY: np.dtype("u1")}
_OUT_EXT = (".ply", ".gltf", ".glb", ".usd", ".usda", ".usdc")
#: OpenUSD outputs (usd-core, the optional extra meshtool[usd]).
_USD_FORMATS = ("usd", "usda", "usdc")


@dataclass(frozen=True)
class SaveReport:
    """What :func:`save` wrote (usable as the output path: ``os.fspath(report)``).

    Attributes
    ----------
    path : Path
        The output file.
    files : tuple of (path, size)
        Every file written, the output first (a .gltf's buffer, copied textures).
    dropped : tuple of str
        What the output format could not hold, and references the reader left out.
    warnings : tuple of str
    stats : dict
        The bake statistics as recorded (glTF -> PLY adds ``world_faces`` and
        ``world_faces_normalize``).
    flags_sha256 : str or None
        :func:`meshtool.guard.flags_digest` of the per-face flags as written (PLY outputs:
        the world faces of a glTF input).
    """

    path: Path
    files: tuple = ()
    dropped: tuple = ()
    warnings: tuple = ()
    stats: dict | None = None
    flags_sha256: str | None = None

    def __fspath__(self) -> str:
        return os.fspath(self.path)


def output_format(path, fmt=None) -> str:
    """The output format of ``path``: ``fmt``, which must agree with a known extension, or
    the extension's.

    Raises
    ------
    BadParameterError
        No format and an extension meshtool does not write, an unknown format, or a format
        that contradicts the extension (``format="glb"`` for ``y.ply``).
    """
    ext = os.path.splitext(str(path))[1].lower()
    if fmt in (None, "same"):
        if ext in _OUT_EXT:
            return ext[1:]
        raise BadParameterError(f"cannot tell the output format from extension {ext!r}", path)
    if fmt not in ("ply", "gltf", "glb") + _USD_FORMATS:
        raise BadParameterError(f"unknown output format {fmt!r}; choose ply, glb, gltf, usd, "
                                "usda, usdc or same")
    if ext in _OUT_EXT and ext[1:] != fmt:
        raise BadParameterError(f"format {fmt!r} contradicts the extension {ext!r} of the "
                                "output path", path)
    return fmt


def check_gltf_layout(layout) -> None:
    """Raise :class:`BadParameterError` unless ``layout`` is one of :data:`GLTF_LAYOUTS`."""
    if layout not in GLTF_LAYOUTS:
        raise BadParameterError(f"unknown glTF layout {layout!r}; choose split, portable or "
                                "features")


def _input_stamp(path) -> dict | None:
    try:
        st = os.stat(path)
    except (OSError, TypeError):
        return None
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns}


def bake_record(result: BakeResult, source=None) -> dict:
    """The record written into an output: schema, parameters, statistics (no timings), the
    input's name, size and mtime (what a rerun compares)."""
    rec = {"schema": SCHEMA_VERSION, "parameters": result.params.to_json(),
           "stats": record_stats(result.stats.to_json())}
    if source is not None:
        rec["input"] = {"name": os.path.basename(str(source)), **(_input_stamp(source) or {})}
    return json_safe(rec)


def ply_vertex_properties(vertex_attributes: dict, n_vertices: int) -> dict:
    """Flatten a Mesh's ``vertex_attributes`` into scalar PLY vertex properties.

    Colours (``color``, ``colors``, ``rgba``, ``vertex_colors``; (V, 3|4)) become
    ``red green blue [alpha]`` (uchar when integer, else float), texture coordinates
    (``texcoord``, ``uv``, ``texcoord_0``; (V, 2)) become ``s t``; other (V, k) arrays
    become ``NAME_0 .. NAME_k-1``; 1-D arrays keep their name. Floats are written as float32
    (like the positions), 64-bit integers as int32. Names that would clash with
    ``x y z nx ny nz`` are dropped.
    """
    out: dict = {}
    reserved = {"x", "y", "z", "nx", "ny", "nz"}
    for key, arr in (vertex_attributes or {}).items():
        a = _mesh_attr_array(arr, n_vertices)
        if a is None:
            continue
        names = _mesh_attr_names(str(key), a)
        cols = [a] if a.ndim == 1 else [a[:, i] for i in range(a.shape[1])]
        for nm, col in zip(names, cols):
            # PLY headers are ASCII: a non-ASCII name (e.g. a corrupt input's) is dropped
            if nm in reserved or nm in out or not (nm.isascii() and nm.isidentifier()):
                continue
            out[nm] = np.ascontiguousarray(col)
    return out


def _mesh_attr_array(arr, n_vertices):
    a = np.asarray(arr)
    if a.ndim == 0 or len(a) != n_vertices or a.dtype.kind not in "uif" or a.ndim > 2:
        return None
    if a.dtype in (np.int64, np.uint64):
        a = a.astype(np.int32)
    if a.dtype.kind == "f" and a.dtype != np.float32:   # float32 like the positions
        a = a.astype(np.float32)
    return a


_COLOR_KEYS = ("color", "colors", "rgba", "rgb", "vertex_colors", "color_0")
_UV_KEYS = ("texcoord", "uv", "texcoord_0", "st")


def _mesh_attr_names(key: str, a) -> list:
    lk = key.lower()
    if a.ndim == 1:
        return [key]
    if lk in _COLOR_KEYS and a.shape[1] in (3, 4):
        return ["red", "green", "blue", "alpha"][: a.shape[1]]
    if lk in _UV_KEYS and a.shape[1] == 2:
        return ["s", "t"]
    return [f"{key}_{i}" for i in range(a.shape[1])]


def asset_of(mesh: Mesh) -> Asset:
    """The mesh's asset, or one made from a mesh built in memory (its ``vertex_attributes``
    flattened as :func:`ply_vertex_properties` does, positions float32)."""
    a = mesh.asset
    if a is not None and a.n_vertices == mesh.n_vertices and a.n_faces == mesh.n_faces:
        return a
    attrs = []
    for key, arr in (mesh.vertex_attributes or {}).items():
        v = _mesh_attr_array(arr, mesh.n_vertices)
        if v is None:
            continue
        names = _mesh_attr_names(str(key), v)
        cols = [v] if v.ndim == 1 else [v[:, i] for i in range(v.shape[1])]
        lk = str(key).lower()
        kind = "color" if lk in _COLOR_KEYS else "uv" if lk in _UV_KEYS else "scalar"
        for nm, col in zip(names, cols):
            attrs.append(Attribute(nm, "vertex", np.ascontiguousarray(col), kind=kind))
    prov = Provenance(path=mesh.path or "", format="ply")
    if a is not None:                                   # shapes changed: keep what still fits
        prov = Provenance(path=a.path, format="ply", encoding=a.provenance.encoding)
    return Asset(vertices=mesh.vertices, faces=mesh.faces, normals=None, provenance=prov,
                 position_dtype=np.float32, attributes=tuple(_dedupe(attrs)),
                 warnings=mesh.warnings)


def _dedupe(attrs):
    seen = set()
    for a in attrs:
        if a.name in seen or a.name in ("x", "y", "z", "nx", "ny", "nz") or \
                not (a.name.isascii() and a.name.isidentifier()):
            continue
        seen.add(a.name)
        yield a


def _quality(eta):
    """The PLY ``quality`` of eta values: float32, +inf as the float32 maximum."""
    with np.errstate(over="ignore"):
        return np.fmin(eta, np.finfo(np.float32).max, dtype=np.float32)


def _face_columns(eta, bound, normalize, highlight, tier=None) -> dict:
    # the writer casts each block to float32 (as astype would): no (F,) float32 copies here.
    # quality = eta in float32 with +inf (undefined, or beyond float32) as the float32
    # maximum, computed a block at a time by the writer
    cols = {"eta": eta, "bound": bound, "normalize": normalize,
            "quality": Blockwise(eta, _quality)}
    if highlight is not None:
        cols["highlight"] = highlight
    if tier is not None:                # uchar (write_asset_ply's face_dtypes)
        cols[TIER_PROPERTY] = np.asarray(tier, dtype=np.uint8)
    return cols


def _tier_record(record: dict, result: BakeResult) -> dict:
    """The record with ``"tiers"``: the method names in class order (PLY ``tier``)."""
    if result.tier is None:
        return record
    return {**record, "tiers": list(result.tier_methods)}


def _save_ply(result: BakeResult, asset: Asset, path, record) -> tuple:
    if asset.instances:
        return _save_ply_world(result, asset, path, record)
    faces, vertices, rows = asset.faces, asset.vertices, None
    vn = result.vertex_normals
    if vn is None:
        faces, rows, vn = split_corners(asset.faces, result.corner_normals)
        vertices = asset.vertices[rows]
    cols = _face_columns(result.eta, result.bound, result.normalize, result.highlight,
                         result.tier)
    record = {**_tier_record(record, result),                # the checksum (for verify),
              "checksum": _checksum_while_writing(faces, vertices, vn)}   # during the write
    report = write_asset_ply(path, asset, vertices=vertices, vertex_normals32=vn, faces=faces,
                             face_columns=cols, vertex_rows=rows, record=record,
                             face_dtypes=_PLY_FACE_DTYPES)
    return report, dict(record.get("stats") or {}), result.normalize


def _checksum_while_writing(faces, vertices, vn):
    """The record's geometry checksum, computed on another thread while the PLY body is
    written (:class:`meshtool.io.ply_write.Pending`; at 21M faces it took 0.33 s of the
    write's 1.2 s on two threads). It gets every kernel thread: a large output is written
    with ``O_DIRECT``, where the writing thread mostly waits (write stage 0.62 s against
    0.69 s with one thread fewer, medians of 5)."""
    from ..io.checksum import checksum_placeholder
    from ..io.ply_write import Pending
    from ..kernels.jit import get_num_threads, overlapped
    return Pending(checksum_placeholder(len(faces)),
                   overlapped(face_geometry_checksum, faces, vertices, vn,
                              threads=get_num_threads()))


def _save_ply_world(result: BakeResult, asset: Asset, path, record) -> tuple:
    """glTF -> PLY: the world expansion of the canonical flags."""
    wv = world_view(asset, morph=False)
    fc = wv.face_canonical
    n_w = wv.n_faces
    corner_order = None
    if wv.face_mirrored is not None:
        corner_order = np.where(wv.face_mirrored[:, None], [0, 2, 1], [0, 1, 2])
    if result.vertex_normals is not None:
        vn = np.empty((len(wv.vertices), 3), dtype=np.float32)
        for k, inst in enumerate(asset.instances):
            sel = wv.vertex_instance == k
            if sel.any():
                vn[sel] = world_normals32(result.vertex_normals[wv.vertex_canonical[sel]],
                                          inst.matrix)
        vn = unit_placeholder(vn)[0]
        faces, vertices, rows = wv.faces, wv.vertices, wv.vertex_canonical
        crit = criteria_from_stored(faces, vn, None, criterion=result.params.criterion)
    else:
        cn = np.empty((n_w, 3, 3), dtype=np.float32)
        src = result.corner_normals[fc]
        if corner_order is not None:
            src = np.take_along_axis(src, corner_order[:, :, None], axis=1)
        for k, inst in enumerate(asset.instances):
            sel = wv.face_instance == k
            if sel.any():
                cn[sel] = world_normals32(src[sel], inst.matrix)
        cn = unit_placeholder(cn.reshape(-1, 3))[0].reshape(n_w, 3, 3)
        faces, vrows, vn = split_corners(wv.faces, cn)
        vertices = wv.vertices[vrows]
        rows = wv.vertex_canonical[vrows]
        crit = criteria_from_stored(wv.faces, None, cn, criterion=result.params.criterion)
    value = crit.get(result.params.criterion)
    normalize = result.normalize[fc] | ~skip_allowed(value, result.params.threshold)
    extra = int(np.count_nonzero(normalize & ~result.normalize[fc]))
    highlight = None if result.highlight is None else result.highlight[fc]
    stats = dict(record.get("stats") or {})
    stats.update(world_faces=n_w, world_faces_normalize=int(np.count_nonzero(normalize)),
                 world_faces_normalize_rounding=extra)
    tier = None
    if result.tier is not None:      # the canonical class, or the world normals' if costlier
        tier = _world_tiers(result, fc, crit.bound, faces, vn, normalize)
        normalize = tier != 0 if result.tier_methods[0] == "none" else normalize
        counts = np.bincount(tier.astype(np.int64), minlength=len(result.tier_methods))
        stats["world_faces_tier"] = {m: int(c) for m, c in zip(result.tier_methods, counts)}
    record = {**_tier_record(record, result), "stats": stats,   # as written, for verify
              "checksum": face_geometry_checksum(faces, vertices, vn)}
    cols = _face_columns(crit.eta, crit.bound, normalize, highlight, tier)
    report = write_asset_ply(path, asset, vertices=vertices, vertex_normals32=vn, faces=faces,
                             face_columns=cols, vertex_rows=rows, face_rows=fc,
                             corner_order=corner_order, record=record,
                             face_dtypes=_PLY_FACE_DTYPES)
    dropped = list(report.dropped) + gltf_edit.ply_dropped(asset)
    return WriteReport(files=report.files, dropped=tuple(dropped),
                       warnings=report.warnings), stats, normalize


def _world_tiers(result: BakeResult, fc, world_bound, faces, vn32, normalize) -> np.ndarray:
    """World faces' classes: the larger of the canonical face's class and the class the
    world normals as written give (diffuse; float32 rounding can make a face's bound larger
    under an instance)."""
    from ..criteria import face_criteria
    excess = face_criteria(vertex_normals=vn32, faces=faces, criteria=["excess"],
                           dtype=np.float64).excess
    world = tiers_within(np.asarray(world_bound, np.float64), np.asarray(excess, np.float64),
                         normalize, methods=result.tier_methods,
                         threshold=result.params.threshold)
    return np.maximum(result.tier[fc], world).astype(np.int8)


def save(*args, format: OutFormat | None = None,
         gltf_layout: GltfLayout = "split", source=None,
         record_extra: dict | None = None) -> SaveReport:
    """Write a bake's result with its flags: ``save(result, path)``.

    Parameters
    ----------
    result : BakeResult
        From :func:`meshtool.bake.bake`; its mesh's asset gives everything else the output
        carries. (``save(mesh, result, path)`` is the deprecated earlier form: a
        DeprecationWarning, then the same.)
    path : str or PathLike
        Output file; its extension gives the format unless ``format`` is given.
    format : {"ply", "glb", "gltf"}, optional
        Must agree with the extension when the extension is one meshtool writes.
    gltf_layout : {"split", "portable", "features"}
        glTF only: two primitives per primitive (default); unwelded with ``_ETA`` and
        ``_NORMALIZE`` vertex attributes; or the flag as an EXT_mesh_features feature ID
        (``_FEATURE_ID_0``, vertices split only where the flags differ) with ``_ETA`` and
        ``_BOUND`` as EXT_structural_metadata property attributes (docs/schema.md).
    source : path, optional
        The input file, recorded (name, size, mtime) so that reruns can skip up-to-date
        outputs; default: the mesh's path.
    record_extra : dict, optional
        Merged into the output's record.

    Returns
    -------
    SaveReport
        ``os.fspath(report)`` is the output path; ``report.dropped`` lists what the format
        could not hold.

    Raises
    ------
    BadParameterError
        Wrong arguments, a format that contradicts the extension, or the output is the input.
    MeshtoolError
        The file cannot be written.
    """
    given = None
    if len(args) == 3:
        given, result, path = args
        mesh = given
        _warnings.warn("save(mesh, result, path) is deprecated; use save(result, path) (the "
                       "result knows its mesh)", DeprecationWarning, stacklevel=2)
        if not isinstance(result, BakeResult):
            raise BadParameterError("save(mesh, result, path): result must be a BakeResult")
        if result.mesh is not mesh and result.mesh.n_faces != mesh.n_faces:
            raise BadParameterError(
                f"result is for a mesh of {result.mesh.n_faces} faces, not {mesh.n_faces}",
                path)
    elif len(args) == 2:
        result, path = args
    else:
        raise BadParameterError("save takes (result, path)")
    if not isinstance(result, BakeResult):
        raise BadParameterError(f"save(result, path): result must be a BakeResult, got "
                                f"{type(result).__name__}")
    path = Path(path)
    fmt = output_format(path, format)
    check_gltf_layout(gltf_layout)
    mesh = result.mesh
    if source is None:
        source = given.path if given is not None and given.path else mesh.path
    if source is not None and os.path.exists(str(source)) and _same_file(source, path):
        raise BadParameterError(f"refusing to overwrite the input {source}", path)
    asset = asset_of(mesh)
    record = {**bake_record(result, source), **json_safe(record_extra or {})}
    try:
        if fmt == "ply":
            report, stats, written = _save_ply(result, asset, path, record)
            digest = flags_digest(written)
        elif fmt in _USD_FORMATS:
            return _save_usd(result, path, fmt, source, asset)
        else:
            digest = None
            record["layout"] = gltf_layout
            arrays = dict(normalize=result.normalize, eta=result.eta, bound=result.bound,
                          highlight=result.highlight,
                          vertex_normals32=result.vertex_normals,
                          corner_normals32=result.corner_normals, tier=result.tier,
                          tier_names=result.tier_methods)
            record = _tier_record(record, result)
            if asset.provenance.document is not None:
                report = gltf_edit.write_baked(
                    path, asset, fmt=fmt, layout=gltf_layout, params=result.params.to_json(),
                    meshes_transform_warning=result.meshes_transform_warning, record=record,
                    **arrays)
            else:
                report = gltf_build.write_built(path, asset, fmt=fmt, layout=gltf_layout,
                                                params=result.params.to_json(), record=record,
                                                **arrays)
            stats = dict(record.get("stats") or {})
    except MeshtoolError:
        raise
    except OSError as exc:
        raise MeshtoolError(f"cannot write: {exc.strerror or exc}", path) from exc
    return SaveReport(path=path, files=report.files,
                      dropped=tuple(asset.dropped) + tuple(report.dropped),
                      warnings=tuple(report.warnings), stats=stats, flags_sha256=digest)


def _save_usd(result: BakeResult, path: Path, fmt: str, source, asset: Asset) -> SaveReport:
    """The bake as an OpenUSD stage (:func:`meshtool.usd_export.stage_input_from_bake`, the
    writer :func:`meshtool.io.usd_write.write_usd`; docs/schema.md, OpenUSD)."""
    from ..io.usd_write import write_usd
    from ..usd_export import stage_input_from_bake
    rep = write_usd(path, stage_input_from_bake(result.mesh, result, source=source), fmt=fmt)
    files = tuple((str(f), os.path.getsize(f)) for f in (rep.path, *rep.textures))
    return SaveReport(path=path, files=files,
                      dropped=tuple(asset.dropped) + tuple(rep.dropped), warnings=(),
                      stats=record_stats(result.stats.to_json()), flags_sha256=None)


def _same_file(a, b) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)
