"""``render_views``: rasterize once, shade the same coverage with each method, compare."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import BadParameterError
from ..kernels.shading import METHODS
from ..kernels.tiers import DEFAULT_METHODS
from ..scene import DEFAULT_SCENE, Camera, DirectionalLight, PointLight, Scene
from .metrics import BoundCheck, check_bound, image_metrics, relative_error, to_uint8
from .tiers import FaceTiers, as_face_tiers, face_tiers, proven_error

__all__ = ["render_views", "RenderResult", "ShadingParams", "shading_params", "rasterize_mesh",
           "face_flags", "material_warnings", "TEXTURED_COLOUR"]

#: glTF texture slots that make a material's colour (kd, ks, n) come from a texture.
TEXTURED_COLOUR = ("baseColorTexture", "metallicRoughnessTexture")


@dataclass(frozen=True, eq=False)
class ShadingParams:
    """Everything the shading kernel reads besides the coverage, in the working dtype.

    Attributes
    ----------
    kd, ks, shininess : (F,) per-face material
    ambient : float
    dir_l : (D, 3) unit vectors toward each directional light (``-direction``); dir_i (D,)
    pt_pos : (P, 3) point light positions; pt_i (P,)
    eye : (3,) camera position; view : (3,) unit vector toward the viewer (orthographic)
    orthographic : bool
    has_specular : bool, some face has ks > 0 and some light exists
    """

    kd: np.ndarray
    ks: np.ndarray
    shininess: np.ndarray
    ambient: float
    dir_l: np.ndarray
    dir_i: np.ndarray
    pt_pos: np.ndarray
    pt_i: np.ndarray
    eye: np.ndarray
    view: np.ndarray
    orthographic: bool
    has_specular: bool

    @property
    def terms(self) -> dict:
        """Which terms the kernel evaluates (for reports)."""
        return {"ambient": self.ambient != 0, "diffuse": bool(len(self.dir_i) + len(self.pt_i)),
                "specular": self.has_specular, "point_lights": int(len(self.pt_i)),
                "directional_lights": int(len(self.dir_i))}


def face_materials(mesh, scene: Scene | None):
    """Per-face (kd, ks, shininess) float64, as the guard sees them.

    Uses :func:`meshtool.scene.face_materials` (by mesh name, glTF material name, derived
    from glTF metallic-roughness, else the default material).
    """
    from ..scene import face_materials as _fm
    fm = _fm(mesh, scene)
    return (np.asarray(fm.kd, np.float64), np.asarray(fm.ks, np.float64),
            np.asarray(fm.shininess, np.float64))


def material_warnings(mesh, scene: Scene | None = None) -> tuple[str, ...]:
    """What the shading leaves out of the mesh's own materials, as lines for a user.

    A glTF material whose base colour or metallic-roughness comes from a texture
    (:data:`TEXTURED_COLOUR`) is shaded with its factors (:func:`meshtool.scene.gltf_material`
    derives kd, ks and n from them): textures are not sampled. Faces given a scene material
    (by mesh or material name, or ``gltf_materials = "default"``) are not concerned.

    Returns
    -------
    tuple of str
        One line for all such materials, or none.
    """
    from ..scene import face_materials as _fm
    fs = getattr(mesh, "face_source", None)
    if fs is None or not fs.materials or mesh.n_faces == 0:
        return ()
    derived = _fm(mesh, None if scene is DEFAULT_SCENE else scene).source == 3
    used = set(np.unique(np.asarray(fs.face_material)[derived]).tolist())
    names = []
    for i, info in enumerate(fs.materials):
        slots = [t for t in info.get("textures", ()) if t in TEXTURED_COLOUR]
        if i in used and slots:
            bc = ", ".join(f"{c:g}" for c in info.get("base_color", (1, 1, 1, 1))[:3])
            names.append(f"'{info.get('name') or i}' ({' and '.join(slots)}; base colour {bc}, "
                         f"metallic {info.get('metallic', 1.0):g}, "
                         f"roughness {info.get('roughness', 1.0):g})")
    if not names:
        return ()
    one = len(names) == 1
    return (f"{len(names)} glTF material{'' if one else 's'} take{'s' if one else ''} "
            f"{'its' if one else 'their'} colour from textures, which the renderer does not "
            f"sample: shaded with {'its' if one else 'their'} factors: " + "; ".join(names),)


def shading_params(mesh, scene: Scene, proj, dtype) -> ShadingParams:
    """Collect the scene's lights and materials for the kernel (working dtype).

    With :data:`~meshtool.scene.DEFAULT_SCENE` the materials are those the guard uses without
    a scene (``face_materials(mesh, None)``).
    """
    dt = np.dtype(dtype)
    kd, ks, sh = face_materials(mesh, None if scene is DEFAULT_SCENE else scene)
    dirs = [l for l in scene.lights if isinstance(l, DirectionalLight)]
    pts = [l for l in scene.lights if isinstance(l, PointLight)]
    other = [l for l in scene.lights if not isinstance(l, (DirectionalLight, PointLight))]
    if other:
        raise BadParameterError(f"unsupported light type {type(other[0]).__name__}")
    dir_l = np.zeros((len(dirs), 3))
    for i, l in enumerate(dirs):
        d = np.asarray(l.direction, dtype=np.float64)
        nd = np.linalg.norm(d)
        if not np.isfinite(nd) or nd == 0:
            raise BadParameterError("directional light has a zero or non-finite direction")
        dir_l[i] = -d / nd
    dir_i = np.array([float(l.intensity) for l in dirs])
    pt_pos = np.array([np.asarray(l.position, np.float64) for l in pts]).reshape(-1, 3)
    pt_i = np.array([float(l.intensity) for l in pts])
    has_spec = bool((ks > 0).any()) and len(scene.lights) > 0
    return ShadingParams(
        kd=kd.astype(dt), ks=ks.astype(dt), shininess=sh.astype(dt), ambient=float(scene.ambient),
        dir_l=dir_l.astype(dt), dir_i=dir_i.astype(dt), pt_pos=pt_pos.astype(dt),
        pt_i=pt_i.astype(dt), eye=proj.eye.astype(dt), view=(-proj.forward).astype(dt),
        orthographic=bool(proj.orthographic), has_specular=has_spec)


def face_flags(mesh, *, scene=None, criterion: str = "eta", threshold: float | None = None):
    """normalize flags (F,) bool exactly as :func:`meshtool.pipeline.bake` decides them.

    The bake's own call, so the flags are those a baked file would hold: criteria of the
    stored (float32) normals, the guard with ``scene`` and the mesh's materials
    (:func:`meshtool.guard.decide_normalize`). ``threshold`` None: the scene's diffuse
    budget, else 0.005.
    """
    from ..pipeline import bake

    return np.asarray(bake(mesh, criterion=criterion, threshold=threshold, scene=scene).normalize,
                      dtype=bool)


def _parse_size(size):
    try:
        w, h = int(size[0]), int(size[1])
    except (TypeError, ValueError, IndexError):
        raise BadParameterError(f"size must be (width, height), got {size!r}") from None
    if w < 1 or h < 1 or w > 16384 or h > 16384 or w * h > 8192 * 8192:
        raise BadParameterError(
            f"image size must be 1..16384 per side and at most 8192^2 pixels, got {w}x{h}")
    return w, h


def rasterize_mesh(mesh, *, camera: Camera | None = None, size=(512, 512), dtype=np.float32):
    """Project and rasterize a mesh; returns (face_id, bary, depth, projected, camera)."""
    from .camera import fit_camera, project
    from .raster import rasterize

    w, h = _parse_size(size)
    if mesh.n_faces == 0:
        raise BadParameterError("mesh has no faces to render", mesh.path)
    try:
        if camera is None:
            camera = fit_camera(mesh.vertices, size=(w, h))
        proj = project(mesh.vertices, camera, (w, h))
    except BadParameterError as exc:
        raise (exc if exc.path or mesh.path is None else exc.with_path(mesh.path)) from None
    face_id, bary, depth = rasterize(proj.screen, proj.visible, mesh.faces, (w, h), dtype=dtype)
    return face_id, bary, depth, proj, camera


@dataclass(frozen=True, eq=False)
class RenderResult:
    """One view of a mesh shaded with several methods over the same coverage.

    Attributes
    ----------
    images : dict[str, (H, W, 3) uint8]
        One per method; ``"error"``: heat map of the relative error of the last non-exact
        method (``adaptive`` when rendered) against ``exact`` (linear scale 0 .. its max,
        ``metrics[m]["max_rel_error"]``); ``"flags"``: faces coloured by their normalize flag
        (orange = 1, blue = 0), lit by the exact shading.
    intensity : dict[str, (H, W) float]
        The shaded intensities (1 = white) before quantization, working dtype.
    metrics : dict[str, dict]
        Per method, against ``exact``: see :func:`~meshtool.render.metrics.image_metrics`,
        plus ``bound_violations`` (pixels whose diffuse error of skipping exceeds the face's
        bound; for ``none`` every face is checked, for ``adaptive`` the faces that skip; None
        for methods that do not skip) and ``ms`` (shading time).
    face_id : (H, W) int32; bary : (H, W, 3); covered : (H, W) bool
    normalize : (F,) bool, the flags ``adaptive`` used
    bound_check : BoundCheck or None (when ``check_bound=False``)
    camera : Camera; terms : dict of the evaluated shading terms
    timings : dict, seconds of ``raster`` and of each method
    error_method : str or None, the method shown in ``images["error"]``
    warnings : tuple of str, what the shading leaves out of the file (:func:`material_warnings`)
    tiers : FaceTiers or None
        The classes ``tiered`` used (None when it was not rendered); with it
        ``images["tiers"]``: faces coloured by class (:data:`TIER_COLOURS`), lit.
    tier_check : BoundCheck or None
        The per-class bound check of ``tiered``: each lit pixel's measured relative diffuse
        error against its face's proven error under its class's method
        (:func:`meshtool.render.tiers.proven_error`; ``face_bound`` holds those errors).
    """

    images: dict
    intensity: dict
    metrics: dict
    face_id: np.ndarray
    bary: np.ndarray
    covered: np.ndarray
    normalize: np.ndarray
    bound_check: BoundCheck | None
    camera: Camera
    terms: dict
    timings: dict = field(default_factory=dict)
    error_method: str | None = None
    warnings: tuple = ()
    tiers: FaceTiers | None = None
    tier_check: BoundCheck | None = None


FLAG_COLOURS = np.array([[0.30, 0.55, 1.00],    # normalize = 0 (skips)
                         [1.00, 0.55, 0.20]])   # normalize = 1
#: Colour of each class's method in ``images["tiers"]`` (none blue, newton green, taylor
#: yellow, rsqrt purple, exact orange).
TIER_COLOURS = {"none": (0.30, 0.55, 1.00), "newton": (0.35, 0.80, 0.35),
                "taylor": (0.95, 0.85, 0.25), "rsqrt": (0.70, 0.45, 0.90),
                "exact": (1.00, 0.55, 0.20)}


def _lit_colours(face_colour, ref, face_id, covered):
    """(H, W, 3) uint8: each covered pixel in its face's colour times the exact intensity."""
    lit = np.clip(np.nan_to_num(np.asarray(ref, np.float64)), 0, 1)
    col = face_colour[np.where(covered, face_id, 0)] * lit[..., None]
    col[~covered] = 0
    return np.rint(col * 255).astype(np.uint8)


def render_views(mesh, *, normalize=None, scene: Scene | None = None, size=(512, 512),
                 methods=("exact", "adaptive"), camera: Camera | int | None = None,
                 criterion: str = "eta", threshold: float | None = None, dtype=np.float32,
                 check: bool = True, tiers=None, tier_methods=None) -> RenderResult:
    """Render one view of ``mesh`` with each shading method over one shared coverage.

    Parameters
    ----------
    mesh : meshtool.mesh.Mesh
    normalize : (F,) bool, optional
        Flags for ``adaptive`` (e.g. read from a baked file); when None, those
        ``pipeline.bake(mesh, criterion, threshold, scene)`` computes (:func:`face_flags`;
        threshold None: the scene's diffuse budget, else 0.005).
    scene : Scene, optional
        Lights, cameras, materials; :data:`meshtool.scene.DEFAULT_SCENE` when None.
    size : (W, H)
    methods : sequence of str
        Any of :data:`meshtool.kernels.shading.METHODS`; ``exact`` is always rendered (it
        is the reference).
    camera : Camera or int, optional
        A camera, or the index of one of the scene's cameras; default: the scene's first
        camera, else a perspective camera fitted to the mesh bounds.
    dtype : float32 (default, as a GPU) or float64
        Working precision of the shading.
    check : bool
        Run the bound check (diffuse error of skipping vs ``face_criteria(...).bound``), and
        for ``tiered`` the per-class check (``tier_check``).
    tiers : FaceTiers or (F,) int array, optional
        Classes for ``tiered`` (e.g. :func:`meshtool.render.tiers.read_baked_tiers`), an array
        indexing ``tier_methods``; when None, those :func:`meshtool.render.tiers.face_tiers`
        computes (the bake's bound and guard, budget ``threshold``).
    tier_methods : sequence of str, optional
        The methods of the classes, cheapest first, ending with ``exact``; default
        :data:`meshtool.kernels.tiers.DEFAULT_METHODS`.

    Returns
    -------
    RenderResult

    Raises
    ------
    BadParameterError
        Unknown method, bad size, flags or classes of the wrong length, no faces.
    """
    from .images import gray_rgb, heat_map
    from .shade import diffuse_pair, shade, tier_codes

    scene = DEFAULT_SCENE if scene is None else scene
    dt = np.dtype(dtype)
    if dt not in (np.float32, np.float64):
        raise BadParameterError(f"dtype must be float32 or float64, got {dt}")
    methods = tuple(methods)
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise BadParameterError(f"unknown shading method {bad[0]!r}; choose from {', '.join(METHODS)}")
    order = ("exact",) + tuple(m for m in dict.fromkeys(methods) if m != "exact")
    if isinstance(camera, (int, np.integer)):
        if not 0 <= camera < len(scene.cameras):
            raise BadParameterError(f"scene has {len(scene.cameras)} cameras, no camera {camera}")
        camera = scene.cameras[camera]
    elif camera is None and scene.cameras:
        camera = scene.cameras[0]
    if normalize is not None:
        given = np.asarray(normalize)
        if given.shape != (mesh.n_faces,):
            raise BadParameterError(
                f"normalize flags must have shape ({mesh.n_faces},), got {given.shape}", mesh.path)
    if "tiered" in order:
        if tiers is None:
            tiers = face_tiers(mesh, scene=None if scene is DEFAULT_SCENE else scene,
                               threshold=threshold, methods=tier_methods or DEFAULT_METHODS,
                               criterion=criterion)
        else:
            tiers = as_face_tiers(tiers, mesh.n_faces, tier_methods, path=mesh.path)
        codes = tier_codes(tiers.tier, tiers.methods)
    else:
        tiers = codes = None

    t0 = time.perf_counter()
    face_id, bary, _depth, proj, camera = rasterize_mesh(mesh, camera=camera, size=size, dtype=dt)
    timings = {"raster": time.perf_counter() - t0}
    covered = face_id >= 0
    cn = np.ascontiguousarray(mesh.corner_normals, dtype=dt)
    verts = np.ascontiguousarray(mesh.vertices, dtype=dt)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    params = shading_params(mesh, scene, proj, dt)

    crit = None
    if check:
        from ..criteria import face_criteria
        crit = face_criteria(mesh.corner_normals, criteria=["bound", "excess"])
    if normalize is None:
        flags = face_flags(mesh, scene=None if scene is DEFAULT_SCENE else scene,
                           criterion=criterion, threshold=threshold)
    else:
        flags = given.astype(bool)
    flags = np.ascontiguousarray(flags)

    intensity = {}
    for m in order:
        t1 = time.perf_counter()
        intensity[m] = shade((face_id, bary), cn, verts, faces, m, flags, params, codes=codes)
        timings[m] = time.perf_counter() - t1
    ref = intensity["exact"]

    bcheck = None
    n_adaptive_viol = None
    if check:
        d_exact, d_none, d_abs = diffuse_pair((face_id, bary), cn, verts, faces, params)
        bound = np.asarray(crit.bound, dtype=np.float64)
        n_lit = int(np.count_nonzero(covered & (np.asarray(ref) > 0)))   # image_metrics' n_lit
        bcheck = check_bound(face_id, d_exact, d_none, d_abs, bound, eps=float(np.finfo(dt).eps),
                             n_lit=n_lit)
        vf = bcheck.violations[:, 2].astype(np.int64)
        n_adaptive_viol = int(np.count_nonzero(~flags[vf]))   # on the faces that skip
    tcheck = None
    if check and tiers is not None:
        d_exact, d_tier, d_abs = diffuse_pair((face_id, bary), cn, verts, faces, params,
                                              "tiered", codes=codes)
        proven = proven_error(tiers, crit.bound, crit.excess)
        tcheck = check_bound(face_id, d_exact, d_tier, d_abs, proven, eps=float(np.finfo(dt).eps))

    images = {}
    metrics = {}
    for m in order:
        images[m] = gray_rgb(to_uint8(intensity[m]))
        met = image_metrics(intensity[m], ref, covered)
        met["ms"] = 1e3 * timings[m]
        if check and m == "none":
            met["bound_violations"] = int(len(bcheck.violations))
        elif check and m == "adaptive":
            met["bound_violations"] = n_adaptive_viol
        elif check and m == "tiered":
            met["bound_violations"] = int(len(tcheck.violations))
        else:
            met["bound_violations"] = None
        if m == "adaptive":
            met["skip_rate"] = float(np.mean(~flags)) if len(flags) else 0.0
            lit_faces = np.unique(face_id[covered])
            met["skip_rate_visible"] = float(np.mean(~flags[lit_faces])) if len(lit_faces) else 0.0
        if m == "tiered":
            met["tier_methods"] = list(tiers.methods)
            met["tier_shares"] = tiers.shares()
            met["tier_shares_visible"] = tiers.shares(np.unique(face_id[covered]))
            met["tier_shares_fragments"] = tiers.shares(face_id[covered])
        metrics[m] = met

    others = [m for m in order if m != "exact"]
    error_method = next((m for m in ("adaptive", "tiered") if m in others),
                        others[-1] if others else None)
    if error_method is not None:
        err, _ = relative_error(intensity[error_method], ref, covered)
        images["error"], _ = heat_map(err, covered)
    else:
        images["error"] = np.zeros(ref.shape + (3,), np.uint8)
    images["flags"] = _lit_colours(FLAG_COLOURS[flags.astype(int)], ref, face_id, covered)
    if tiers is not None:
        palette = np.array([TIER_COLOURS[m] for m in tiers.methods])
        images["tiers"] = _lit_colours(palette[tiers.tier.astype(np.int64)], ref, face_id,
                                       covered)

    return RenderResult(images=images, intensity=intensity, metrics=metrics, face_id=face_id,
                        bary=bary, covered=covered, normalize=flags, bound_check=bcheck,
                        camera=camera, terms=params.terms, timings=timings,
                        error_method=error_method, warnings=material_warnings(mesh, scene),
                        tiers=tiers, tier_check=tcheck)
