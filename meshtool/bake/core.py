"""The bake of one mesh: normals -> criteria -> guard -> flags (:func:`bake`).

The flags are computed from the normals exactly as they are written (float32), so a reader
that recomputes the criteria from the file's normals gets the same flags (docs/schema.md).
For a glTF asset (canonical mesh-space faces, :mod:`meshtool.asset`) the per-instance
decisions are made here too (:mod:`meshtool.bake.instances`).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from ..errors import BadParameterError, describe_value
from ..guard import decide_normalize, quantized_bound
from ..io.base import RawMesh
from ..kernels.tiers import check_methods, face_tier
from ..loading import load
from ..mesh import Mesh
from ..normals import compute_normals
from .instances import decide_instances
from .records import BakeParameters, BakeResult, BakeStats
from .stored import criteria_from_stored, stored_normals

__all__ = ["bake", "decide_flags", "decide_tiers", "tiers_within",
           "FlagDecision", "Criterion", "NormalsMode"]

Criterion = Literal["eta", "eta-quadratic", "eta-linear", "bound"]
NormalsMode = Literal["auto", "file", "area", "angle", "uniform"]

def _renormal(mesh: Mesh, normals: str | None, crease_angle_deg):
    """Recompute the mesh's normals when ``normals``/``crease_angle_deg`` ask for it."""
    if normals is None and crease_angle_deg is None:
        return mesh
    if mesh.asset is not None:      # the file as read: its normals as stored, its warnings
        return compute_normals(mesh.asset, normals=normals or "auto",
                               crease_angle_deg=crease_angle_deg)
    raw = RawMesh(vertices=mesh.vertices, faces=mesh.faces, normals=mesh.authored_normals,
                  format=mesh.format or "ply", path=mesh.path or "",
                  vertex_attributes=dict(mesh.vertex_attributes), face_source=mesh.face_source,
                  warnings=list(mesh.warnings))
    return compute_normals(raw, normals=normals or "auto", crease_angle_deg=crease_angle_deg)


def bake(mesh, *, criterion: Criterion = "eta", threshold: float | None = None,
         normals: NormalsMode | None = None, crease_angle_deg: float | None = None,
         scene=None, normal_bits: int | None = None, tiers=None) -> BakeResult:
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
    tiers : sequence of str, optional
        Per-face method classes (issue 16), cheapest first, ending with ``exact``, e.g.
        ``("none", "newton", "exact")`` (:func:`meshtool.kernels.tiers.check_methods`):
        ``result.tier`` (:func:`decide_tiers`). None (default): the binary flag only.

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
    from ..scene import as_scene
    scene = as_scene(scene)
    if not isinstance(mesh, (Mesh, str, os.PathLike)):
        raise BadParameterError(f"mesh must be a Mesh or a file path, got "
                                f"{describe_value(mesh, typed=True)}")
    threshold = _threshold_for(threshold, scene)
    params = BakeParameters(criterion=criterion, threshold=threshold,
                            normals=normals or "auto", crease_angle_deg=crease_angle_deg,
                            scene=None if scene is None else _scene_tag(scene),
                            normal_bits=normal_bits, tiers=tiers)
    t0 = time.perf_counter()
    if not isinstance(mesh, Mesh):
        mesh = load(mesh, normals=normals or "auto",   # a path: the default normals policy
                    crease_angle_deg="auto" if crease_angle_deg is None else crease_angle_deg)
    else:
        mesh = _renormal(mesh, normals, crease_angle_deg)
    t1 = time.perf_counter()
    vn32, cn32 = stored_normals(mesh)
    crit = criteria_from_stored(mesh.faces, vn32, cn32, criterion=criterion)
    t2 = time.perf_counter()
    decision = decide_flags(mesh, crit, criterion=criterion, threshold=params.threshold,
                            scene=scene, vn32=vn32, cn32=cn32, params=params)
    normalize, highlight, effects, bad_meshes = (decision.normalize, decision.highlight,
                                                 decision.effects, decision.meshes_transform_warning)
    warnings = list(mesh.warnings) + list(decision.warnings)
    tier = None
    if params.tiers is not None:
        tier = decide_tiers(mesh, crit, decision, methods=params.tiers,
                            threshold=params.threshold, scene=scene, vn32=vn32, cn32=cn32,
                            normal_bits=params.normal_bits)
        normalize = decision.normalize if params.tiers[0] == "none" else \
            np.ones_like(decision.normalize)
    t3 = time.perf_counter()
    value = crit.get(criterion)
    stats = _stats(mesh, crit.eta, value, normalize, highlight, effects,
                   {"normals": t1 - t0, "criteria": t2 - t1, "decide": t3 - t2})
    if tier is not None:
        counts = np.bincount(tier.astype(np.int64), minlength=len(params.tiers))
        stats = replace(stats, faces_tier={m: int(c) for m, c in zip(params.tiers, counts)})
    return BakeResult(eta=crit.eta, bound=crit.bound, value=value, normalize=normalize,
                      highlight=highlight, vertex_normals=vn32, corner_normals=cn32, mesh=mesh,
                      params=params, stats=stats, warnings=tuple(warnings),
                      meshes_transform_warning=bad_meshes, tier=tier)


@dataclass(frozen=True)
class FlagDecision:
    """The bake's decision for a mesh's faces (:func:`decide_flags`).

    Attributes
    ----------
    normalize : (F,) bool
    highlight : (F,) bool or None
    effects : dict
        What the guard evaluated.
    meshes_transform_warning : tuple of int
        glTF meshes under a transform that is not a similarity (all their faces normalize).
    warnings : tuple of str
    """

    normalize: np.ndarray
    highlight: np.ndarray | None
    effects: dict
    meshes_transform_warning: tuple = ()
    warnings: tuple = ()


def decide_flags(mesh: Mesh, crit, *, criterion: str, threshold: float, scene=None,
                 vn32=None, cn32=None, params: BakeParameters | None = None) -> FlagDecision:
    """The flags of a mesh's faces from their criteria: the guard
    (:func:`meshtool.guard.decide_normalize`), then for a glTF asset the instance rules
    (:func:`meshtool.bake.instances.decide_instances`). Every command that reports flags
    (bake, info, lod, report, render) decides through this.

    Parameters
    ----------
    mesh : Mesh
    crit : FaceCriteria
        Of the stored (float32) normals (:func:`criteria_from_stored`).
    criterion, threshold, scene
        As in :func:`bake`.
    vn32, cn32 : arrays, optional
        The stored normals (:func:`stored_normals`; computed when both are None).
    params : BakeParameters, optional
        Default: from ``criterion`` and ``threshold``. Its ``normal_bits`` makes the guard
        decide for the quantized stored normals as well.
    """
    if vn32 is None and cn32 is None:
        vn32, cn32 = stored_normals(mesh)
    if params is None:
        params = BakeParameters(criterion=criterion, threshold=threshold)
    kw = {}
    if scene is not None:   # the highlight test reads the normals: give it the stored ones
        kw["corner_normals"] = (vn32.astype(np.float64)[mesh.faces] if vn32 is not None
                                else cn32.astype(np.float64))
    if params.normal_bits is not None:   # the stored normals, quantized by the guard
        kw.update(normal_bits=params.normal_bits, faces=mesh.faces, vertex_normals32=vn32)
        kw.setdefault("corner_normals", cn32)
    decision = decide_normalize(crit, criterion=criterion, threshold=threshold,
                                face_degenerate=mesh.face_degenerate, scene=scene, mesh=mesh,
                                **kw)
    normalize = np.asarray(decision.normalize, dtype=bool)
    highlight = None if decision.highlight is None else np.asarray(decision.highlight, dtype=bool)
    effects = dict(decision.effects)
    bad_meshes, warnings = (), ()
    if mesh.asset is not None and mesh.asset.instances and \
            mesh.asset.n_faces == mesh.n_faces:
        normalize, highlight, effects, bad_meshes, more = decide_instances(
            mesh, vn32, cn32, normalize, highlight, params, scene)
        warnings = tuple(more)
    return FlagDecision(normalize=normalize, highlight=highlight, effects=effects,
                        meshes_transform_warning=tuple(bad_meshes), warnings=warnings)


def decide_tiers(mesh: Mesh, crit, decision: FlagDecision, *, methods, threshold: float,
                 scene=None, vn32=None, cn32=None, normal_bits: int | None = None) -> np.ndarray:
    """The class of each face (issue 16): an index into ``methods``, from the same bound,
    highlight and budget (``threshold``) as the flags. Every command that reports classes
    (bake, render ``tiered`` with computed classes, lod, report) decides through this.

    * With ``none`` among the methods, a face is class ``none`` exactly where the flags say
      skip (``decision.normalize`` False), so ``normalize == (class != none)`` and
      ``--tiers none,exact`` gives the binary flags bit for bit.
    * Every other face gets the cheapest of the remaining methods whose proven worst
      relative diffuse error (:func:`meshtool.kernels.tiers.method_error` of the face's
      bound and excess, the longest stored corner normal minus one) is within
      ``threshold``, and, where a highlight is possible, whose specular error is within the
      scene's specular budget (:func:`meshtool.kernels.tiers.face_tier`).
    * ``exact``: degenerate and undefined faces, and every face of a glTF mesh instanced
      under a transform that is not a similarity (``decision.meshes_transform_warning``).
    * With ``normal_bits`` the bound is the larger of the stored and the quantized normals'
      (:func:`meshtool.guard.quantized_bound`), and so is the excess.

    Parameters
    ----------
    mesh : Mesh
    crit : FaceCriteria
        Of the stored normals (``bound`` is read).
    decision : FlagDecision
        :func:`decide_flags` of the same mesh, criteria and threshold.
    methods : sequence of str
        Cheapest first, ending with ``exact`` (:func:`meshtool.kernels.tiers.check_methods`).
    threshold : float
        The diffuse budget.
    scene : Scene, optional
        Its specular budget; default that of ``Scene()`` (as the guard's).
    vn32, cn32 : arrays, optional
        The stored normals (:func:`stored_normals`; computed when both are None).
    normal_bits : int, optional

    Returns
    -------
    (F,) int8
    """
    from ..criteria import face_criteria
    from ..scene import Scene, face_materials

    names = check_methods(methods)
    if vn32 is None and cn32 is None:
        vn32, cn32 = stored_normals(mesh)
    if vn32 is not None:
        excess = face_criteria(vertex_normals=vn32, faces=mesh.faces, criteria=["excess"],
                               dtype=np.float64).excess
    else:
        excess = face_criteria(cn32, criteria=["excess"], dtype=np.float64).excess
    bound = np.asarray(crit.bound, dtype=np.float64)
    excess = np.asarray(excess, dtype=np.float64)
    if normal_bits is not None:
        bq = quantized_bound(normal_bits, mesh.faces, vn32, cn32)
        bound = np.maximum(bound, bq)
        excess = np.maximum(excess, bq)
    degenerate = np.asarray(mesh.face_degenerate, dtype=bool)
    if decision.meshes_transform_warning and mesh.face_source is not None:
        degenerate = degenerate | np.isin(np.asarray(mesh.face_source.face_mesh),
                                          decision.meshes_transform_warning)
    kw = {}
    if decision.highlight is not None:
        kw = {"highlight": decision.highlight,
              "shininess": np.asarray(face_materials(mesh, scene).shininess, np.float64),
              "specular_budget": float((scene or Scene()).specular_budget)}
    return tiers_within(bound, excess, decision.normalize, methods=names,
                        threshold=threshold, face_degenerate=degenerate, **kw)


def tiers_within(bound, excess, normalize, *, methods, threshold: float, face_degenerate=None,
                 highlight=None, shininess=None, specular_budget=None) -> np.ndarray:
    """The class rule of :func:`decide_tiers` on plain arrays: ``none`` where ``normalize``
    is False (when ``none`` is a method), elsewhere
    :func:`meshtool.kernels.tiers.face_tier` over the other methods.

    Parameters
    ----------
    bound, excess : (F,) float64
    normalize : (F,) bool
        The flags the classes go with.
    methods : tuple of str
        Checked (:func:`meshtool.kernels.tiers.check_methods`).
    threshold : float
    face_degenerate, highlight, shininess, specular_budget
        As :func:`meshtool.kernels.tiers.face_tier` takes them.

    Returns
    -------
    (F,) int8
    """
    names = check_methods(methods)
    has_none = names[0] == "none"
    tier = face_tier(bound, budget=threshold, methods=names[1:] if has_none else names,
                     excess=excess, face_degenerate=face_degenerate, highlight=highlight,
                     shininess=shininess, specular_budget=specular_budget)
    if has_none:
        tier = np.where(normalize, tier + 1, 0).astype(np.int8)
    return tier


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


def _all_finite(a) -> bool:
    """Whether a float array has no NaN or infinity, from its two extremes (NaN propagates
    through both): no (F,) boolean arrays."""
    return a.size == 0 or bool(np.isfinite(a.max()) and np.isfinite(a.min()))


def _stats(mesh, eta, value, normalize, highlight, effects, seconds) -> BakeStats:
    n = mesh.n_faces
    n_norm = int(np.count_nonzero(normalize))
    skip = ~normalize
    areas = mesh.face_areas()        # compiled, scale-robust (no overflow at 1e100)
    total = float(areas.sum())
    skip_area = float(np.add.reduce(areas, where=skip)) if n else 0.0  # no BLAS (np.dot)
    del areas, skip
    eta_finite = _all_finite(eta)
    eta_f = eta if eta_finite else eta[np.isfinite(eta)]   # no (F,) copy as a rule
    value_finite = eta_finite if value is eta else _all_finite(value)
    return BakeStats(
        faces=n, vertices=mesh.n_vertices, faces_normalize=n_norm, faces_skip=n - n_norm,
        skip_rate=(n - n_norm) / n if n else 0.0,
        skip_rate_area=skip_area / total if total > 0 else 0.0,
        faces_undefined=0 if value_finite else int(np.count_nonzero(~np.isfinite(value))),
        faces_degenerate=int(np.count_nonzero(mesh.face_degenerate)),
        faces_highlight=None if highlight is None else int(np.count_nonzero(highlight)),
        eta_max=float(eta_f.max()) if eta_f.size else None,
        eta_mean=float(eta_f.mean()) if eta_f.size else None,
        normals_source=mesh.normals_source, effects=effects, seconds=seconds)
