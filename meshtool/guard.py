"""Deciding the flag per face: the diffuse criterion, then (with a scene) the specular guard.

This module is the one place where ``normalize`` is decided. The bake pipeline and the renderer
call :func:`decide_normalize`. Per face:

1. diffuse: the chosen criterion is at most the diffuse threshold (:func:`skip_allowed`);
   degenerate or undefined faces never skip;
2. no specular material on the face (ks = 0): nothing specular is evaluated, step 1 decides;
3. specular, view-independent (no scene, ``any_view``, no camera or no light): a highlight is
   assumed possible; the face also needs ``1 - (1 - bound)^n <= specular_budget``;
4. specular with lights and cameras: the highlight test. For each camera, the sum over lights
   of ``ks * intensity * max(0, max H.n)^n`` (a conservative bound of the face's specular
   term, :mod:`meshtool.kernels.highlight`) below ``specular_abs_level`` for every camera means
   no highlight (step 1 decides); otherwise the specular error decides as in step 3.

Only what the scene calls for is simulated, and :attr:`Decision.effects` says what ran and how
long it took (docs/scene.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .criteria import FaceCriteria

__all__ = ["Decision", "decide_normalize", "skip_allowed", "merge_effects", "check_threshold",
           "flags_digest", "check_normal_bits", "quantized_bound"]


def flags_digest(normalize) -> str:
    """sha256 (hex) of per-face flags, packed 8 faces per byte in face order.

    Every command reports it (bake's manifest and summary, ``info``, ``lod``, the report's
    pictures, ``render --compare``): the same digest means the same flags on every face.
    """
    import hashlib
    flags = np.asarray(normalize, dtype=bool).ravel()
    h = hashlib.sha256(b"meshtool-flags/1:%d:" % flags.size)
    h.update(np.packbits(flags).tobytes())
    return h.hexdigest()


def check_threshold(value, name: str = "threshold") -> float:
    """A valid threshold: a finite real number in [0, 1] (a relative error), as float.

    Raises
    ------
    BadParameterError
        A bool, a string, an array, NaN, an infinity or a number outside [0, 1]; the message
        names ``name`` and describes the value (never an array's contents).
    """
    import numbers

    from .errors import BadParameterError, describe_value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise BadParameterError(f"{name} must be a number in [0, 1], got "
                                f"{describe_value(value, typed=True)}")
    t = float(value)
    if not (np.isfinite(t) and 0.0 <= t <= 1.0):
        raise BadParameterError(f"{name} must be a finite number in [0, 1], got "
                                f"{describe_value(value)}")
    return t


def check_normal_bits(value, name: str = "normal_bits") -> int | None:
    """A valid ``normal_bits``: None, or one of 8, 10, 12, 16 (as int).

    Raises
    ------
    BadParameterError
        Anything else; the message names ``name``.
    """
    from .errors import BadParameterError, describe_value
    from .kernels.quantize import NORMAL_BITS
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
            or int(value) not in NORMAL_BITS:
        raise BadParameterError(f"{name} must be one of {', '.join(map(str, NORMAL_BITS))}, "
                                f"got {describe_value(value, typed=True)}")
    return int(value)


def quantized_bound(normal_bits: int, faces=None, vertex_normals32=None,
                    corner_normals32=None) -> np.ndarray:
    """(F,) float64: the exact bound of the normals after N-bit snorm quantization.

    The stored float32 normals (per vertex through ``faces``, or per corner) quantized as
    gltfpack quantizes them (:func:`meshtool.kernels.quantize.quantized_normals`) and decoded
    as a reader decodes them, not made unit; +inf where undefined.
    """
    from .kernels.bake_stats import face_eta_bound_stored
    from .kernels.quantize import quantized_normals
    if vertex_normals32 is not None:
        return face_eta_bound_stored(faces, quantized_normals(vertex_normals32, normal_bits))[1]
    q = quantized_normals(corner_normals32, normal_bits)
    return face_eta_bound_stored(None, None, q)[1]


@dataclass(frozen=True, eq=False)
class Decision:
    """Per-face decision.

    Attributes
    ----------
    normalize : (F,) bool
        True = the renderer must renormalize on this face.
    highlight : (F,) bool or None
        True = a highlight is possible on the face (None when nothing specular was evaluated).
    effects : dict
        Which effects were evaluated and the seconds each took, e.g.
        ``{"diffuse": 0.01}``; a report shows what a scene costs. Float values are seconds
        (``diffuse``, ``materials``, ``specular_error``, ``specular_view_independent``,
        ``highlight_prepare``, ``highlight_constant_h``, ``highlight_varying_h``); keys
        starting with ``n_`` are counts
        (``n_specular_faces``, ``n_highlight_faces``, ``n_lights``, ``n_cameras``,
        ``n_constant_h`` / ``n_varying_h`` light-camera pairs evaluated); ``rule`` names the
        specular rule applied (``"none"``, ``"view_independent"``, ``"highlight_test"``).
    """

    normalize: np.ndarray
    highlight: np.ndarray | None = None
    effects: dict = field(default_factory=dict)


#: Counts of the scene, not of the faces: the same for every part of one asset (max, not sum).
_SCENE_COUNTS = ("n_lights", "n_cameras")


def merge_effects(parts) -> dict:
    """One :attr:`Decision.effects` for an asset decided in parts (e.g. glTF primitives).

    Seconds and face / pair counts add up; ``n_lights`` and ``n_cameras`` (the scene's) take
    the largest; ``rule`` lists the distinct rules applied, in first-seen order, joined by
    ``"+"`` (e.g. ``"none+highlight_test"``). Counts stay ints.
    """
    out: dict = {}
    rules: list = []
    for eff in parts:
        for k, v in (eff or {}).items():
            if k == "rule":
                rules.extend(r for r in str(v).split("+") if r not in rules)
            elif isinstance(v, bool) or not isinstance(v, (int, float)):
                continue
            elif k in _SCENE_COUNTS:
                out[k] = max(out.get(k, v), v)
            else:
                out[k] = out.get(k, 0) + v
    if rules:
        out["rule"] = "+".join(rules)
    return out


def skip_allowed(value: np.ndarray, threshold: float) -> np.ndarray:
    """Faces whose criterion value permits skipping: ``value <= threshold``.

    The rule at the boundary: a value exactly equal to the threshold may skip (``<=``, in the
    dtype of ``value``, the threshold rounded to that dtype once). NaN and +inf never skip.
    """
    v = np.asarray(value)
    t = v.dtype.type(threshold) if v.dtype.kind == "f" else threshold
    with np.errstate(invalid="ignore"):
        return np.isfinite(v) & (v <= t)


def decide_normalize(criteria: FaceCriteria, *, criterion: str = "eta",
                     threshold: float | None = None, face_degenerate: np.ndarray | None = None,
                     scene=None, mesh=None, corner_normals=None, normal_bits: int | None = None,
                     faces=None, vertex_normals32=None, **_unused) -> Decision:
    """The normalize flag per face: the diffuse criterion and, where needed, the specular guard.

    Parameters
    ----------
    criteria : FaceCriteria
        Per-face criteria of the mesh (its ``bound`` drives the specular error).
    criterion : str
        Diffuse criterion name (``eta``, ``eta-quadratic``, ``eta-linear``, ``bound``).
    threshold : float, optional
        Diffuse threshold; default ``scene.diffuse_budget`` with a scene, else 0.005.
    face_degenerate : (F,) bool, optional
        Faces that always normalize; default ``mesh.face_degenerate`` when a mesh is given.
    scene : Scene, optional
        Lights, cameras, materials and budgets. None: view-independent rules with the materials
        of the file (glTF metallic-roughness, derived; other formats: no specular material).
    mesh : Mesh, optional
        Needed for materials per face and for the highlight test (positions, corner normals).
        Without it the scene's default material is used and the view-independent rule applies.
    corner_normals : (F, 3, 3) float array, optional
        The normals the flags are for, when they differ from ``mesh.corner_normals`` (e.g. the
        float32 normals that are written); default ``mesh.corner_normals``.
    normal_bits : {8, 10, 12, 16}, optional
        The normals will be stored as N-bit snorm values (gltfpack ``-vn N``): a face also
        needs the exact bound of its quantized normals (:func:`quantized_bound`) within
        ``threshold``, and the specular error is taken from the larger of the two bounds,
        as ``(1 + b)^n - 1`` (quantized normals may be longer than 1).
    faces, vertex_normals32 : (F, 3) int, (V, 3) float32, optional
        The stored normals per vertex, quantized with ``normal_bits``; without them the
        corner normals (``corner_normals``, else ``mesh.corner_normals``) are, as float32.

    Returns
    -------
    Decision
        ``normalize`` (F,) bool; ``highlight`` (F,) bool, or None when no face has a specular
        material (or neither scene nor mesh was given); ``effects``.

    Raises
    ------
    BadParameterError
        Unknown criterion; criteria, mesh and corner normals of different face counts.

    Notes
    -----
    Undefined cases (non-finite criteria, degenerate faces, zero or NaN normals) always get
    normalize = True, and highlight = True where the material is specular.
    """
    from .kernels.criteria import face_specular

    t0 = time.perf_counter()
    if threshold is None:
        threshold = 0.005 if scene is None else float(scene.diffuse_budget)
    from .criteria import CRITERIA
    from .errors import BadParameterError
    try:
        value = criteria.get(criterion)
    except (AttributeError, TypeError):
        value = None
    if value is None:
        raise BadParameterError(
            f"unknown criterion {criterion!r} (choose from {', '.join(CRITERIA)})")
    n_faces = int(np.asarray(value).shape[0])
    if mesh is not None and mesh.n_faces != n_faces:
        raise BadParameterError(
            f"criteria have {n_faces} faces but the mesh has {mesh.n_faces}", mesh.path)
    if corner_normals is not None and np.shape(corner_normals) != (n_faces, 3, 3):
        raise BadParameterError(
            f"corner_normals must have shape ({n_faces}, 3, 3), got {np.shape(corner_normals)}")
    ok = skip_allowed(value, threshold)
    bound_q = None
    normal_bits = check_normal_bits(normal_bits)
    if normal_bits is not None:
        if vertex_normals32 is not None:
            bound_q = quantized_bound(normal_bits, faces, vertex_normals32)
        else:
            cn = corner_normals if corner_normals is not None else \
                (mesh.corner_normals if mesh is not None else None)
            if cn is None:
                raise BadParameterError("normal_bits needs the stored normals (a mesh, "
                                        "corner_normals or vertex_normals32)")
            bound_q = quantized_bound(normal_bits, corner_normals32=np.asarray(cn, np.float32))
        if bound_q.shape != (n_faces,):
            raise BadParameterError(f"the quantized normals give {bound_q.shape[0]} faces, the "
                                    f"criteria {n_faces}")
        ok &= skip_allowed(bound_q, threshold)
    if face_degenerate is None and mesh is not None:
        face_degenerate = mesh.face_degenerate
    if face_degenerate is not None:
        ok &= ~np.asarray(face_degenerate, dtype=bool)
    effects = {"diffuse": time.perf_counter() - t0}
    if scene is None and mesh is None:
        effects["rule"] = "none"
        return Decision(normalize=~ok, highlight=None, effects=effects)

    # --- materials --------------------------------------------------------------------
    from .scene import Scene, face_materials, uniform_material
    t0 = time.perf_counter()
    one = uniform_material(mesh, scene) if mesh is not None else None
    if one is not None and one.ks <= 0:
        # one purely diffuse material for every face (a non-glTF mesh): nothing specular,
        # decided without (F,) material arrays
        effects.update(materials=time.perf_counter() - t0, n_specular_faces=0, rule="none")
        return Decision(normalize=~ok, highlight=None, effects=effects)
    if mesh is not None:
        fm = face_materials(mesh, scene)
        ks, shininess = fm.ks, fm.shininess
    else:
        m = scene.default_material
        ks = np.full(n_faces, float(m.ks))
        shininess = np.full(n_faces, float(m.shininess))
    spec = ~(ks <= 0)                     # NaN counts as specular (conservative)
    n_spec = int(np.count_nonzero(spec))
    effects["materials"] = time.perf_counter() - t0
    effects["n_specular_faces"] = n_spec
    if n_spec == 0:                       # no specular material: nothing specular at all
        effects["rule"] = "none"
        return Decision(normalize=~ok, highlight=None, effects=effects)

    sc = scene if scene is not None else Scene()
    idx = np.flatnonzero(spec)
    # --- specular error where a highlight may be (only the specular faces) -------------
    t0 = time.perf_counter()
    bound = np.asarray(criteria.bound)[idx]
    if bound_q is None:
        spec_err = face_specular(bound.astype(np.float64), shininess[idx])
    else:   # quantized normals may be longer than 1: the larger error, (1 + b)^n - 1
        bound = np.maximum(bound.astype(np.float64), bound_q[idx])
        with np.errstate(all="ignore"):
            spec_err = np.expm1(shininess[idx] * np.log1p(bound))
        spec_err = np.where(np.isnan(spec_err), np.inf, spec_err)
    spec_ok = skip_allowed(spec_err, sc.specular_budget)
    effects["specular_error"] = time.perf_counter() - t0

    view_independent = scene is None or mesh is None or sc.view_independent
    if view_independent:
        t0 = time.perf_counter()
        possible = np.ones(len(idx), dtype=bool)
        if scene is not None and sc.lights:
            # H . n <= 1 everywhere: the term is at most ks * sum of intensities
            total = ks[idx] * float(sum(li.intensity for li in sc.lights))
            possible = ~((total <= 0) | (total < sc.specular_abs_level))   # NaN: possible
        effects["specular_view_independent"] = time.perf_counter() - t0
        effects["rule"] = "view_independent"
        effects["n_lights"] = len(sc.lights) if scene is not None else 0
        effects["n_cameras"] = 0
    else:
        cn = mesh.corner_normals if corner_normals is None else corner_normals
        possible = _highlight_test(mesh, cn, sc, idx, ks[idx], shininess[idx], effects)
        effects["rule"] = "highlight_test"

    # undefined faces: a highlight is possible (and they normalize anyway)
    undefined = ~np.isfinite(bound)
    if face_degenerate is not None:
        undefined |= np.asarray(face_degenerate, dtype=bool)[idx]
    possible |= undefined
    highlight = np.zeros(n_faces, dtype=bool)
    highlight[idx] = possible
    effects["n_highlight_faces"] = int(np.count_nonzero(possible))
    skip = ok.copy()
    skip[idx] &= ~possible | spec_ok
    return Decision(normalize=~skip, highlight=highlight, effects=effects)


def _highlight_test(mesh, corner_normals, scene, idx, ks, shininess, effects):
    """(len(idx),) bool: a highlight is possible on the specular faces ``idx``."""
    from .kernels import highlight as hk

    t0 = time.perf_counter()
    cn = np.asarray(corner_normals)
    prepared = hk.prepare_normals(cn if len(idx) == len(cn) else cn[idx])
    effects["highlight_prepare"] = time.perf_counter() - t0
    n_sel = len(idx)
    centers = radii = None
    level = float(scene.specular_abs_level)
    possible = np.zeros(n_sel, dtype=bool)
    t_const = t_var = 0.0
    n_const = n_var = 0
    for cam in scene.cameras:
        ortho = cam.projection == "orthographic"
        total = np.zeros(n_sel)
        for light in scene.lights:
            directional = hasattr(light, "direction")
            if directional and ortho:              # one H for the light and camera
                t1 = time.perf_counter()
                l_axis = -np.asarray(light.direction, dtype=np.float64)
                l_axis = l_axis / np.linalg.norm(l_axis)
                v_axis = -cam.view_direction
                h_axis, h_half = hk.face_half_vector_cone(l_axis, 0.0, v_axis, 0.0)
                if float(h_half) > 0:              # L = -V: H undefined
                    hn = np.ones(n_sel)
                else:
                    hn = hk.face_max_hn(None, h_axis, prepared=prepared)
                t_const += time.perf_counter() - t1
                n_const += 1
            else:                                  # H varies over the face
                t1 = time.perf_counter()
                if centers is None:
                    centers, radii = hk.face_bounding_spheres(mesh.vertices,
                                                              np.asarray(mesh.faces)[idx])
                if directional:
                    lv = -np.asarray(light.direction, dtype=np.float64)
                    lv = lv / np.linalg.norm(lv)
                else:
                    lv = np.asarray(light.position, dtype=np.float64)
                ev = -cam.view_direction if ortho else np.asarray(cam.position, dtype=np.float64)
                hn = hk.face_max_hn_source(None, centers, radii, lv, not directional, ev, not ortho,
                                           prepared=prepared)
                t_var += time.perf_counter() - t1
                n_var += 1
            with np.errstate(all="ignore"):   # max(N.H, 0)^n is 0 for N.H <= 0, also n = 0
                term = np.where(hn <= 0, 0.0,
                                ks * float(light.intensity) * np.power(hn, shininess))
            total += np.where(np.isfinite(term), term, np.inf)   # NaN: possible
        possible |= (total > 0) & (total >= level)
    if n_const:
        effects["highlight_constant_h"] = t_const
    if n_var:
        effects["highlight_varying_h"] = t_var
    effects["n_constant_h"] = n_const
    effects["n_varying_h"] = n_var
    effects["n_lights"] = len(scene.lights)
    effects["n_cameras"] = len(scene.cameras)
    return possible
