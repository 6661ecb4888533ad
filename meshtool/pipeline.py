"""The bake: normals -> criteria -> flags -> files, for one mesh and for a batch of files.

Stages (each a function of plain records)::

    mesh = meshtool.load(path)                       # Mesh: file face order, corner normals
    result = bake(mesh, criterion="eta")             # BakeResult: per-face eta, bound, flags
    save(mesh, result, "out.ply")                    # PLY / glTF / GLB, atomic
    results = bake_files(["in/"], "out/", jobs=2)    # list of FileResult -> summary.json

The flags are computed from the normals exactly as they are written (float32), so a reader
that recomputes the criteria from the file's normals gets the same flags (docs/schema.md).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from .errors import BadParameterError, MeshtoolError
from .io.remote import is_url
from .mesh import Mesh

__all__ = ["bake", "save", "bake_files", "BakeResult", "BakeStats", "BakeParameters",
           "FileResult", "SCHEMA_VERSION", "output_path_for", "write_summary"]

#: Version tag written into every output (PLY header record, glTF extras).
SCHEMA_VERSION = "meshtool/1"

Criterion = Literal["eta", "eta-quadratic", "eta-linear", "bound"]
NormalsMode = Literal["auto", "file", "area", "angle", "uniform"]
OutFormat = Literal["ply", "glb", "gltf", "same"]

# --------------------------------------------------------------------------- records

@dataclass(frozen=True)
class BakeParameters:
    """Everything that decides the flags; recorded in every output and compared on reruns."""

    criterion: str = "eta"
    threshold: float = 0.005
    normals: str = "auto"
    crease_angle_deg: float | None = None
    scene: str | None = None          # content hash of the scene file, None without a scene

    def __post_init__(self):
        from .criteria import CRITERIA
        if self.criterion not in CRITERIA:
            raise BadParameterError(
                f"unknown criterion {self.criterion!r}; choose from {', '.join(CRITERIA)}")
        thr = float(self.threshold)
        if not math.isfinite(thr):
            raise BadParameterError(f"threshold must be a finite number, got {self.threshold!r}")
        object.__setattr__(self, "threshold", thr)
        if self.normals not in ("auto", "file", "area", "angle", "uniform"):
            raise BadParameterError(
                f"unknown normals mode {self.normals!r}; choose from auto, file, area, angle, uniform")
        if self.crease_angle_deg is not None:
            c = float(self.crease_angle_deg)
            if not (0 <= c <= 180):
                raise BadParameterError(f"crease angle must be in [0, 180] degrees, got {c}")
            object.__setattr__(self, "crease_angle_deg", c)

    def to_json(self) -> dict:
        return asdict(self)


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


@dataclass(frozen=True)
class FileResult:
    """One file of a batch: what summary.json lists (a failed file is data, not a crash).

    Attributes
    ----------
    input, output : str
        Paths (output None when no output path could be made).
    status : str
        ``"baked"``, ``"skipped"`` (output up to date) or ``"failed"``.
    faces, faces_normalize : int or None
    skip_rate, skip_rate_area : float or None
    faces_highlight : int or None
    seconds : float
        Wall time spent on the file in this run.
    error : str or None
        ``"PATH: reason"`` when the file failed.
    warnings : tuple of str
    effects : dict
        What the guard evaluated (and seconds), when reported.
    """

    input: str
    output: str | None
    status: str
    faces: int | None = None
    faces_normalize: int | None = None
    skip_rate: float | None = None
    skip_rate_area: float | None = None
    faces_highlight: int | None = None
    seconds: float = 0.0
    error: str | None = None
    warnings: tuple = ()
    effects: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status != "failed"

    def to_json(self) -> dict:
        d = asdict(self)
        d["warnings"] = list(self.warnings)
        return _json_safe(d)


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

    ``eta``, ``bound`` and the chosen criterion come from one compiled pass that reads the
    normals through the faces (no (F, 3, 3) gather): :func:`meshtool.face_criteria` with
    ``dtype=float64``.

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
    from .criteria import face_criteria
    want = ("eta", "bound", criterion)
    if vertex_normals32 is not None:
        return face_criteria(vertex_normals=vertex_normals32, faces=faces, criteria=want,
                             dtype=np.float64)
    return face_criteria(np.asarray(corner_normals32).reshape(-1, 3, 3), criteria=want,
                         dtype=np.float64)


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
         scene=None) -> BakeResult:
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
    threshold = _threshold_for(threshold, scene)
    params = BakeParameters(criterion=criterion, threshold=threshold,
                            normals=normals or "auto", crease_angle_deg=crease_angle_deg,
                            scene=None if scene is None else _scene_tag(scene))
    t0 = time.perf_counter()
    if not isinstance(mesh, Mesh):
        from .loading import load
        mesh = load(mesh, normals=normals or "auto", crease_angle_deg=crease_angle_deg)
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
    key = np.empty((3 * n, 4), dtype=np.uint32)
    key[:, 0] = faces.reshape(-1).astype(np.uint32)
    key[:, 1:] = np.ascontiguousarray(corner_normals32).reshape(-1, 3).view(np.uint32)
    hi = (faces.reshape(-1) >> 32).astype(np.uint32)
    k = np.concatenate([hi[:, None], key], axis=1) if hi.any() else key
    kv = np.ascontiguousarray(k).view(np.dtype((np.void, k.dtype.itemsize * k.shape[1]))).ravel()
    _, first, inverse = np.unique(kv, return_index=True, return_inverse=True)
    new_faces = inverse.reshape(n, 3).astype(np.int64)
    source_vertex = faces.reshape(-1)[first]
    normals = np.ascontiguousarray(corner_normals32).reshape(-1, 3)[first]
    return new_faces, source_vertex, normals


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
    write_ply(path, vertices, faces, vn, face_properties=_ply_face_properties(result),
              vertex_properties=vprops, record=_record(result, source))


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

def collect_inputs(inputs, *, exclude=None) -> list[tuple[Path, Path]]:
    """Expand files and folders into ``(file, relative output stem base)`` pairs.

    Folders are searched recursively for the formats meshtool reads; a file given directly
    maps to its name, a file found in a folder to its path relative to that folder.
    Files are sorted within each folder; duplicates are dropped. Files found in a folder
    under ``exclude`` (the output folder, when it lies inside an input folder) are skipped.
    An input that is a URL (``s3://bucket/meshes``) is listed through fsspec
    (:mod:`meshtool.io.remote`) and its files stay URLs (str).

    Raises
    ------
    BadParameterError
        An input does not exist.
    """
    from .io import MESH_EXTENSIONS
    out = []
    seen = set()
    ex = None if exclude is None or is_url(exclude) else os.path.realpath(exclude) + os.sep
    for item in inputs:
        if is_url(item):
            from .io.remote import list_meshes
            for q, rel in list_meshes(str(item), MESH_EXTENSIONS):
                if q not in seen and not (exclude is not None and is_url(exclude)
                                          and q.startswith(str(exclude).rstrip("/") + "/")):
                    seen.add(q)
                    out.append((q, Path(rel)))
            continue
        p = Path(item)
        if p.is_dir():
            # the output folder inside an input folder: its files are not inputs (reruns)
            skip_out = ex is not None and not (os.path.realpath(p) + os.sep).startswith(ex)
            # a dangling symlink is kept so that it is reported (error), not silently skipped
            found = sorted(q for q in p.rglob("*") if q.suffix.lower() in MESH_EXTENSIONS
                           and (q.is_file() or (q.is_symlink() and not q.exists()))
                           and not q.name.endswith(".meshtool-tmp")
                           and not (skip_out and (os.path.realpath(q.parent) + os.sep)
                                    .startswith(ex)))
            pairs = [(q, q.relative_to(p)) for q in found]
        elif p.exists():
            pairs = [(p, Path(p.name))]
        else:
            raise BadParameterError("no such file or folder", p)
        for q, rel in pairs:
            key = os.path.realpath(q)
            if key in seen:
                continue
            seen.add(key)
            out.append((q, rel))
    return out


def output_path_for(rel: Path, outdir, input_format: str, fmt: str) -> Path:
    """Output path under ``outdir`` mirroring ``rel``, with the output format's extension."""
    if fmt in (None, "same"):
        fmt = input_format if input_format in _GLTF_FORMATS else "ply"
    if is_url(outdir):
        from .io.remote import join
        return join(str(outdir), rel.with_suffix("." + fmt).as_posix())
    return Path(outdir) / rel.with_suffix("." + fmt)


def _key(path) -> str:
    """What makes two inputs or outputs the same file: the URL, or the real local path."""
    return str(path) if is_url(path) else os.path.normcase(os.path.realpath(path))


def _read_output_record(path: Path) -> dict | None:
    ext = path.suffix.lower()
    if ext == ".ply":
        from .io.ply_write import read_ply_record
        return read_ply_record(path)
    if ext in (".gltf", ".glb"):
        from .io.gltf_write import read_gltf_record
        return read_gltf_record(path)
    return None


def _up_to_date(src: Path, dst: Path, params: BakeParameters, layout: str) -> dict | None:
    """The output's record when ``dst`` is a complete meshtool output of ``src`` with ``params``."""
    try:
        if dst.stat().st_mtime_ns < src.stat().st_mtime_ns:
            return None
    except OSError:
        return None
    rec = _read_output_record(dst)
    if not rec or rec.get("schema") != SCHEMA_VERSION:
        return None
    want = _json_safe(params.to_json())
    if rec.get("parameters") != want or rec.get("layout", layout) != layout:
        return None
    stamp = _input_stamp(src)
    inp = rec.get("input") or {}
    if stamp is None or inp.get("size") != stamp["size"] or inp.get("mtime_ns") != stamp["mtime_ns"]:
        return None
    return rec


@dataclass(frozen=True)
class _Job:
    src: str
    dst: str
    params: BakeParameters
    fmt: str
    layout: str
    overwrite: bool
    scene: object | None    # the parsed Scene: workers need not reach the scene file
    fresh: bool = False     # the output did not exist when the batch began (executor runs)


def _file_result(src, dst, status, t0, stats: dict | None = None, error=None, warnings=(),
                 ) -> FileResult:
    stats = stats or {}
    if error is not None:     # one line per bad file on the terminal and in summary.json
        error = str(error).replace("\r", " ").replace("\n", " ")
    return FileResult(
        input=str(src), output=None if dst is None else str(dst), status=status,
        faces=stats.get("faces"), faces_normalize=stats.get("faces_normalize"),
        skip_rate=stats.get("skip_rate"), skip_rate_area=stats.get("skip_rate_area"),
        faces_highlight=stats.get("faces_highlight"), seconds=time.perf_counter() - t0,
        error=error, warnings=tuple(warnings), effects=dict(stats.get("effects") or {}))


_SCENE_CACHE: dict = {}


def _load_scene(path):
    if path is None:
        return None
    if path not in _SCENE_CACHE:
        try:
            from .scene import load_scene
        except ImportError as exc:
            raise BadParameterError(
                "--scene needs meshtool.scene.load_scene, which is not available in this "
                f"build ({exc})", path) from None
        _SCENE_CACHE[path] = load_scene(path)
    return _SCENE_CACHE[path]


def _bake_one(job: _Job) -> FileResult:
    """Bake one file into its output; never raises for a bad file (the error is data)."""
    t0 = time.perf_counter()
    if is_url(job.src) or is_url(job.dst):
        return _bake_staged(job, t0)
    src, dst = Path(job.src), Path(job.dst)
    try:
        if not job.overwrite:
            rec = _up_to_date(src, dst, job.params, job.layout)
            if rec is not None:
                # an output that did not exist when the batch began was written by an earlier
                # try of this task (its worker died before it could report): baked, once
                return _file_result(src, dst, "baked" if job.fresh else "skipped", t0,
                                    rec.get("stats"))
            if dst.exists() and _read_output_record(dst) is None:
                raise BadParameterError(
                    f"output {dst} exists and was not written by meshtool "
                    "(use --overwrite to replace it)", src)
        scene = job.scene
        from .io import format_of
        in_fmt = format_of(src)
        try:
            from .resources import check_file_memory
            check_file_memory(src)
        except ImportError:  # pragma: no cover
            pass
        if in_fmt in _GLTF_FORMATS and job.fmt in _GLTF_FORMATS:
            from .io import gltf_write
            stats, warns = gltf_write.bake_gltf_file(
                src, dst, job.params, fmt=job.fmt, layout=job.layout, scene=scene,
                record_extra={"input": {"name": src.name, **(_input_stamp(src) or {})}})
            return _file_result(src, dst, "baked", t0, stats, warnings=warns)
        from .loading import load
        mesh = load(src, normals=job.params.normals, crease_angle_deg=job.params.crease_angle_deg)
        result = bake(mesh, criterion=job.params.criterion, threshold=job.params.threshold,
                      scene=scene)
        result = _with_params(result, job.params)
        save(mesh, result, dst, format=job.fmt, gltf_layout=job.layout, source=src)
        return _file_result(src, dst, "baked", t0, result.stats.to_json(),
                            warnings=result.warnings)
    except MeshtoolError as exc:
        err = exc if exc.path else exc.with_path(src)
        return _file_result(src, dst, "failed", t0, error=str(err))
    except MemoryError:
        return _file_result(src, dst, "failed", t0, error=f"{src}: out of memory")
    except Exception as exc:  # a bug or an unexpected library error: still data, with its type
        import traceback
        return _file_result(src, dst, "failed", t0,
                            error=f"{src}: internal error: {type(exc).__name__}: {exc}",
                            warnings=(traceback.format_exc(),))


def _bake_staged(job: _Job, t0: float) -> FileResult:
    """:func:`_bake_one` for an input or output at a URL: stage the input into a local
    temporary folder (with the remote object's size and time, which the output records), bake
    it there, upload the outputs (:mod:`meshtool.io.remote`). URL outputs are always rebaked."""
    import tempfile
    from dataclasses import replace

    from .io import remote
    src, dst = job.src, job.dst
    try:
        with tempfile.TemporaryDirectory(prefix="meshtool-stage-") as d:
            local_in, local_out = Path(d) / "in", Path(d) / "out"
            local_in.mkdir()
            local_out.mkdir()
            if is_url(src):
                local_src = remote.stage_in(src, local_in)
                stamp = remote.input_stamp(src)
                if stamp and stamp["mtime_ns"]:
                    os.utime(local_src, ns=(stamp["mtime_ns"], stamp["mtime_ns"]))
            else:
                local_src = Path(src)
            name = os.path.basename(str(dst).rstrip("/"))
            local = _bake_one(replace(job, src=str(local_src), dst=str(local_out / name),
                                      overwrite=True, fresh=False))
            if local.status == "baked":
                if is_url(dst):
                    remote.upload(local_out / name, dst)
                else:                                           # a local output folder
                    from .io.atomic import atomic_write_bytes
                    for p in sorted(local_out.rglob("*")):
                        if p.is_file():
                            atomic_write_bytes(Path(dst).parent / p.relative_to(local_out),
                                               p.read_bytes())
    except MeshtoolError as exc:
        return _file_result(src, dst, "failed", t0, error=str(exc if exc.path else exc.with_path(src)))
    except OSError as exc:   # the store: missing object, permissions, network
        return _file_result(src, dst, "failed", t0,
                            error=f"{src}: {type(exc).__name__}: {' '.join(str(exc).split())}")
    error = local.error
    if error:
        error = error.replace(str(local_src), str(src))
    return replace(local, input=str(src), output=str(dst), error=error,
                   seconds=time.perf_counter() - t0)


def _bake_task(jobs: tuple) -> list:
    """One executor task: bake ``jobs`` (one file, or a group of small ones) in order.

    Compiled kernels use one thread: the executor's workers are the parallelism.
    """
    from .kernels.jit import num_threads
    with num_threads(1):
        return [_bake_one(job) for job in jobs]


#: Executor tasks: files under SMALL_FILE_BYTES are grouped, up to GROUP_BYTES and GROUP_FILES
#: per task, so that a library of tiny meshes does not pay the per-task cost per file.
SMALL_FILE_BYTES = 1 << 20
GROUP_BYTES = 8 << 20
GROUP_FILES = 32


def _group_jobs(jobs_list):
    """Split ``[(index, job), ...]`` into tasks: one per large file, groups of small files."""
    tasks, group, group_bytes = [], [], 0
    for i, job in jobs_list:
        try:
            size = os.path.getsize(job.src)
        except OSError:
            size = SMALL_FILE_BYTES     # let the task report the error
        if size >= SMALL_FILE_BYTES:
            tasks.append([(i, job)])
            continue
        if group and (group_bytes + size > GROUP_BYTES or len(group) >= GROUP_FILES):
            tasks.append(group)
            group, group_bytes = [], 0
        group.append((i, job))
        group_bytes += size
    if group:
        tasks.append(group)
    return tasks


def _run_on_executor(executor, jobs_list, plan, results, progress) -> None:
    """Bake ``jobs_list`` on ``executor`` into ``results`` (:func:`meshtool.executors.run_tasks`:
    a task that failed as a whole is rerun file by file, alone; a file that still fails is
    reported with the reason)."""
    from .executors import run_tasks, task_error
    tasks = _group_jobs(jobs_list)
    payload = [tuple(job for _, job in t) for t in tasks]
    for k, part, ok, value in run_tasks(executor, _bake_task, payload,
                                        key_prefix="meshtool-bake",
                                        split=lambda jobs: [(job,) for job in jobs]):
        members = tasks[k] if part is None else [tasks[k][part]]
        for n, (i, _job) in enumerate(members):
            src = plan[i][0]
            results[i] = value[n] if ok else FileResult(
                input=str(src), output=str(plan[i][1]), status="failed",
                error=f"{src}: task failed on every try: {task_error(value)}")
            if progress:
                progress(results[i])


def _exit_with(parent_pid: int) -> None:
    """Exit this worker (and its fork server) once the batch process is gone (e.g. kill -9):
    a killed batch must not leave workers baking on, or idle, behind it."""
    import signal
    import threading

    from .io.atomic import process_running

    server = os.getppid()  # the fork server that started this worker (or the batch itself)

    def watch():
        while True:
            time.sleep(0.5)
            if not process_running(parent_pid):  # gone, or a zombie nobody reaps
                # the fork server only while it is still this worker's parent: once it has
                # exited, the parent is whatever adopted the orphan (init, a subreaper such as
                # systemd --user or tini), which must never be signalled
                if server != parent_pid and os.getppid() == server:
                    try:
                        os.kill(server, signal.SIGTERM)
                    except OSError:
                        pass
                os._exit(1)

    threading.Thread(target=watch, name="meshtool-parent-watch", daemon=True).start()


def _worker_init(parent_pid: int | None = None, threads: int = 1) -> None:
    """A batch worker process: ``threads`` compute threads (the pool is the parallelism)."""
    import signal
    if parent_pid is not None:
        _exit_with(parent_pid)
    # Ctrl-C reaches the whole process group: the batch process decides (see
    # _stop_after_running); a worker interrupted anywhere (inside llvmlite, say) would cut a
    # file short and print noise
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ["OMP_NUM_THREADS"] = str(threads)
    from .kernels.jit import set_num_threads
    set_num_threads(threads)


def _stop_after_running(ex, futs) -> None:
    """Ctrl-C in a parallel batch: start no more files and wait for the files in progress
    (their outputs complete); a second Ctrl-C kills the workers at once (the temporary files
    they were writing stay hidden until the next run removes them)."""
    import concurrent.futures as cf
    running = [f for f in futs if not f.cancel()]   # cancel() fails once a file has started
    try:
        cf.wait(running)
    except KeyboardInterrupt:
        import threading
        # the batch is being abandoned: the pool's manager and queue threads race the workers
        # killed under them (CPython gh-107219) and may print a traceback; silence them
        threading.excepthook = lambda args: None
        for proc in list((getattr(ex, "_processes", None) or {}).values()):
            with contextlib.suppress(Exception):
                proc.kill()
        ex.shutdown(wait=True)    # the pool sees its workers gone and releases its queues
        raise


@contextlib.contextmanager
def _env_defaults(values: dict):
    """Set environment variables the user has not set, for the duration of the block."""
    added = [k for k in values if k not in os.environ]
    os.environ.update({k: values[k] for k in added})
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def _with_params(result: BakeResult, params: BakeParameters) -> BakeResult:
    from dataclasses import replace
    return replace(result, params=params)


def plan_batch(inputs, outdir, *, fmt: str = "same") -> list[tuple[Path, Path | None, str | None]]:
    """Pair every input file with its output path, or with the reason it cannot have one.

    An output path that equals an input path (e.g. ``-o`` is the input folder and the format
    is the same) or that two inputs would share is refused for that file.

    Returns
    -------
    list of (input, output or None, error or None)
    """
    from .io import format_of
    from .errors import UnsupportedFormatError
    pairs = collect_inputs(inputs, exclude=outdir)
    input_keys = {_key(p) for p, _ in pairs}
    taken: dict = {}
    plan = []
    for src, rel in pairs:
        try:
            in_fmt = format_of(src)
        except UnsupportedFormatError as exc:
            plan.append((src, None, str(exc)))
            continue
        dst = output_path_for(rel, outdir, in_fmt, fmt)
        key = _key(dst)
        if key in input_keys:
            plan.append((src, None, f"{src}: output path {dst} is an input; refusing to "
                                    "overwrite inputs (choose another -o or --format)"))
            continue
        if key in taken:
            plan.append((src, None, f"{src}: output path {dst} is also the output of "
                                    f"{taken[key]} (name collision)"))
            continue
        taken[key] = src
        plan.append((src, dst, None))
    return plan


def bake_files(inputs, outdir, *, criterion: Criterion = "eta", threshold: float | None = None,
               normals: NormalsMode = "auto", crease_angle_deg: float | None = None,
               format: OutFormat = "same", gltf_layout: Literal["split", "portable"] = "split",
               jobs: int | None = None, overwrite: bool = False, scene=None,
               summary: bool = True, progress=None, executor=None) -> list[FileResult]:
    """Bake files and folders into ``outdir`` (mirroring relative paths); a bad file is data.

    Parameters
    ----------
    inputs : iterable of path
        Files and folders (searched recursively for the formats meshtool reads).
    outdir : path
        Output root; created when missing.
    criterion, threshold, normals, crease_angle_deg
        As in :func:`bake` and :func:`meshtool.load` (threshold default: the scene's diffuse
        budget with a scene, else 0.005).
    format : {"same", "ply", "glb", "gltf"}
        ``same``: glTF in, glTF out (same extension); everything else to binary PLY.
    gltf_layout : {"split", "portable"}
    jobs : int, optional
        Worker processes (default: the CPU count; 1 = in this process).
    overwrite : bool
        Rebake outputs that are up to date (same input size and mtime, same parameters).
    scene : path, optional
        Scene file for the specular guard (``meshtool.scene.load_scene``).
    summary : bool
        Write ``outdir/summary.json``.
    progress : callable, optional
        Called with each FileResult as it completes.
    executor : concurrent.futures.Executor or distributed.Client, optional
        Run the files there instead (``jobs`` is then not used): one task per file, small
        files grouped (:func:`_group_jobs`). Inputs and outputs must be paths that every
        worker reaches, or fsspec URLs (docs/distributed.md); the scene goes to the workers
        parsed. A worker that dies is retried by
        the executor (Dask does); a file written by a try whose worker died before reporting
        is listed as baked, once.

    Returns
    -------
    list of FileResult
        In input order.

    Raises
    ------
    BadParameterError
        Invalid options or an input that does not exist (nothing is written then).
    """
    if format not in ("same", "ply", "glb", "gltf"):
        raise BadParameterError(f"unknown output format {format!r}; choose ply, glb, gltf or same")
    if gltf_layout not in ("split", "portable"):
        raise BadParameterError(f"unknown glTF layout {gltf_layout!r}; choose split or portable")
    scene_path = None if scene is None else os.path.abspath(str(scene))
    scene_tag = None
    if scene_path is not None:
        import hashlib
        try:
            scene_tag = hashlib.sha256(Path(scene_path).read_bytes()).hexdigest()[:16]
        except OSError as exc:
            raise BadParameterError(f"cannot read scene file: {exc.strerror}", scene) from None
        try:
            _load_scene(scene_path)      # fail early, once, with the scene's own message
        except BadParameterError:
            raise
        except MeshtoolError as exc:
            raise BadParameterError(exc.message, exc.path) from None
    scene_obj = _load_scene(scene_path)
    params = BakeParameters(criterion=criterion,
                            threshold=_threshold_for(threshold, scene_obj),
                            normals=normals, crease_angle_deg=crease_angle_deg, scene=scene_tag)
    remote_out = is_url(outdir)
    outdir = str(outdir).rstrip("/") if remote_out else Path(outdir)
    plan = plan_batch(inputs, outdir, fmt=format)
    from .io.atomic import remove_stale_temps
    existing = None
    if remote_out:
        from .io import remote
        fs, root = remote.filesystem(outdir)
        fs.makedirs(root, exist_ok=True)
        existing = remote.exists_set(outdir) if executor is not None else set()
    else:
        outdir.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(outdir)
    results: list = [None] * len(plan)
    jobs_list = []
    for i, (src, dst, err) in enumerate(plan):
        if err is not None:
            results[i] = FileResult(input=str(src), output=None if dst is None else str(dst),
                                    status="failed", error=err)
            if progress:
                progress(results[i])
            continue
        fmt = format if format != "same" else os.path.splitext(str(dst))[1][1:]
        fresh = executor is not None and not (str(dst) in existing if remote_out
                                              else Path(dst).exists())
        jobs_list.append((i, _Job(str(src), str(dst), params, fmt, gltf_layout, overwrite,
                                  scene_obj, fresh=fresh)))
    n_jobs = jobs or os.cpu_count() or 1
    if executor is not None:
        _run_on_executor(executor, jobs_list, plan, results, progress)
        if not remote_out:
            remove_stale_temps(outdir)    # what workers that died in this run were writing
    elif n_jobs <= 1 or len(jobs_list) <= 1:
        from .kernels.jit import num_threads
        try:
            with num_threads(n_jobs):    # --jobs N = N cores in all, compiled kernels too
                for i, job in jobs_list:
                    results[i] = _bake_one(job)
                    if progress:
                        progress(results[i])
        except KeyboardInterrupt:
            if not remote_out:
                remove_stale_temps(outdir, own=True)   # the file this process was writing
            raise
    else:
        import concurrent.futures as cf
        import multiprocessing as mp
        ctx = mp.get_context("forkserver")
        # workers fork from a server that has imported the whole bake path once
        ctx.set_forkserver_preload(["meshtool.pipeline", "meshtool.loading", "meshtool.guard",
                                    "meshtool.io.ply_write", "meshtool.kernels.bake_stats"])
        n_workers = min(n_jobs, len(jobs_list))
        # the fork server starts with the first submit and keeps the environment it saw
        from .resources import BLAS_SINGLE_THREAD
        with _env_defaults(BLAS_SINGLE_THREAD), cf.ProcessPoolExecutor(
                max_workers=n_workers, mp_context=ctx, initializer=_worker_init,
                initargs=(os.getpid(), max(1, n_jobs // n_workers))) as ex:
            futs = {ex.submit(_bake_one, job): i for i, job in jobs_list}
            n_returned = 0
            try:
                for fut in cf.as_completed(futs):
                    i = futs[fut]
                    try:
                        results[i] = fut.result()
                        n_returned += 1
                    except Exception as exc:  # worker died (e.g. killed by the OOM killer)
                        src = plan[i][0]
                        hint = (_UNGUARDED_HINT if n_returned == 0
                                and _unguarded_script_possible()
                                and isinstance(exc, cf.process.BrokenProcessPool) else "")
                        results[i] = FileResult(
                            input=str(src), output=str(plan[i][1]), status="failed",
                            error=f"{src}: worker failed: {type(exc).__name__}: {exc}{hint}")
                    if progress:
                        progress(results[i])
            except KeyboardInterrupt:
                _stop_after_running(ex, futs)
                raise
    if summary:
        write_summary(results, outdir, params, layout=gltf_layout)
    return results


_UNGUARDED_HINT = (" (if bake_files was called at the top level of a script: every worker runs "
                   "the script again on start, as Python's multiprocessing does; put the call "
                   "under `if __name__ == \"__main__\":`, or pass jobs=1)")


def _unguarded_script_possible() -> bool:
    """Whether ``__main__`` is a script file (not ``python -m``, not the meshtool command),
    which a worker re-imports on start."""
    import sys
    main = sys.modules.get("__main__")
    if main is None or getattr(getattr(main, "__spec__", None), "name", None):
        return False
    path = getattr(main, "__file__", None)
    return bool(path) and os.path.basename(str(path)) != "meshtool"


def write_summary(results, outdir, params: BakeParameters | None = None, *,
                  layout: str = "split") -> Path:
    """Write ``outdir/summary.json`` (atomically) from a batch's FileResults."""
    from .io.atomic import atomic_write_bytes
    from . import __version__
    files = [r.to_json() for r in results]
    for f in files:   # tracebacks stay out of the summary
        f["warnings"] = [w for w in f["warnings"] if not w.startswith("Traceback")]
    totals = {
        "files": len(results),
        "baked": sum(r.status == "baked" for r in results),
        "skipped": sum(r.status == "skipped" for r in results),
        "failed": sum(r.status == "failed" for r in results),
        "faces": sum(r.faces or 0 for r in results if r.ok),
        "faces_normalize": sum(r.faces_normalize or 0 for r in results if r.ok),
    }
    totals["skip_rate"] = (1 - totals["faces_normalize"] / totals["faces"]) if totals["faces"] else 0.0
    doc = {"schema": SCHEMA_VERSION, "meshtool": __version__,
           "parameters": None if params is None else params.to_json(), "gltf_layout": layout,
           "totals": totals, "files": files}
    data = (json.dumps(_json_safe(doc), indent=2, allow_nan=False) + "\n").encode()
    if is_url(outdir):
        from .io.remote import join, write_bytes
        path = join(str(outdir), "summary.json")
        try:
            write_bytes(path, data)
        except OSError as exc:
            raise MeshtoolError(f"cannot write summary: {exc}", path) from exc
        return path
    path = Path(outdir) / "summary.json"
    try:
        atomic_write_bytes(path, data)
    except OSError as exc:   # e.g. a read-only output folder: a clear error, not a traceback
        raise MeshtoolError(f"cannot write summary: {exc.strerror or exc}", path) from exc
    return path
