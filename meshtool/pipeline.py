"""The bake of one mesh: normals -> criteria -> flags -> file.

Stages (each a function of plain records)::

    mesh = meshtool.load(path)                       # Mesh: file face order, corner normals
    result = bake(mesh, criterion="eta")             # BakeResult: per-face eta, bound, flags
    save(mesh, result, "out.ply")                    # PLY / glTF / GLB, atomic

The batch of files (``bake_files``, ``FileResult``, ...) is :mod:`meshtool.batch`; its names
still resolve here.

The flags are computed from the normals exactly as they are written (float32), so a reader
that recomputes the criteria from the file's normals gets the same flags (docs/schema.md).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from .errors import BadParameterError, MeshtoolError
from .io.checksum import face_geometry_checksum
from .mesh import Mesh

__all__ = ["bake", "save", "BakeResult", "BakeStats", "BakeParameters", "SCHEMA_VERSION"]

#: Version tag written into every output (PLY header record, glTF extras).
SCHEMA_VERSION = "meshtool/1"

Criterion = Literal["eta", "eta-quadratic", "eta-linear", "bound"]
NormalsMode = Literal["auto", "file", "area", "angle", "uniform"]
OutFormat = Literal["ply", "glb", "gltf", "same"]

#: Faces per chunk when gathering corner normals for the criteria (bounds peak memory).
CHUNK_FACES = 1 << 20


# --------------------------------------------------------------------------- records

@dataclass(frozen=True)
class BakeParameters:
    """Everything that decides the flags; recorded in every output and compared on reruns."""

    criterion: str = "eta"
    threshold: float = 0.005
    normals: str = "auto"
    crease_angle_deg: float | None = None
    scene: str | None = None          # content hash of the scene file, None without a scene
    normal_bits: int | None = None    # decide for N-bit snorm normals (gltfpack -vn N)

    def __post_init__(self):
        from .criteria import CRITERIA
        if self.criterion not in CRITERIA:
            raise BadParameterError(
                f"unknown criterion {self.criterion!r}; choose from {', '.join(CRITERIA)}")
        from .guard import check_threshold
        from .normals import check_crease_angle
        object.__setattr__(self, "threshold", check_threshold(self.threshold))
        if self.normals not in ("auto", "file", "area", "angle", "uniform"):
            raise BadParameterError(
                f"unknown normals mode {self.normals!r}; choose from auto, file, area, angle, uniform")
        object.__setattr__(self, "crease_angle_deg", check_crease_angle(self.crease_angle_deg))
        from .guard import check_normal_bits
        object.__setattr__(self, "normal_bits", check_normal_bits(self.normal_bits))

    def to_json(self) -> dict:
        """The record's parameters; ``normal_bits`` only when set (records written before
        the option existed stay equal, so resume keeps their outputs)."""
        d = asdict(self)
        if d["normal_bits"] is None:
            del d["normal_bits"]
        return d


@dataclass(frozen=True)
class BakeStats:
    """Per-mesh statistics of a bake (what summary.json and the report show).

    Attributes
    ----------
    faces, vertices : int
        Counts of the mesh baked (vertices before any crease split).
    faces_normalize : int
        Faces with normalize = 1 (the renderer must renormalize).
    faces_skip : int
        Faces that may skip normalization.
    skip_rate : float
        ``faces_skip / faces`` (0 for an empty mesh).
    skip_rate_area : float
        Fraction of the surface area that may skip (0 when the total area is 0).
    faces_undefined : int
        Faces whose criterion is undefined (+inf: zero or non-finite normal).
    faces_degenerate : int
        Zero-area faces or faces with a repeated vertex (always normalize = 1).
    faces_highlight : int or None
        Faces where a highlight is possible (None when nothing specular was evaluated).
    eta_max, eta_mean : float or None
        Over faces with a finite eta (None when there is none).
    normals_source : str
        Where the normals came from (``Mesh.normals_source``).
    effects : dict
        What the guard evaluated and the seconds each took.
    seconds : dict
        Seconds per stage of :func:`bake` (``normals``, ``criteria``, ``decide``).
    """

    faces: int
    vertices: int
    faces_normalize: int
    faces_skip: int
    skip_rate: float
    skip_rate_area: float
    faces_undefined: int
    faces_degenerate: int
    faces_highlight: int | None
    eta_max: float | None
    eta_mean: float | None
    normals_source: str
    effects: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return _json_safe(asdict(self))


@dataclass(frozen=True, eq=False)
class BakeResult:
    """The per-face outcome of :func:`bake`, keyed by the mesh's face index.

    Attributes
    ----------
    eta : (F,) float64
        Paper eq. (1) from the stored (float32) normals; +inf where undefined.
    bound : (F,) float64
        Exact worst relative diffuse error; +inf where undefined.
    value : (F,) float64
        The chosen criterion's values (``eta`` itself for ``criterion="eta"``).
    normalize : (F,) bool
        True = the renderer must renormalize on this face.
    highlight : (F,) bool or None
        True = a highlight is possible (None when no specular material was evaluated).
    vertex_normals : (V, 3) float32 or None
        The normals written with the flags (None when corners were split at creases).
    corner_normals : (F, 3, 3) float32 or None
        The written corner normals when ``vertex_normals`` is None.
    mesh : Mesh
        The mesh that was baked (its normals may have been recomputed for ``normals=``).
    params : BakeParameters
    stats : BakeStats
    warnings : tuple of str
    """

    eta: np.ndarray
    bound: np.ndarray
    value: np.ndarray
    normalize: np.ndarray
    highlight: np.ndarray | None
    vertex_normals: np.ndarray | None
    corner_normals: np.ndarray | None
    mesh: Mesh
    params: BakeParameters
    stats: BakeStats
    warnings: tuple = ()


def _json_safe(obj):
    """Replace non-finite floats by None and numpy scalars by Python ones (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    return obj


# --------------------------------------------------------------------------- the bake

def _criteria_module():
    try:
        from .kernels import criteria_fast as fast
        if hasattr(fast, "face_eta") and hasattr(fast, "face_bound"):
            return fast
    except ImportError:  # pragma: no cover
        pass
    from .kernels import criteria as ref
    return ref


def stored_normals(mesh: Mesh) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The normals as they will be written: float32 per vertex, or per corner after a crease split.

    Returns
    -------
    vertex_normals : (V, 3) float32 or None
    corner_normals : (F, 3, 3) float32 or None (only when ``vertex_normals`` is None)
    """
    if mesh.vertex_normals is not None:
        return np.ascontiguousarray(mesh.vertex_normals, dtype=np.float32), None
    return None, np.ascontiguousarray(mesh.corner_normals, dtype=np.float32)


def criteria_from_stored(faces, vertex_normals32=None, corner_normals32=None, *,
                         criterion: str = "eta"):
    """Per-face criteria from float32 normals, evaluated in float64.

    ``eta`` and ``bound`` come from one compiled pass that reads the normals through the
    faces (no (F, 3, 3) gather); another criterion is evaluated on corner normals gathered in
    chunks of :data:`CHUNK_FACES` faces.

    Parameters
    ----------
    faces : (F, 3) int
    vertex_normals32 : (V, 3) float32, optional
    corner_normals32 : (F, 3, 3) float32, optional (when ``vertex_normals32`` is None)
    criterion : str
        Also evaluated when it is not ``eta`` or ``bound``.

    Returns
    -------
    FaceCriteria
        ``eta``, ``bound`` and the chosen criterion filled (float64, +inf where undefined);
        the other fields are None.
    """
    from .criteria import CRITERIA, FaceCriteria
    from .kernels.bake_stats import face_eta_bound_stored
    field_name = CRITERIA[criterion]
    faces = np.asarray(faces)
    n = len(faces)
    # eta and bound in one compiled pass that reads the float32 normals through the faces
    eta, bound = face_eta_bound_stored(faces, vertex_normals32, corner_normals32)
    extra = None
    if field_name not in ("eta", "bound"):   # another criterion: gathered in chunks
        from .kernels import criteria as ref
        mod = _criteria_module()
        extra_fn = getattr(mod, "face_" + field_name, None) or getattr(ref, "face_" + field_name)
        extra = np.empty(n)
        buf = np.empty((min(n, CHUNK_FACES), 3, 3))
        for s in range(0, n, CHUNK_FACES):
            e = min(n, s + CHUNK_FACES)
            cn = buf[: e - s]
            if vertex_normals32 is not None:
                cn[...] = vertex_normals32[faces[s:e]]
            else:
                cn[...] = corner_normals32[s:e]
            extra[s:e] = extra_fn(cn)
    kw = {"eta": eta, "bound": bound, "eta_naive": None, "eta_linear": None,
          "eta_quadratic": None}
    if extra is not None:
        kw[field_name] = extra
    return FaceCriteria(**kw)


def _renormal(mesh: Mesh, normals: str | None, crease_angle_deg):
    """Recompute the mesh's normals when ``normals``/``crease_angle_deg`` ask for it."""
    if normals is None and crease_angle_deg is None:
        return mesh
    from .io.base import RawMesh
    from .normals import compute_normals
    raw = RawMesh(vertices=mesh.vertices, faces=mesh.faces, normals=mesh.authored_normals,
                  format=mesh.format or "ply", path=mesh.path or "",
                  vertex_attributes=dict(mesh.vertex_attributes), face_source=mesh.face_source,
                  warnings=list(mesh.warnings))
    return compute_normals(raw, normals=normals or "auto", crease_angle_deg=crease_angle_deg)


def bake(mesh, *, criterion: Criterion = "eta", threshold: float | None = None,
         normals: NormalsMode | None = None, crease_angle_deg: float | None = None,
         scene=None, normal_bits: int | None = None) -> BakeResult:
    """Compute the per-face flags of a mesh.

    Parameters
    ----------
    mesh : Mesh or path
        A :class:`~meshtool.mesh.Mesh` (from :func:`meshtool.load`) or a file path (loaded
        with ``normals`` and ``crease_angle_deg``).
    criterion : {"eta", "eta-quadratic", "eta-linear", "bound"}
        Which value is compared with ``threshold`` (``eta`` = paper eq. 1).
    threshold : float, optional
        A face may skip normalization where its value is at most this (and the guard agrees).
        Default: the scene's diffuse budget with a scene, else 0.005.
    normals : {"auto", "file", "area", "angle", "uniform"}, optional
        When given with a Mesh, its normals are recomputed that way (None keeps them).
    crease_angle_deg : float, optional
        Split corner normals at sharper edges (computed normals only).
    scene : meshtool.scene.Scene, optional
        Enables the specular guard (lights, cameras, materials).
    normal_bits : {8, 10, 12, 16}, optional
        Decide for the normals as they will be after N-bit snorm quantization (gltfpack
        ``-vn N``; 8 is its default) as well as for the float32 ones written: a face skips
        only where the exact bound of its quantized normals is within the threshold too
        (:func:`meshtool.guard.decide_normalize`, docs/numerics.md).

    Returns
    -------
    BakeResult

    Raises
    ------
    MeshtoolError
        Bad parameters (``BadParameterError``) or a mesh that cannot be processed.

    Examples
    --------
    >>> import numpy as np, meshtool
    >>> from meshtool.mesh import Mesh
    >>> n = np.tile([0.0, 0.0, 1.0], (1, 3, 1))
    >>> m = Mesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 2]],
    ...          corner_normals=n, vertex_normals=n[0])
    >>> r = meshtool.bake(m)
    >>> bool(r.normalize[0]), float(r.eta[0]), r.stats.skip_rate
    (False, 0.0, 1.0)
    """
    from .scene import as_scene
    scene = as_scene(scene)
    if not isinstance(mesh, (Mesh, str, os.PathLike)):
        from .errors import describe_value
        raise BadParameterError(f"mesh must be a Mesh or a file path, got "
                                f"{describe_value(mesh, typed=True)}")
    threshold = _threshold_for(threshold, scene)
    params = BakeParameters(criterion=criterion, threshold=threshold,
                            normals=normals or "auto", crease_angle_deg=crease_angle_deg,
                            scene=None if scene is None else _scene_tag(scene),
                            normal_bits=normal_bits)
    t0 = time.perf_counter()
    if not isinstance(mesh, Mesh):
        from .loading import load
        mesh = load(mesh, normals=normals or "auto",   # a path: the default normals policy
                    crease_angle_deg="auto" if crease_angle_deg is None else crease_angle_deg)
    else:
        mesh = _renormal(mesh, normals, crease_angle_deg)
    t1 = time.perf_counter()
    vn32, cn32 = stored_normals(mesh)
    crit = criteria_from_stored(mesh.faces, vn32, cn32, criterion=criterion)
    t2 = time.perf_counter()
    from .guard import decide_normalize
    kw = {}
    if scene is not None:   # the highlight test reads the normals: give it the stored ones
        kw["corner_normals"] = (vn32.astype(np.float64)[mesh.faces] if vn32 is not None
                                else cn32.astype(np.float64))
    if params.normal_bits is not None:   # the stored normals, quantized by the guard
        kw.update(normal_bits=params.normal_bits, faces=mesh.faces, vertex_normals32=vn32)
        kw.setdefault("corner_normals", cn32)
    decision = decide_normalize(crit, criterion=criterion, threshold=params.threshold,
                                face_degenerate=mesh.face_degenerate, scene=scene, mesh=mesh,
                                **kw)
    t3 = time.perf_counter()
    normalize = np.asarray(decision.normalize, dtype=bool)
    highlight = None if decision.highlight is None else np.asarray(decision.highlight, dtype=bool)
    value = crit.get(criterion)
    stats = _stats(mesh, crit.eta, value, normalize, highlight, dict(decision.effects),
                   {"normals": t1 - t0, "criteria": t2 - t1, "decide": t3 - t2})
    return BakeResult(eta=crit.eta, bound=crit.bound, value=value, normalize=normalize,
                      highlight=highlight, vertex_normals=vn32, corner_normals=cn32, mesh=mesh,
                      params=params, stats=stats, warnings=tuple(mesh.warnings))


def _threshold_for(threshold, scene) -> float:
    """The explicit threshold, else the scene's diffuse budget, else 0.005."""
    if threshold is not None:
        return threshold
    if scene is not None and getattr(scene, "diffuse_budget", None) is not None:
        return float(scene.diffuse_budget)
    return 0.005


def _scene_tag(scene) -> str:
    tag = getattr(scene, "source_hash", None) or getattr(scene, "path", None)
    return str(tag) if tag else "scene"


def _stats(mesh, eta, value, normalize, highlight, effects, seconds) -> BakeStats:
    n = mesh.n_faces
    n_norm = int(np.count_nonzero(normalize))
    skip = ~normalize
    areas = mesh.face_areas()        # compiled, scale-robust (no overflow at 1e100)
    total = float(areas.sum())
    skip_area = float(np.add.reduce(areas, where=skip)) if n else 0.0  # no BLAS (np.dot)
    del areas
    finite = np.isfinite(eta)
    eta_f = eta[finite]
    return BakeStats(
        faces=n, vertices=mesh.n_vertices, faces_normalize=n_norm, faces_skip=n - n_norm,
        skip_rate=(n - n_norm) / n if n else 0.0,
        skip_rate_area=skip_area / total if total > 0 else 0.0,
        faces_undefined=int(np.count_nonzero(~np.isfinite(value))),
        faces_degenerate=int(np.count_nonzero(mesh.face_degenerate)),
        faces_highlight=None if highlight is None else int(np.count_nonzero(highlight)),
        eta_max=float(eta_f.max()) if eta_f.size else None,
        eta_mean=float(eta_f.mean()) if eta_f.size else None,
        normals_source=mesh.normals_source, effects=effects, seconds=seconds)


# --------------------------------------------------------------------------- writing

_GLTF_FORMATS = ("gltf", "glb")


def _format_for(path, fmt) -> str:
    ext = os.path.splitext(str(path))[1].lower()
    if fmt in (None, "same"):
        if ext in (".ply", ".gltf", ".glb"):
            return ext[1:]
        raise BadParameterError(f"cannot tell the output format from extension {ext!r}", path)
    if fmt not in ("ply", "gltf", "glb"):
        raise BadParameterError(f"unknown output format {fmt!r}; choose ply, glb, gltf or same")
    return fmt


def _input_stamp(path) -> dict | None:
    try:
        st = os.stat(path)
    except (OSError, TypeError):
        return None
    return {"size": st.st_size, "mtime_ns": st.st_mtime_ns}


def _record(result: BakeResult, source=None) -> dict:
    from .io.base import record_stats
    rec = {"schema": SCHEMA_VERSION, "parameters": result.params.to_json(),
           "stats": record_stats(result.stats.to_json())}
    if source is not None:
        rec["input"] = {"name": os.path.basename(str(source)), **(_input_stamp(source) or {})}
    return _json_safe(rec)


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
        a = np.asarray(arr)
        if a.ndim == 0 or len(a) != n_vertices or a.dtype.kind not in "uif" or a.ndim > 2:
            continue
        if a.dtype == np.int64 or a.dtype == np.uint64:
            a = a.astype(np.int32)
        if a.dtype.kind == "f" and a.dtype != np.float32:   # float32 like the positions
            a = a.astype(np.float32)
        lk = str(key).lower()
        if a.ndim == 1:
            names = [str(key)]
            cols = [a]
        elif lk in ("color", "colors", "rgba", "rgb", "vertex_colors", "color_0") and a.shape[1] in (3, 4):
            names = ["red", "green", "blue", "alpha"][: a.shape[1]]
            cols = [a[:, i] for i in range(a.shape[1])]
        elif lk in ("texcoord", "uv", "texcoord_0", "st") and a.shape[1] == 2:
            names = ["s", "t"]
            cols = [a[:, 0], a[:, 1]]
        else:
            names = [f"{key}_{i}" for i in range(a.shape[1])]
            cols = [a[:, i] for i in range(a.shape[1])]
        for nm, col in zip(names, cols):
            # PLY headers are ASCII: a non-ASCII name (e.g. a corrupt input's) is dropped
            if nm in reserved or nm in out or not (nm.isascii() and nm.isidentifier()):
                continue
            out[nm] = np.ascontiguousarray(col)
    return out


def split_corners(faces, corner_normals32):
    """Split vertices so that each corner's normal is a vertex normal (crease-split normals).

    Every used vertex keeps one place, in vertex order, with the normal of its first corner;
    each other distinct normal at a vertex becomes one new vertex after them. Linear in the
    corners except for the (few) corners whose normal differs from their vertex's first.

    Parameters
    ----------
    faces : (F, 3) int
    corner_normals32 : (F, 3, 3) float32

    Returns
    -------
    new_faces : (F, 3) int64
    source_vertex : (V', ) int64
        The original vertex of every new vertex.
    vertex_normals32 : (V', 3) float32
    """
    faces = np.asarray(faces, dtype=np.int64)
    n = len(faces)
    cn = np.ascontiguousarray(corner_normals32, dtype=np.float32).reshape(-1, 3)
    if n == 0:
        return faces.reshape(0, 3), np.zeros(0, dtype=np.int64), cn.reshape(0, 3)
    fv = faces.reshape(-1)
    nc = len(fv)
    first = np.full(int(fv.max()) + 1, nc, dtype=np.int64)
    np.minimum.at(first, fv, np.arange(nc))           # each vertex's first corner
    used = first < nc
    bits = cn.view(np.uint32)
    other = (bits != bits[first[fv]]).any(axis=1)     # a normal other than the first's
    ids = (np.cumsum(used) - 1)[fv]
    source_vertex = np.flatnonzero(used)
    normals = cn[first[source_vertex]]
    if other.any():
        oc = np.flatnonzero(other)
        hi = (fv[oc] >> 32).astype(np.uint32)
        cols = [hi[:, None]] if hi.any() else []
        key = np.ascontiguousarray(np.concatenate(
            cols + [fv[oc].astype(np.uint32)[:, None], bits[oc]], axis=1))
        kv = key.view(np.dtype((np.void, key.dtype.itemsize * key.shape[1]))).ravel()
        _, firsto, inverse = np.unique(kv, return_index=True, return_inverse=True)
        ids[oc] = len(source_vertex) + inverse.ravel()
        source_vertex = np.concatenate([source_vertex, fv[oc][firsto]])
        normals = np.concatenate([normals, cn[oc][firsto]])
    return ids.reshape(n, 3), source_vertex, normals


def _ply_face_properties(result: BakeResult) -> dict:
    # the writer casts each block to float32 (as astype would): no (F,) float32 copies here.
    # quality = eta in float32 with +inf (undefined, or beyond float32) as the float32 maximum
    with np.errstate(over="ignore"):
        quality = np.fmin(result.eta, np.finfo(np.float32).max, dtype=np.float32)
    props = {"eta": result.eta, "bound": result.bound, "normalize": result.normalize,
             "quality": quality}
    if result.highlight is not None:
        props["highlight"] = result.highlight
    return props


def _save_ply(mesh: Mesh, result: BakeResult, path, source=None) -> None:
    from .io.ply_write import write_ply
    faces, vertices = mesh.faces, mesh.vertices
    vprops = ply_vertex_properties(mesh.vertex_attributes, mesh.n_vertices)
    if result.vertex_normals is not None:
        vn = result.vertex_normals
    else:
        faces, src, vn = split_corners(mesh.faces, result.corner_normals)
        vertices = mesh.vertices[src]
        vprops = {k: v[src] for k, v in vprops.items()}
    record = _record(result, source)
    record["checksum"] = face_geometry_checksum(faces, vertices, vn)   # for meshtool verify
    write_ply(path, vertices, faces, vn, face_properties=_ply_face_properties(result),
              vertex_properties=vprops, record=record)


def save(mesh: Mesh, result: BakeResult, path, *, format: OutFormat | None = None,
         gltf_layout: Literal["split", "portable"] = "split", source=None) -> Path:
    """Write a baked mesh with its flags (atomically: temporary file, then rename).

    Parameters
    ----------
    mesh : Mesh
    result : BakeResult
        From ``bake(mesh, ...)``.
    path : str or PathLike
        Output file; its extension gives the format unless ``format`` is given.
    format : {"ply", "glb", "gltf"}, optional
    gltf_layout : {"split", "portable"}
        glTF only: two primitives per primitive (default) or unwelded with ``_ETA`` and
        ``_NORMALIZE`` vertex attributes.
    source : path, optional
        The input file, recorded (name, size, mtime) so that reruns can skip up-to-date outputs.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    MeshtoolError
        The mesh and result do not match, or the file cannot be written.
    """
    path = Path(path)
    fmt = _format_for(path, format)
    if result.mesh is not mesh and result.mesh.n_faces != mesh.n_faces:
        raise BadParameterError(
            f"result is for a mesh of {result.mesh.n_faces} faces, not {mesh.n_faces}", path)
    if source is None:
        source = mesh.path
    if source is not None and os.path.exists(str(source)) and _same_file(source, path):
        raise BadParameterError(f"refusing to overwrite the input {source}", path)
    try:
        if fmt == "ply":
            _save_ply(result.mesh, result, path, source)
        else:
            from .io import gltf_write
            gltf_write.save_gltf(result.mesh, result, path, fmt=fmt, layout=gltf_layout,
                                 record=_record(result, source))
    except MeshtoolError:
        raise
    except OSError as exc:
        raise MeshtoolError(f"cannot write: {exc.strerror or exc}", path) from exc
    return path


def _same_file(a, b) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


# --------------------------------------------------------------------------- batch

#: The batch (inputs, plan, resume, executors, bake_files, summary) moved to meshtool.batch;
#: these names still resolve here, lazily (meshtool.batch imports this module).
_BATCH_NAMES = {"bake_files", "FileResult", "plan_batch", "output_path_for", "write_summary",
                "collect_inputs", "SMALL_FILE_BYTES", "GROUP_BYTES", "GROUP_FILES"}


def __getattr__(name):
    if name in _BATCH_NAMES:
        from . import batch
        return getattr(batch, name)
    raise AttributeError(f"module 'meshtool.pipeline' has no attribute {name!r}")
