"""The bake's records: parameters, per-mesh statistics, the per-face result, per-file results.

Small frozen dataclasses between stages (STYLE.md); every JSON they make is strict (non-finite
floats become ``null``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import BadParameterError
from ..mesh import Mesh

__all__ = ["SCHEMA_VERSION", "BakeParameters", "BakeStats", "BakeResult",
           "FileBake", "json_safe", "record_stats"]

#: Version tag written into every output (PLY header record, glTF extras).
SCHEMA_VERSION = "meshtool/1"


@dataclass(frozen=True)
class BakeParameters:
    """Everything that decides the flags; recorded in every output and compared on reruns."""

    criterion: str = "eta"
    threshold: float = 0.005
    normals: str = "auto"
    crease_angle_deg: float | None = None
    scene: str | None = None          # content hash of the scene file, None without a scene
    normal_bits: int | None = None    # decide for N-bit snorm normals (gltfpack -vn N)
    tiers: tuple | None = None        # per-face method classes, cheapest first (issue 16)

    def __post_init__(self):
        from ..criteria import CRITERIA
        if self.criterion not in CRITERIA:
            raise BadParameterError(
                f"unknown criterion {self.criterion!r}; choose from {', '.join(CRITERIA)}")
        from ..guard import check_threshold
        from ..normals import check_crease_angle
        object.__setattr__(self, "threshold", check_threshold(self.threshold))
        if self.normals not in ("auto", "file", "area", "angle", "uniform"):
            raise BadParameterError(
                f"unknown normals mode {self.normals!r}; choose from auto, file, area, angle, uniform")
        object.__setattr__(self, "crease_angle_deg", check_crease_angle(self.crease_angle_deg))
        from ..guard import check_normal_bits
        object.__setattr__(self, "normal_bits", check_normal_bits(self.normal_bits))
        if self.tiers is not None:
            from ..kernels.tiers import check_methods
            object.__setattr__(self, "tiers", check_methods(self.tiers))

    def to_json(self) -> dict:
        """The record's parameters; ``normal_bits`` and ``tiers`` (a list of method names)
        only when set (records written before the options existed stay equal, so resume
        keeps their outputs)."""
        d = asdict(self)
        for key in ("normal_bits", "tiers"):
            if d[key] is None:
                del d[key]
        if "tiers" in d:
            d["tiers"] = list(d["tiers"])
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
    faces_tier : dict or None
        ``{method: faces}`` of a bake with classes (``tiers=``), in class order; None
        without.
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
    faces_tier: dict | None = None

    def to_json(self) -> dict:
        """Strict JSON; ``faces_tier`` only for a bake with classes."""
        d = json_safe(asdict(self))
        if d["faces_tier"] is None:
            del d["faces_tier"]
        return d

    @property
    def tier_shares(self) -> dict | None:
        """``{method: fraction of the faces}`` of a bake with classes, else None."""
        if self.faces_tier is None:
            return None
        n = max(self.faces, 1)
        return {m: c / n for m, c in self.faces_tier.items()}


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
    meshes_transform_warning : tuple of int
        glTF: the meshes instanced under a transform that is not a rotation times a uniform
        scale, whose faces all normalize (docs/schema.md, Transforms).
    tier : (F,) int8 or None
        The class of each face, an index into ``params.tiers`` (:func:`meshtool.bake.core.decide_tiers`);
        None for a bake without classes. ``normalize == (tier != none)``.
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
    meshes_transform_warning: tuple = ()
    tier: np.ndarray | None = None

    @property
    def tier_methods(self) -> tuple:
        """The classes' method names (``params.tiers``; empty without classes)."""
        return tuple(self.params.tiers or ())


def json_safe(obj):
    """Replace non-finite floats by None and numpy scalars by Python ones (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    return obj


@dataclass(frozen=True)
class FileBake:
    """What :func:`meshtool.bake.bake_file` did with one file.

    Attributes
    ----------
    stats : dict
        The bake statistics (:meth:`BakeStats.to_json`; glTF -> PLY adds ``world_faces``).
    warnings : tuple of str
        Problems of the input and how they were handled.
    dropped : tuple of str
        What the output format could not hold, and references left out
        (``--skip-outside-resources``), one line each.
    files : tuple of str
        Every file written: the output first, then its companions (a .gltf's buffer, copied
        textures); the batch's resume records their sizes and checksums.
    flags_sha256 : str or None
        :func:`meshtool.guard.flags_digest` of the flags written (PLY outputs).
    """

    stats: dict
    warnings: tuple = ()
    dropped: tuple = ()
    files: tuple = ()
    flags_sha256: str | None = None


def record_stats(stats: dict) -> dict:
    """The bake statistics as written into an output file's record: without timings.

    Seconds (``seconds``, ``stages``, and the float entries of ``effects``, which are the seconds each
    effect took) differ from run to run and machine to machine; an output must not, so that
    the same input and parameters give the same bytes wherever and however often it is baked
    (a batch on a cluster and one in this process give identical files). The timings stay in
    ``summary.json``.
    """
    out = {k: v for k, v in stats.items() if k not in ("seconds", "stages")}
    if isinstance(out.get("effects"), dict):
        out["effects"] = {k: v for k, v in out["effects"].items() if not isinstance(v, float)}
    return out
