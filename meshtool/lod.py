"""LOD chains and their statistics: how many faces may skip normalization as density changes.

The paper's claim is that the denser the mesh, the smaller the angles between the corner normals
of a face, and the more faces can skip renormalization. This module builds, for one mesh, a
chain of levels of detail and measures that per level::

    chain = lod_chain(mesh)                   # original, simplified, refined levels
    stats = lod_statistics(chain)             # MeshStatistics: one LevelStatistics per level
    stats.to_dict()                           # what ``meshtool lod --json`` writes

Levels
------
- ``original``: the input geometry.
- simplified: fast-simplification (quadric decimation) at face ratios (default 1/2 ... 1/32),
  ``target_count = round(ratio * F_original)``; each level is decimated from the previous one
  (a chain, as LOD tools do; faster than starting from the original every time).
- refined: pymeshlab Loop subdivision (``meshing_surface_subdivision_loop``, edge-length
  threshold 0 % so that every edge splits: 4x faces per step), 1 and 2 steps by default.

The original level is the file exactly as ``meshtool bake`` sees it: loaded with the same
normals policy (:class:`meshtool.normals.NormalsPolicy`, default: the file's normals, else
computed with the 30 degree crease split), not welded, so its flags are bit for bit the bake's.
The derived levels are made from the geometry welded by exact position (so that seams split in
the file do not tear the simplifier or the subdivision; face order is kept) and get their
normals from the same policy (:meth:`~meshtool.normals.NormalsPolicy.derived`: a level has no
authored normals, so ``auto`` computes them as for a file without normals).

Statistics per level: faces, vertices, where its normals came from, the median and 95th
percentile of the largest angle between two corner normals of a face (degrees), and for each
criterion and threshold the skip rate by count and by area and the false-skip rate (faces the
criterion lets skip whose exact worst error ``bound`` is above the threshold, over all faces).
Criteria are those of the normals as a baked file stores them (float32,
:func:`meshtool.pipeline.criteria_from_stored`) and skips are decided by the bake's own rule,
:func:`meshtool.bake.decide_flags` without a scene (degenerate faces never skip; a glTF
specular material's view-independent guard applies; so do the glTF instance rules).
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Iterable, Literal, Sequence

import numpy as np

from .errors import BadFileError, BadMeshError, BadParameterError, MeshtoolError
from .kernels.tiers import check_methods
from .mesh import Mesh

__all__ = [
    "LodLevel", "LodChain", "SkipRate", "Distribution", "LevelStatistics", "MeshStatistics",
    "lod_chain", "lod_statistics", "lod_statistics_files", "expand_inputs", "CHAIN_NORMALS",
    "face_max_corner_angle_deg", "DEFAULT_RATIOS", "DEFAULT_REFINE", "DEFAULT_THRESHOLDS",
    "DEFAULT_CRITERIA",
]

#: Face-count ratios of the simplified levels.
DEFAULT_RATIOS = (1 / 2, 1 / 4, 1 / 8, 1 / 16, 1 / 32)
#: Loop subdivision step counts of the refined levels.
DEFAULT_REFINE = (1, 2)
#: Error budgets (relative diffuse error) at which skip rates are measured.
DEFAULT_THRESHOLDS = (0.001, 0.0025, 0.005, 0.01, 0.02)
#: Criteria measured (names of :data:`meshtool.criteria.CRITERIA`).
DEFAULT_CRITERIA = ("eta", "eta-quadratic", "eta-linear", "bound")
#: Levels with fewer faces than this are not made (noted in the chain).
MIN_LEVEL_FACES = 4
#: Refined levels above this many faces are not made by default (noted in the chain).
DEFAULT_MAX_REFINED_FACES = 4_000_000

#: Quantiles stored for each distribution (percent).
QUANTILES_PCT = (1, 5, 25, 50, 75, 95, 99)
#: Histogram edges for eta and bound: log-spaced, 4 bins per decade from 1e-8 to 10.
LOG_HIST_EDGES = tuple(float(10.0 ** (k / 4)) for k in range(-32, 5))
#: bound / eta is measured on faces with eta at least this (below, both are rounding noise).
RATIO_MIN_ETA = 1e-10
#: Histogram edges for bound / eta: 0 to 1.2 in steps of 0.025 (bound <= eta for unit normals).
RATIO_HIST_EDGES = tuple(round(0.025 * k, 3) for k in range(0, 49))


# --------------------------------------------------------------------------------------------
# records
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class LodLevel:
    """One level of a chain.

    Attributes
    ----------
    name : str
        ``"original"``, ``"1/2"``, ... (simplified, by nominal ratio), ``"loop x1"``, ... (refined).
    kind : {"original", "simplified", "refined"}
    ratio : float
        Nominal face-count ratio to the original (0.5 for ``"1/2"``, 4.0 for ``"loop x1"``).
    mesh : Mesh
        The level, with corner normals from the chain's normal method.
    seconds : dict[str, float]
        Time spent making it, by stage (``"simplify"``, ``"subdivide"``, ``"normals"``).
    """

    name: str
    kind: str
    ratio: float
    mesh: Mesh
    seconds: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class LodChain:
    """The levels of one mesh, ordered by face count (ascending).

    Attributes
    ----------
    path : str or None
    levels : tuple of LodLevel
    normals : str
        Normal method used for every level.
    notes : tuple of str
        Levels that were not made, and why.
    seconds : dict[str, float]
        Total seconds by stage (``"weld"``, ``"simplify"``, ``"subdivide"``, ``"normals"``).
    """

    path: str | None
    levels: tuple
    normals: str
    notes: tuple = ()
    seconds: dict = field(default_factory=dict)


@dataclass(frozen=True)
class SkipRate:
    """Skip statistics of one criterion at one threshold on one level.

    Attributes
    ----------
    criterion : str
    threshold : float
    skip_count : int
        Faces that may skip normalization (``skip_allowed(value, threshold)``, not degenerate).
    skip_rate : float
        ``skip_count / faces``.
    skip_area_rate : float or None
        Area of the skipping faces over the total area (None when the total area is 0).
    false_skip_count : int
        Skipping faces whose ``bound`` does not allow skipping (true worst error above the
        threshold).
    false_skip_rate : float
        ``false_skip_count / faces`` (all faces of the level, not the skipping ones).
    flags_sha256 : str or None
        Digest of the per-face flags (original level only): the same as the bake's flags of
        the file at this criterion and threshold (:func:`meshtool.guard.flags_digest`).
    tier_shares : dict or None
        With ``tiers``: ``{method: fraction of the faces}`` of the classes the bake gives at
        this criterion and threshold (:func:`meshtool.bake.core.decide_tiers`; ``none`` is
        the skip rate); None without.
    """

    criterion: str
    threshold: float
    skip_count: int
    skip_rate: float
    skip_area_rate: float | None
    false_skip_count: int
    false_skip_rate: float
    flags_sha256: str | None = None
    tier_shares: dict | None = None


@dataclass(frozen=True)
class Distribution:
    """Distribution of a per-face quantity over the faces of a level.

    Attributes
    ----------
    n : int
        Faces with a finite value (the others are counted in ``n_undefined``).
    n_undefined : int
    n_zero : int
        Finite values ``<= 0`` (below the first histogram edge of a log histogram).
    quantiles : dict[str, float or None]
        ``{"p1": ..., "p50": ..., "p99": ...}`` over the finite values (None when there are none).
    mean : float or None
    edges : tuple of float
        Histogram bin edges (``len(counts) + 1``).
    counts : tuple of int
        Finite values per bin; values below the first edge are in ``below``, above the last in
        ``above``.
    below, above : int
    """

    n: int
    n_undefined: int
    n_zero: int
    quantiles: dict
    mean: float | None
    edges: tuple
    counts: tuple
    below: int
    above: int


@dataclass(frozen=True)
class LevelStatistics:
    """Statistics of one level.

    Attributes
    ----------
    name, kind, ratio : as in :class:`LodLevel`
    faces, vertices : int
    degenerate_faces : int
    area : float
        Total surface area (units of the file, squared).
    angle_median_deg, angle_p95_deg : float or None
        Median and 95th percentile over faces of the largest angle between two corner normals
        of the face (degrees); None when no face has defined normals.
    rates : tuple of SkipRate
        One per (criterion, threshold), criteria outer, thresholds inner.
    distributions : dict[str, Distribution]
        ``"eta"``, ``"bound"`` and ``"bound_over_eta"`` (faces with eta >= 1e-10,
        :data:`RATIO_MIN_ETA`).
    seconds : dict[str, float]
    normals_source : str
        Where the level's normals came from (``Mesh.normals_source``: ``file``, ``angle``,
        ``area+crease``, ...).
    """

    name: str
    kind: str
    ratio: float
    faces: int
    vertices: int
    degenerate_faces: int
    area: float
    angle_median_deg: float | None
    angle_p95_deg: float | None
    rates: tuple
    distributions: dict
    seconds: dict = field(default_factory=dict)
    normals_source: str = "unknown"

    def rate(self, criterion: str, threshold: float) -> SkipRate:
        """The :class:`SkipRate` of a criterion at a threshold (KeyError when not measured)."""
        for r in self.rates:
            if r.criterion == criterion and r.threshold == threshold:
                return r
        raise KeyError((criterion, threshold))


@dataclass(frozen=True)
class MeshStatistics:
    """Statistics of every level of one mesh, or the reason it failed.

    Attributes
    ----------
    path : str or None
    levels : tuple of LevelStatistics
        Ordered by face count (empty when ``error`` is set).
    error : str or None
        ``"PATH: reason"`` when the mesh could not be read or processed.
    normals : str
        The normals policy of every level, in words (:meth:`NormalsPolicy.describe`).
    thresholds : tuple of float
    criteria : tuple of str
    notes : tuple of str
    seconds : dict[str, float]
        Total seconds by stage (``"load"``, ``"weld"``, ``"simplify"``, ``"subdivide"``,
        ``"normals"``, ``"criteria"``, ``"statistics"``).
    warnings : tuple of str
        The loader's and the normals' warnings, and Python warnings raised on the way.
    """

    path: str | None
    levels: tuple
    error: str | None = None
    normals: str = "auto"
    thresholds: tuple = DEFAULT_THRESHOLDS
    criteria: tuple = DEFAULT_CRITERIA
    notes: tuple = ()
    seconds: dict = field(default_factory=dict)
    warnings: tuple = ()

    def to_dict(self) -> dict:
        """Plain JSON-ready dict (what ``meshtool lod --json`` writes for this mesh)."""
        return _jsonable(asdict(self))


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        return x if np.isfinite(x) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if obj is None or isinstance(obj, (str, int, bool)):
        return obj
    return str(obj)                      # anything else (a path, an enum) as its text


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

def _check_options(ratios, refine, thresholds, criteria):
    from .criteria import CRITERIA
    ratios = tuple(float(r) for r in ratios)
    for r in ratios:
        if not (0 < r < 1):
            raise BadParameterError(f"ratios must be in (0, 1), got {r}")
    refine = tuple(int(s) for s in refine)
    for s in refine:
        if s < 1:
            raise BadParameterError(f"refine steps must be >= 1, got {s}")
    from .guard import check_threshold
    thresholds = tuple(check_threshold(t, "thresholds") for t in thresholds)
    criteria = tuple(criteria)
    for c in criteria:
        if c not in CRITERIA:
            raise BadParameterError(
                f"unknown criterion {c!r}; choose from {', '.join(CRITERIA)}")
    return (tuple(sorted(set(ratios), reverse=True)), tuple(sorted(set(refine))),
            tuple(sorted(set(thresholds))), criteria)


#: Normal methods a chain accepts: those of every command (``file``: the original level must
#: have the file's normals; derived levels, which have none, compute them as ``auto`` does).
CHAIN_NORMALS = ("auto", "file", "area", "angle", "uniform")


def _policy(normals, crease_angle_deg):
    from .normals import NormalsPolicy
    if isinstance(normals, NormalsPolicy):
        return normals
    return NormalsPolicy(normals, crease_angle_deg)


def ratio_name(ratio: float) -> str:
    """``0.5 -> "1/2"``, ``0.03125 -> "1/32"``, ``0.3 -> "0.3"``."""
    inv = 1.0 / ratio
    if abs(inv - round(inv)) < 1e-9:
        return f"1/{int(round(inv))}"
    return f"{ratio:g}"


def _weld(vertices: np.ndarray, faces: np.ndarray):
    """Merge vertices with exactly equal positions (bit for bit, -0.0 = 0.0); faces keep
    their order. Merged vertices take the place of the first of them; vertices no face uses
    are dropped when something is merged.

    The coordinates' bit patterns are sorted together (``np.lexsort``, stable), so equal
    positions are adjacent; no hashing, no tolerance.

    Returns
    -------
    vertices : (V', 3) float64, faces : (F, 3) int64
    """
    v = np.ascontiguousarray(np.asarray(vertices, dtype=np.float64) + 0.0)  # -0.0 -> 0.0
    f = np.asarray(faces, dtype=np.int64)
    mask = np.zeros(len(v), dtype=bool)
    mask[f.ravel()] = True
    used = np.flatnonzero(mask)
    bits = v[used].view(np.uint64)
    order = np.lexsort((bits[:, 2], bits[:, 1], bits[:, 0]))
    sb = bits[order]
    start = np.ones(len(order), dtype=bool)
    start[1:] = (sb[1:] != sb[:-1]).any(axis=1)
    if start.all():
        return v, f                                   # every used position is distinct
    gid = np.cumsum(start) - 1
    rep = order[start]                                # first (lowest index) of each group
    g_order = np.argsort(rep, kind="stable")
    rank = np.empty(len(rep), dtype=np.int64)
    rank[g_order] = np.arange(len(rep))
    remap = np.zeros(len(v), dtype=np.int64)
    remap[used[order]] = rank[gid]
    return v[used[rep[g_order]]], remap[f]


def _weld_exact(vertices: np.ndarray, faces: np.ndarray):
    """:func:`_weld` with ``np.unique`` over the coordinates' bytes (slower; the same result;
    kept as a second reference for the tests)."""
    v = np.ascontiguousarray(np.asarray(vertices, dtype=np.float64) + 0.0)
    f = np.asarray(faces, dtype=np.int64)
    used = np.unique(f)
    key = v[used].view(np.dtype((np.void, 24))).ravel()
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)
    if len(first) == len(used):
        return v, f
    g_order = np.argsort(first, kind="stable")
    rank = np.empty(len(first), dtype=np.int64)
    rank[g_order] = np.arange(len(first))
    remap = np.zeros(len(v), dtype=np.int64)
    remap[used] = rank[inv.ravel()]
    return v[used[first[g_order]]], remap[f]


def _level_mesh(vertices, faces, policy, *, path, fmt) -> Mesh:
    """A derived level as a Mesh, its normals from ``policy`` (no authored normals there)."""
    from .io.base import RawMesh
    raw = RawMesh(vertices=np.asarray(vertices, dtype=np.float64),
                  faces=np.asarray(faces, dtype=np.int64), normals=None,
                  format=fmt or "ply", path=str(path) if path is not None else "<lod>")
    return policy.derived().apply(raw)


def _load(path, policy) -> Mesh:
    """The file as the bake loads it, any non-meshtool exception turned into BadFileError."""
    try:
        return policy.load(path)
    except MeshtoolError:
        raise
    except Exception as exc:  # noqa: BLE001 - a reader bug must not crash a batch
        raise BadFileError(f"cannot read: {type(exc).__name__}: {exc}", path) from exc


def expand_inputs(inputs: Iterable) -> tuple[list[str], list[tuple[str, str]]]:
    """Mesh files from files and folders (:func:`meshtool.batch.expand_inputs`, the one
    expander of every command).

    Returns
    -------
    files : list of str
        Absolute paths in the order given; a folder's files sorted by path; duplicates dropped.
    missing : list of (path, reason)
        Inputs that do not exist.
    """
    from .batch import expand_inputs as expand
    found = expand(inputs)
    return ([f.path for f in found.files if f.error is None],
            [(f.path, f.error) for f in found.files if f.error is not None])


def face_max_corner_angle_deg(corner_normals: np.ndarray) -> np.ndarray:
    """Largest angle between two corner normals of each face, in degrees.

    Parameters
    ----------
    corner_normals : (F, 3, 3) float

    Returns
    -------
    (F,) float64
        ``max over corner pairs of atan2(|Na x Nb|, Na . Nb)`` (accurate at small angles, no
        unit-length assumption); NaN where a corner normal is not finite or zero.
    """
    from .kernels.criteria import undefined_faces
    cn = np.asarray(corner_normals, dtype=np.float64)
    t = np.ascontiguousarray(cn.transpose(1, 2, 0))          # (corner, xyz, F): rows contiguous
    out = np.zeros(len(cn))
    with np.errstate(all="ignore"):
        for i, j in ((0, 1), (0, 2), (1, 2)):
            (ax, ay, az), (bx, by, bz) = t[i], t[j]
            cx = ay * bz - az * by
            cy = az * bx - ax * bz
            cz = ax * by - ay * bx
            s = np.sqrt(cx * cx + cy * cy + cz * cz)
            out = np.maximum(out, np.arctan2(s, ax * bx + ay * by + az * bz))
    out[undefined_faces(cn)] = np.nan
    return np.degrees(out)


def _distribution(values: np.ndarray, edges) -> Distribution:
    v = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(v)
    x = v[finite]
    n = int(x.size)
    if n:
        q = np.percentile(x, QUANTILES_PCT)
        quantiles = {f"p{p}": float(val) for p, val in zip(QUANTILES_PCT, q)}
        mean = float(x.mean())
    else:
        quantiles = {f"p{p}": None for p in QUANTILES_PCT}
        mean = None
    e = np.asarray(edges, dtype=np.float64)
    counts, _ = np.histogram(x, bins=e)
    return Distribution(
        n=n, n_undefined=int(v.size - n), n_zero=int(np.count_nonzero(x <= 0)),
        quantiles=quantiles, mean=mean, edges=tuple(float(t) for t in e),
        counts=tuple(int(c) for c in counts), below=int(np.count_nonzero(x < e[0])),
        above=int(np.count_nonzero(x > e[-1])))


# --------------------------------------------------------------------------------------------
# the chain
# --------------------------------------------------------------------------------------------

def _simplify(vertices, faces, target_count):
    import fast_simplification
    # fresh writable copies: the extension rejects read-only arrays
    v, f = fast_simplification.simplify(
        np.array(vertices, dtype=np.float64, order="C"),
        np.array(faces, dtype=np.int32, order="C"), target_count=int(target_count))
    return np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)


def _subdivide(vertices, faces, steps):
    """Loop subdivision with pymeshlab, every edge split (threshold 0 %).

    pymeshlab refuses non-manifold meshes; then non-manifold edges and vertices are split
    first (``meshing_repair_non_manifold_edges(method="Split Vertices")`` and
    ``meshing_repair_non_manifold_vertices``: no face is removed, the geometry is unchanged)
    and the subdivision is tried again.

    Returns
    -------
    vertices, faces, note : the note says when the mesh had to be split (else None)
    """
    import pymeshlab

    def run(repair):
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(
            vertex_matrix=np.array(vertices, dtype=np.float64, order="C"),
            face_matrix=np.array(faces, dtype=np.int32, order="C")))
        if repair:
            ms.meshing_repair_non_manifold_edges(method="Split Vertices")
            ms.meshing_repair_non_manifold_vertices()
        ms.meshing_surface_subdivision_loop(loopweight="Loop", iterations=int(steps),
                                            threshold=pymeshlab.PercentageValue(0.0),
                                            selected=False)
        m = ms.current_mesh()
        return (np.asarray(m.vertex_matrix(), dtype=np.float64),
                np.asarray(m.face_matrix(), dtype=np.int64))

    try:
        return (*run(False), None)
    except pymeshlab.PyMeshLabException as exc:
        if "manifold" not in str(exc):
            raise
    v, f = run(True)
    return v, f, "non-manifold edges and vertices were split before subdividing"


def lod_chain(mesh: Mesh | str | os.PathLike, *, ratios: Sequence[float] = DEFAULT_RATIOS,
              refine: Sequence[int] = DEFAULT_REFINE,
              normals: Literal["auto", "file", "area", "angle", "uniform"] = "auto",
              crease_angle_deg: float | str | None = "auto",
              max_refined_faces: int = DEFAULT_MAX_REFINED_FACES) -> LodChain:
    """Build the LOD chain of a mesh: simplified levels, the original, refined levels.

    Parameters
    ----------
    mesh : Mesh or path
        A path is read as ``meshtool bake`` reads it (:meth:`NormalsPolicy.load`); a Mesh is
        the original level as it is (its normals already settled).
    ratios : sequence of float in (0, 1)
        Face-count ratios of the simplified levels (fast-simplification,
        ``target_reduction = 1 - ratio``).
    refine : sequence of int >= 1
        Loop subdivision step counts of the refined levels (each step: 4x faces).
    normals, crease_angle_deg
        The normals policy (:class:`meshtool.normals.NormalsPolicy`, as in every command):
        the original level from a path, and every derived level (which has no authored
        normals, :meth:`~meshtool.normals.NormalsPolicy.derived`).
    max_refined_faces : int
        Refined levels predicted above this face count are not made (noted).

    Returns
    -------
    LodChain
        Levels ordered by face count; levels that could not be made are in ``notes``;
        ``normals`` is the policy in words.

    Raises
    ------
    MeshtoolError
        The mesh cannot be read, or an option is invalid.
    """
    ratios, refine, _, _ = _check_options(ratios, refine, (), ())
    policy = _policy(normals, crease_angle_deg)
    seconds = {"load": 0.0, "weld": 0.0, "simplify": 0.0, "subdivide": 0.0, "normals": 0.0}
    if not isinstance(mesh, Mesh):
        t0 = time.perf_counter()
        mesh = _load(mesh, policy)
        seconds["load"] = time.perf_counter() - t0
    path = mesh.path
    if mesh.n_faces == 0:
        raise BadMeshError("mesh has no faces", path)
    fmt = mesh.format
    notes = []
    # the original level: the mesh as loaded (the bake's faces and normals)
    levels = [LodLevel(name="original", kind="original", ratio=1.0, mesh=mesh,
                       seconds={"normals": 0.0})]
    if not ratios and not refine:
        return LodChain(path=path, levels=tuple(levels), normals=policy.describe(),
                        notes=(), seconds=seconds)
    t0 = time.perf_counter()
    v0, f0 = _weld(mesh.vertices, mesh.faces)
    seconds["weld"] = time.perf_counter() - t0

    def make_level(name, kind, ratio, v, f, stage, stage_s):
        t = time.perf_counter()
        m = _level_mesh(v, f, policy, path=path, fmt=fmt)
        dt = time.perf_counter() - t
        seconds["normals"] += dt
        levels.append(LodLevel(name=name, kind=kind, ratio=float(ratio), mesh=m,
                               seconds={"normals": dt, stage: stage_s}))

    n0 = len(f0)
    v, f = v0, f0
    for r in ratios:
        target = int(round(r * n0))
        name = ratio_name(r)
        if target < MIN_LEVEL_FACES or target >= len(f):
            notes.append(f"level {name}: not made ({target} target faces from {len(f)})")
            continue
        t = time.perf_counter()
        try:
            v, f = _simplify(v, f, target)
        except Exception as exc:  # noqa: BLE001 - a library failure is a note, not a crash
            msg = " ".join(str(exc).split())
            notes.append(f"level {name}: simplification failed: {type(exc).__name__}: {msg}")
            break
        dt = time.perf_counter() - t
        seconds["simplify"] += dt
        if len(f) < MIN_LEVEL_FACES:
            notes.append(f"level {name}: not made (simplification left {len(f)} faces)")
            break
        make_level(name, "simplified", r, v, f, "simplify", dt)

    v, f, done = v0, f0, 0
    for steps in refine:
        name = f"loop x{steps}"
        predicted = n0 * 4 ** steps
        if predicted > max_refined_faces:
            notes.append(f"level {name}: not made ({predicted} faces predicted > "
                         f"max_refined_faces {max_refined_faces})")
            continue
        t = time.perf_counter()
        try:
            v, f, note = _subdivide(v, f, steps - done)
        except Exception as exc:  # noqa: BLE001 - a library failure is a note, not a crash
            msg = " ".join(str(exc).split())
            notes.append(f"level {name}: subdivision failed: {type(exc).__name__}: {msg}")
            break
        if note:
            notes.append(f"level {name}: {note}")
        done = steps
        dt = time.perf_counter() - t
        seconds["subdivide"] += dt
        make_level(name, "refined", 4.0 ** steps, v, f, "subdivide", dt)

    levels.sort(key=lambda lv: (lv.mesh.n_faces, lv.ratio))
    return LodChain(path=path, levels=tuple(levels), normals=policy.describe(),
                    notes=tuple(notes), seconds=seconds)


# --------------------------------------------------------------------------------------------
# statistics
# --------------------------------------------------------------------------------------------

def stored_criteria(mesh: Mesh, criteria=DEFAULT_CRITERIA):
    """The criteria of a mesh's normals as a baked file stores them (float32), the bake's way.

    Returns
    -------
    FaceCriteria
        ``eta``, ``bound`` and every criterion of ``criteria`` (float64, +inf where
        undefined), bit for bit those :func:`meshtool.bake` decides on.
    """
    from dataclasses import replace as _replace

    from .criteria import CRITERIA
    from .pipeline import criteria_from_stored, stored_normals
    vn32, cn32 = stored_normals(mesh)
    crit = criteria_from_stored(mesh.faces, vn32, cn32, criterion="eta")
    extra = {}
    for c in criteria:
        field_name = CRITERIA[c]
        if field_name not in ("eta", "bound"):
            extra[field_name] = getattr(criteria_from_stored(mesh.faces, vn32, cn32,
                                                             criterion=c), field_name)
    return _replace(crit, **extra) if extra else crit


def level_statistics(level: LodLevel, *, thresholds=DEFAULT_THRESHOLDS,
                     criteria=DEFAULT_CRITERIA, tiers=None) -> tuple[LevelStatistics, dict]:
    """Statistics of one level; also returns the per-face arrays used (by name).

    The arrays: ``criteria`` (FaceCriteria of the stored normals), ``face_degenerate`` and
    ``normalize`` (``{(criterion, threshold): (F,) bool}``, the bake's flags). With
    ``tiers`` (methods, cheapest first) each rate has the bake's class shares.
    """
    from .bake import decide_flags
    from .bake.core import decide_tiers
    from .guard import flags_digest, skip_allowed
    m = level.mesh
    t0 = time.perf_counter()
    crit = stored_criteria(m, criteria)
    t1 = time.perf_counter()
    area = m.face_areas()
    total_area = float(area.sum())
    ok = ~np.asarray(m.face_degenerate, dtype=bool)
    nf = m.n_faces
    bound = crit.get("bound")
    rates = []
    flags = {}
    original = level.kind == "original"
    for t in thresholds:
        bound_ok = skip_allowed(bound, t)
        for c in criteria:
            # the bake's rule (no scene): degenerate faces, glTF specular materials, and the
            # glTF instance rules (one decision, meshtool.bake.decide_flags)
            decision = decide_flags(m, crit, criterion=c, threshold=t)
            normalize = decision.normalize
            shares = None
            if tiers is not None:
                tier = decide_tiers(m, crit, decision, methods=tiers, threshold=t)
                counts = np.bincount(tier.astype(np.int64), minlength=len(tiers))
                shares = {name: int(k) / nf if nf else 0.0 for name, k in zip(tiers, counts)}
            skip = ~normalize
            flags[(c, float(t))] = normalize
            n_skip = int(np.count_nonzero(skip))
            n_false = int(np.count_nonzero(skip & ~bound_ok))
            rates.append(SkipRate(
                criterion=c, threshold=float(t), skip_count=n_skip,
                skip_rate=n_skip / nf if nf else 0.0,
                skip_area_rate=(float(np.add.reduce(area, where=skip)) / total_area
                                if total_area > 0 else None),
                false_skip_count=n_false, false_skip_rate=n_false / nf if nf else 0.0,
                flags_sha256=flags_digest(normalize) if original else None,
                tier_shares=shares))
    order = {c: i for i, c in enumerate(criteria)}
    rates.sort(key=lambda r: (order[r.criterion], r.threshold))
    ang = face_max_corner_angle_deg(m.corner_normals)
    ang = ang[np.isfinite(ang)]
    eta = np.asarray(crit.eta, dtype=np.float64)
    b64 = np.asarray(bound, dtype=np.float64)
    with np.errstate(all="ignore"):
        pos = np.isfinite(eta) & np.isfinite(b64) & (eta >= RATIO_MIN_ETA)
        ratio = b64[pos] / eta[pos]
    dists = {"eta": _distribution(eta, LOG_HIST_EDGES),
             "bound": _distribution(b64, LOG_HIST_EDGES),
             "bound_over_eta": _distribution(ratio, RATIO_HIST_EDGES)}
    t2 = time.perf_counter()
    sec = dict(level.seconds)
    sec.update(criteria=t1 - t0, statistics=t2 - t1)
    stats = LevelStatistics(
        name=level.name, kind=level.kind, ratio=level.ratio, faces=nf, vertices=m.n_vertices,
        degenerate_faces=int(nf - np.count_nonzero(ok)), area=total_area,
        angle_median_deg=float(np.median(ang)) if ang.size else None,
        angle_p95_deg=float(np.percentile(ang, 95)) if ang.size else None,
        rates=tuple(rates), distributions=dists, seconds=sec,
        normals_source=m.normals_source)
    return stats, {"criteria": crit, "face_degenerate": m.face_degenerate, "normalize": flags}


def lod_statistics(source: LodChain | Mesh | str | os.PathLike, *,
                   thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
                   criteria: Sequence[str] = DEFAULT_CRITERIA,
                   ratios: Sequence[float] = DEFAULT_RATIOS,
                   refine: Sequence[int] = DEFAULT_REFINE,
                   normals: str = "auto", crease_angle_deg: float | str | None = "auto",
                   max_refined_faces: int = DEFAULT_MAX_REFINED_FACES,
                   keep=None, tiers=None) -> MeshStatistics:
    """Per-level statistics of a chain (built from a Mesh or path when not given).

    Parameters
    ----------
    source : LodChain, Mesh or path
    thresholds : sequence of float in [0, 1]
    criteria : sequence of str
        Names from :data:`meshtool.criteria.CRITERIA`.
    ratios, refine, normals, crease_angle_deg, max_refined_faces
        Chain options (see :func:`lod_chain`), used when ``source`` is not a chain.
    keep : callable, optional
        ``keep(level, arrays)`` is called per level with its :class:`LodLevel` and a dict of
        its per-face arrays (:func:`level_statistics`; the report uses it for pictures); its
        result is ignored.
    tiers : sequence of str, optional
        Normalization classes (issue 16; e.g. ``("none", "newton", "exact")``): each rate
        gets the class shares the bake gives (``SkipRate.tier_shares``).

    Returns
    -------
    MeshStatistics

    Raises
    ------
    MeshtoolError
        The mesh cannot be read or processed, or an option is invalid.

    Examples
    --------
    >>> import numpy as np, meshtool
    >>> from meshtool.mesh import Mesh
    >>> v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    >>> n = np.tile([0, 0, 1.0], (1, 3, 1))
    >>> s = meshtool.lod_statistics(Mesh(v, [[0, 1, 2]], n), ratios=(), refine=(),
    ...                             thresholds=(0.0,), criteria=("eta",))
    >>> s.levels[0].rate("eta", 0.0).skip_rate
    1.0
    """
    ratios, refine, thresholds, criteria = _check_options(ratios, refine, thresholds, criteria)
    tiers = None if tiers is None else check_methods(tiers)
    if isinstance(source, LodChain):
        chain = source
    else:
        chain = lod_chain(source, ratios=ratios, refine=refine, normals=normals,
                          crease_angle_deg=crease_angle_deg,
                          max_refined_faces=max_refined_faces)
    seconds = dict(chain.seconds)
    seconds["criteria"] = seconds["statistics"] = 0.0
    out = []
    for level in chain.levels:
        st, arrays = level_statistics(level, thresholds=thresholds, criteria=criteria,
                                      tiers=tiers)
        seconds["criteria"] += st.seconds["criteria"]
        seconds["statistics"] += st.seconds["statistics"]
        if keep is not None:
            keep(level, arrays)
        out.append(st)
    original = next((lv.mesh for lv in chain.levels if lv.kind == "original"), None)
    return MeshStatistics(path=chain.path, levels=tuple(out), error=None, normals=chain.normals,
                          thresholds=thresholds, criteria=criteria, notes=chain.notes,
                          seconds=seconds,
                          warnings=tuple(original.warnings) if original is not None else ())


def _lod_one(path, options: dict, keep=None) -> MeshStatistics:
    """:func:`lod_statistics` of one file; a file that fails is a record with ``error``."""
    k = None if keep is None else (lambda lv, arr: keep(lv, arr, path))
    try:
        return replace(lod_statistics(path, keep=k, **options), path=path)
    except BadParameterError:
        raise
    except MeshtoolError as exc:
        return MeshStatistics(path=path, levels=(), error=str(exc if exc.path else exc.with_path(path)))
    except MemoryError:
        return MeshStatistics(path=path, levels=(), error=f"{path}: out of memory")
    except Exception as exc:  # noqa: BLE001 - one file's bug must not lose a library's report
        msg = " ".join(str(exc).split())
        return MeshStatistics(path=path, levels=(),
                              error=f"{path}: unexpected error: {type(exc).__name__}: {msg}")


def _lod_task(args) -> tuple:
    """One file on the batch engine: ``(InputFile, options, keep, remote)`` -> ``(record,
    keep)`` (``keep`` is the worker's copy, holding what it kept)."""
    item, options, keep, remote = args
    if item.error is not None:
        return MeshStatistics(path=item.path, levels=(), error=item.error), keep
    if remote and not os.path.lexists(item.path):
        from .executors import worker_name
        return MeshStatistics(path=item.path, levels=(), error=(
            f"{item.path}: no such file on {worker_name()} (the workers must see the inputs "
            "at the same absolute path; docs/distributed.md)")), keep
    record = _lod_one(item.path, options, keep)
    if keep is not None and hasattr(keep, "finish"):
        keep.finish(record)          # what keep makes of the whole record, here (a worker)
    return record, keep


def _input_bytes(args):
    from .batch import input_bytes
    return input_bytes(args[0].path)


def _attach(out, lines):
    from .batch.engine import with_warnings
    return with_warnings(out[0], lines), out[1]


def lod_statistics_files(inputs: Iterable, *, jobs: int | None = None, executor=None,
                         **options) -> tuple[MeshStatistics, ...]:
    """:func:`lod_statistics` for files and folders, on the batch engine; a file that fails is
    a record with ``error``.

    Parameters
    ----------
    inputs : iterable of paths (files or folders, searched recursively)
    jobs : int, optional
        Worker processes of the local pool (default: the cores; 1 = in this process).
    executor : concurrent.futures.Executor or distributed.Client, optional
        Run one task per file there instead (:mod:`meshtool.executors`); local paths are made
        absolute first, and the workers must see them there.
    **options
        As for :func:`lod_statistics`. ``keep`` is called with a third argument, the path;
        with worker processes it is sent to them and needs a ``merge(other)`` method that
        takes a worker's copy back (without one, the files run in this process); its
        ``finish(record)``, when it has one, is called with each file's record where the
        file was processed.
        ``progress(i, n, record)``, when given, is called after each file (i from 1 to n).

    Returns
    -------
    tuple of MeshStatistics
        In input order (an input that does not exist is a record with ``error``).

    Raises
    ------
    BadParameterError
        An option is invalid (checked before any file is read).
    NoInputError
        The inputs hold no mesh file.
    """
    from .batch import expand_inputs as expand
    from .batch import run_files
    keep = options.pop("keep", None)
    progress = options.pop("progress", None)
    _check_options(options.get("ratios", DEFAULT_RATIOS), options.get("refine", DEFAULT_REFINE),
                   options.get("thresholds", DEFAULT_THRESHOLDS),
                   options.get("criteria", DEFAULT_CRITERIA))
    if options.get("tiers") is not None:
        options["tiers"] = check_methods(options["tiers"])
    policy = _policy(options.pop("normals", "auto"), options.pop("crease_angle_deg", "auto"))
    options["normals"] = policy
    if keep is not None and not hasattr(keep, "merge"):
        if executor is not None:
            raise BadParameterError("keep= with an executor needs a merge(other) method (the "
                                    "workers' copies come back)")
        jobs = 1
    found = expand(inputs)
    found.check_not_empty()
    remote = executor is not None
    items = [(f, options, keep, remote) for f in found.files]
    n_done = [0]

    def on_done(out):
        record, kept = out
        if keep is not None and kept is not keep:
            keep.merge(kept)
        n_done[0] += 1
        if progress is not None:
            progress(n_done[0], len(items), record)

    def failed(item, reason):
        f = item[0]
        return (MeshStatistics(path=f.path, levels=(),
                               error=f"{f.path}: task failed on every try: {reason}"), None)

    outs = run_files(_lod_task, items, jobs=jobs, executor=executor, progress=on_done,
                     failed=failed, attach=_attach, size_of=_input_bytes,
                     key_prefix="meshtool-lod",
                     preload=["meshtool.lod", "meshtool.batch", "meshtool.pipeline",
                              "meshtool.loading", "meshtool.guard"])
    return tuple(record for record, _ in outs)
