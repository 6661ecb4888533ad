"""Scene description: lights, viewers, materials and the error budgets (the specular guard).

Conventions (shared by the guard and the renderer):
- ``DirectionalLight.direction`` is the direction the light travels (as in glTF
  KHR_lights_punctual); the unit vector from a surface point toward the light is
  ``L = -direction``.
- Blinn-Phong: ``I = ambient * kd + sum_lights intensity * (kd * max(N.L, 0) + ks * max(N.H, 0)^n)``
  with ``H = normalize(L + V)``, ``V`` the unit vector from the surface point to the viewer.
  Point lights are not attenuated with distance.
- ``any_view=True`` (or no cameras) means the asset must be safe from every direction.

Contents, by stage: the records (:class:`DirectionalLight`, :class:`PointLight`,
:class:`Camera`, :class:`Material`, :class:`Scene`), parsing (:func:`load_scene`,
:meth:`Scene.from_dict`, validated field by field, every error a
:class:`~meshtool.errors.BadParameterError` naming the file and the field), and the per-face
material assignment (:func:`face_materials`, :func:`material_from_pbr`). The file format is
described in ``docs/scene.md`` and ``meshtool/schema/scene.schema.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import BadFileError, BadParameterError, UnsupportedFormatError

__all__ = ["DirectionalLight", "PointLight", "Camera", "Material", "Scene", "DEFAULT_SCENE",
           "FaceMaterials", "load_scene", "face_materials", "gltf_material", "material_from_pbr",
           "SCENE_VERSION", "PBR_MIN_ROUGHNESS"]

#: Value of the optional top-level ``version`` key of a scene file.
SCENE_VERSION = "meshtool-scene/1"

#: Perceptual roughness is clamped to at least this before mapping to a Blinn-Phong exponent
#: (Filament's MIN_PERCEPTUAL_ROUGHNESS): roughness 0 would give an infinite exponent.
PBR_MIN_ROUGHNESS = 0.045


def _vec(x):
    a = np.asarray(x, dtype=np.float64).reshape(3)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class DirectionalLight:
    direction: np.ndarray          # (3,) unit, direction of travel
    intensity: float = 1.0

    def __post_init__(self):
        d = _vec(self.direction)
        n = float(np.linalg.norm(d))
        if np.isfinite(n) and n > 0 and n != 1.0:
            d = _vec(d / n)
        object.__setattr__(self, "direction", d)


@dataclass(frozen=True, eq=False)
class PointLight:
    position: np.ndarray           # (3,)
    intensity: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "position", _vec(self.position))


@dataclass(frozen=True, eq=False)
class Camera:
    position: np.ndarray           # (3,)
    target: np.ndarray             # (3,)
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    projection: str = "perspective"   # or "orthographic"
    fov_deg: float = 40.0              # vertical field of view (perspective)
    ortho_height: float | None = None  # view height in world units (orthographic); None = fit

    def __post_init__(self):
        for name in ("position", "target", "up"):
            object.__setattr__(self, name, _vec(getattr(self, name)))

    @property
    def view_direction(self) -> np.ndarray:
        """(3,) unit vector from the camera toward its target."""
        d = self.target - self.position
        return d / np.linalg.norm(d)


@dataclass(frozen=True)
class Material:
    kd: float = 0.8
    ks: float = 0.0
    shininess: float = 32.0
    name: str = "default"


@dataclass(frozen=True, eq=False)
class Scene:
    """Everything the guard and the renderer need to know about how an asset will be seen.

    Attributes
    ----------
    lights : tuple of DirectionalLight | PointLight
    cameras : tuple of Camera
    any_view : bool
        The asset must be safe from every view direction (view-independent rules).
    default_material : Material
    materials : dict[str, Material]
        Keyed by mesh name or glTF material name (a mesh name wins over a material name).
    ambient : float
        Ambient intensity (times kd).
    diffuse_budget : float
        Allowed relative diffuse error of skipping (the bake threshold when a scene is given).
    specular_budget : float
        Allowed relative specular error where a highlight is possible.
    specular_abs_level : float
        Absolute level (intensity, 1 = white) below which a specular term does not matter;
        default half of one 8-bit level, 0.5 / 255.
    gltf_materials : {"derive", "default"}
        For a glTF face whose mesh name and material name are not in ``materials``: derive
        kd, ks, n from its metallic-roughness material (``"derive"``, :func:`material_from_pbr`)
        or use ``default_material``.
    source : str or None
        The file the scene was read from (for messages).
    """

    lights: tuple = ()
    cameras: tuple = ()
    any_view: bool = False
    default_material: Material = Material()
    materials: dict = field(default_factory=dict)
    ambient: float = 0.1
    diffuse_budget: float = 0.005
    specular_budget: float = 0.005
    specular_abs_level: float = 0.5 / 255
    gltf_materials: str = "derive"
    source: str | None = None

    def __post_init__(self):
        object.__setattr__(self, "lights", tuple(self.lights))
        object.__setattr__(self, "cameras", tuple(self.cameras))

    # --- what the scene calls for -------------------------------------------------------
    @property
    def view_independent(self) -> bool:
        """True when the view-independent specular rule applies (``any_view``, no camera or no light)."""
        return bool(self.any_view) or not self.cameras or not self.lights

    @property
    def directional_lights(self) -> tuple:
        return tuple(li for li in self.lights if isinstance(li, DirectionalLight))

    @property
    def point_lights(self) -> tuple:
        return tuple(li for li in self.lights if isinstance(li, PointLight))

    @property
    def source_hash(self) -> str:
        """Short content hash (sha256 of the canonical JSON of :meth:`to_dict`), for records."""
        import hashlib
        import json
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    # --- parsing ------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, d, source=None) -> "Scene":
        """Build a validated Scene from the parsed contents of a scene file.

        Parameters
        ----------
        d : dict
            As read from TOML or JSON (format in ``docs/scene.md``).
        source : str or os.PathLike, optional
            File name used in error messages.

        Raises
        ------
        BadParameterError
            ``"SOURCE: FIELD: reason"`` for the first bad field (unknown key, wrong type,
            value out of range, zero-length direction, camera at its target, ...).
        """
        return _parse_scene(d, None if source is None else str(source))

    def to_dict(self) -> dict:
        """The scene as a plain dict in the file format (round-trips through :meth:`from_dict`)."""
        def mat(m):
            return {"kd": float(m.kd), "ks": float(m.ks), "shininess": float(m.shininess)}
        lights = []
        for li in self.lights:
            if isinstance(li, DirectionalLight):
                lights.append({"type": "directional", "direction": [float(x) for x in li.direction],
                               "intensity": float(li.intensity)})
            else:
                lights.append({"type": "point", "position": [float(x) for x in li.position],
                               "intensity": float(li.intensity)})
        cams = []
        for c in self.cameras:
            cd = {"position": [float(x) for x in c.position], "target": [float(x) for x in c.target],
                  "up": [float(x) for x in c.up], "projection": c.projection,
                  "fov_deg": float(c.fov_deg)}
            if c.ortho_height is not None:
                cd["ortho_height"] = float(c.ortho_height)
            cams.append(cd)
        return {"version": SCENE_VERSION, "lights": lights, "cameras": cams,
                "any_view": bool(self.any_view), "ambient": float(self.ambient),
                "default_material": mat(self.default_material),
                "materials": {k: mat(m) for k, m in self.materials.items()},
                "gltf_materials": self.gltf_materials,
                "budgets": {"diffuse": float(self.diffuse_budget),
                            "specular": float(self.specular_budget),
                            "absolute_level": float(self.specular_abs_level)}}


#: Built-in scene used when none is given: one directional light from the upper left front,
#: one perspective camera framing the mesh (the renderer fits the camera to the bounds),
#: a purely diffuse default material.
DEFAULT_SCENE = Scene(
    lights=(DirectionalLight(direction=-np.array([0.4, 0.6, 0.7]) / np.linalg.norm([0.4, 0.6, 0.7])),),
    cameras=(), any_view=True)


# ------------------------------------------------------------------------------------------
# Parsing and validation
# ------------------------------------------------------------------------------------------

_TOP_KEYS = ("version", "lights", "cameras", "any_view", "ambient", "default_material",
             "materials", "gltf_materials", "budgets")
_LIGHT_KEYS = {"directional": ("type", "name", "direction", "intensity"),
               "point": ("type", "name", "position", "intensity")}
_CAMERA_KEYS = ("name", "position", "target", "up", "projection", "fov_deg", "ortho_height")
_MATERIAL_KEYS = ("kd", "ks", "shininess")
_BUDGET_KEYS = ("diffuse", "specular", "absolute_level")


class _Fields:
    """Field readers that raise BadParameterError("SOURCE: FIELD: reason")."""

    def __init__(self, source):
        self.source = source

    def fail(self, where, reason):
        raise BadParameterError(f"{where}: {reason}" if where else reason, self.source)

    def table(self, value, where):
        if not isinstance(value, dict):
            self.fail(where, f"must be a table/object, got {_tname(value)}")
        return value

    def keys(self, d, allowed, where):
        for k in d:
            if not isinstance(k, str) or k not in allowed:
                loc = f"{where}.{k}" if where else str(k)
                self.fail(loc, f"unknown key (allowed: {', '.join(allowed)})")

    def number(self, d, key, where, default, *, lo=None, hi=None, lo_open=False, hi_open=False):
        loc = f"{where}.{key}" if where else key
        if key not in d:
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(loc, f"must be a number, got {_tname(v)}")
        v = float(v)
        if not math.isfinite(v):
            self.fail(loc, f"must be finite, got {v}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            self.fail(loc, f"must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        if hi is not None and (v >= hi if hi_open else v > hi):
            self.fail(loc, f"must be {'<' if hi_open else '<='} {hi:g}, got {v:g}")
        return v

    def boolean(self, d, key, where, default):
        loc = f"{where}.{key}" if where else key
        if key not in d:
            return default
        if not isinstance(d[key], bool):
            self.fail(loc, f"must be true or false, got {_tname(d[key])}")
        return d[key]

    def string(self, d, key, where, default, choices=None):
        loc = f"{where}.{key}" if where else key
        if key not in d:
            return default
        v = d[key]
        if not isinstance(v, str):
            self.fail(loc, f"must be a string, got {_tname(v)}")
        if choices is not None and v not in choices:
            self.fail(loc, f"must be one of {', '.join(repr(c) for c in choices)}, got {v!r}")
        return v

    def vector(self, d, key, where, default=None, *, nonzero=False):
        loc = f"{where}.{key}" if where else key
        if key not in d:
            if default is None:
                self.fail(loc, "is required")
            return np.asarray(default, dtype=np.float64)
        v = d[key]
        if (not isinstance(v, (list, tuple)) or len(v) != 3
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
            self.fail(loc, f"must be a list of 3 numbers, got {_short(v)}")
        a = np.array([float(x) for x in v])
        if not np.isfinite(a).all():
            self.fail(loc, f"must be finite, got {_short(v)}")
        if nonzero and not np.linalg.norm(a) > 0:
            self.fail(loc, "must not have zero length")
        return a


def _tname(v):
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", tuple: "a list", dict: "a table"}.get(type(v), type(v).__name__)


def _short(v):
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _parse_material(fx, d, where, name):
    d = fx.table(d, where)
    fx.keys(d, _MATERIAL_KEYS, where)
    return Material(kd=fx.number(d, "kd", where, 0.8, lo=0),
                    ks=fx.number(d, "ks", where, 0.0, lo=0),
                    shininess=fx.number(d, "shininess", where, 32.0, lo=0),
                    name=name)


def _parse_light(fx, d, where):
    d = fx.table(d, where)
    if "type" not in d:
        fx.fail(f"{where}.type", "is required ('directional' or 'point')")
    kind = fx.string(d, "type", where, None, choices=("directional", "point"))
    fx.keys(d, _LIGHT_KEYS[kind], where)
    fx.string(d, "name", where, "")
    intensity = fx.number(d, "intensity", where, 1.0, lo=0)
    if kind == "directional":
        return DirectionalLight(direction=fx.vector(d, "direction", where, nonzero=True),
                                intensity=intensity)
    return PointLight(position=fx.vector(d, "position", where), intensity=intensity)


def _parse_camera(fx, d, where):
    d = fx.table(d, where)
    fx.keys(d, _CAMERA_KEYS, where)
    fx.string(d, "name", where, "")
    pos = fx.vector(d, "position", where)
    tgt = fx.vector(d, "target", where)
    up = fx.vector(d, "up", where, [0.0, 1.0, 0.0], nonzero=True)
    view = tgt - pos
    vlen = float(np.linalg.norm(view))
    if not vlen > 0:
        fx.fail(f"{where}.target", "equals the camera position (no view direction)")

    def parallel(u):
        return not np.linalg.norm(np.cross(view / vlen, u / np.linalg.norm(u))) > 1e-9

    if parallel(up):
        if "up" in d:
            fx.fail(f"{where}.up", "is parallel to the view direction (target - position)")
        up = np.array([0.0, 0.0, 1.0])       # looking straight up or down: default up is +z
    projection = fx.string(d, "projection", where, "perspective",
                           choices=("perspective", "orthographic"))
    fov = fx.number(d, "fov_deg", where, 40.0, lo=0, hi=180, lo_open=True, hi_open=True)
    oh = fx.number(d, "ortho_height", where, None, lo=0, lo_open=True)
    return Camera(position=pos, target=tgt, up=up, projection=projection, fov_deg=fov,
                  ortho_height=oh)


def _list(fx, d, key):
    if key not in d:
        return []
    v = d[key]
    if not isinstance(v, list):
        fx.fail(key, f"must be a list (TOML: [[{key}]] tables), got {_tname(v)}")
    return v


def _parse_scene(d, source):
    fx = _Fields(source)
    fx.table(d, "")
    fx.keys(d, _TOP_KEYS, "")
    if "version" in d:
        fx.string(d, "version", "", SCENE_VERSION, choices=(SCENE_VERSION,))
    lights = tuple(_parse_light(fx, li, f"lights[{i}]") for i, li in enumerate(_list(fx, d, "lights")))
    cameras = tuple(_parse_camera(fx, c, f"cameras[{i}]") for i, c in enumerate(_list(fx, d, "cameras")))
    any_view = fx.boolean(d, "any_view", "", False)
    ambient = fx.number(d, "ambient", "", 0.1, lo=0)
    default = (_parse_material(fx, d["default_material"], "default_material", "default")
               if "default_material" in d else Material())
    materials = {}
    if "materials" in d:
        mats = fx.table(d["materials"], "materials")
        for name, m in mats.items():
            materials[str(name)] = _parse_material(fx, m, f"materials.{name}", str(name))
    gltf = fx.string(d, "gltf_materials", "", "derive", choices=("derive", "default"))
    budgets = fx.table(d.get("budgets", {}), "budgets")
    fx.keys(budgets, _BUDGET_KEYS, "budgets")
    diffuse = fx.number(budgets, "diffuse", "budgets", 0.005, lo=0, hi=1)
    specular = fx.number(budgets, "specular", "budgets", 0.005, lo=0, hi=1)
    level = fx.number(budgets, "absolute_level", "budgets", 0.5 / 255, lo=0, hi=1)
    return Scene(lights=lights, cameras=cameras, any_view=any_view, default_material=default,
                 materials=materials, ambient=ambient, diffuse_budget=diffuse,
                 specular_budget=specular, specular_abs_level=level, gltf_materials=gltf,
                 source=source)


def load_scene(path) -> Scene:
    """Read and validate a scene file (``.toml`` or ``.json``).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    Scene

    Raises
    ------
    BadFileError
        The file is missing, unreadable, or not valid TOML / JSON.
    UnsupportedFormatError
        The extension is neither ``.toml`` nor ``.json``.
    BadParameterError
        A field is invalid; the message is ``"PATH: FIELD: reason"``.
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in (".toml", ".json"):
        raise UnsupportedFormatError(
            f"scene files must end in .toml or .json, got {ext or 'no extension'!r}", p)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise BadFileError(f"cannot read scene file: {exc.strerror or exc}", p) from exc
    try:
        text = data.decode("utf-8")
        if ext == ".toml":
            import tomllib
            d = tomllib.loads(text)
        else:
            import json
            d = json.loads(text)
    except UnicodeDecodeError as exc:
        raise BadFileError(f"scene file is not UTF-8 text: {exc.reason}", p) from exc
    except ValueError as exc:  # tomllib.TOMLDecodeError and json.JSONDecodeError
        raise BadFileError(f"invalid {ext[1:].upper()}: {exc}", p) from exc
    return Scene.from_dict(d, source=str(p))


def as_scene(scene) -> "Scene | None":
    """A Scene from what the API accepts: a Scene, a scene file path, or a dict.

    Parameters
    ----------
    scene : Scene, str, os.PathLike, dict or None
        A path is read with :func:`load_scene`, a dict with :meth:`Scene.from_dict`; None
        stays None (no scene).

    Raises
    ------
    BadParameterError
        Anything else, or an invalid scene (the field is named).
    BadFileError
        A scene file that cannot be read.
    """
    import os
    if scene is None or isinstance(scene, Scene):
        return scene
    if isinstance(scene, (str, os.PathLike)):
        return load_scene(scene)
    if isinstance(scene, dict):
        return Scene.from_dict(scene)
    from .errors import describe_value
    raise BadParameterError(f"scene must be a Scene, a scene file path or a dict, got "
                            f"{describe_value(scene, typed=True)}")


# ------------------------------------------------------------------------------------------
# Materials per face
# ------------------------------------------------------------------------------------------

def material_from_pbr(metallic: float = 1.0, roughness: float = 1.0, base_color=(1, 1, 1, 1),
                      name: str = "") -> Material:
    """Blinn-Phong material equivalent to a glTF metallic-roughness material.

    Notes
    -----
    ``alpha = max(roughness, 0.045)^2`` (Burley / Karis perceptual roughness; Filament's clamp);
    ``n = 2 / alpha^2 - 2`` (Walter et al. 2007, Karis 2013: the Blinn-Phong exponent whose
    distribution matches Beckmann / GGX of roughness alpha); ``F0 = mix(0.04, baseColor,
    metallic)`` (glTF 2.0 spec, Appendix B); ``ks = max_rgb(F0) * (n + 8) / 8`` (peak of the
    normalized Blinn-Phong lobe ``(n + 8) / (8 pi)`` in units where Lambert is ``kd``,
    Real-Time Rendering 3rd ed. 7.6); ``kd = max_rgb(baseColor) * (1 - metallic)``.
    See docs/scene.md.
    """
    bc = np.asarray(base_color, dtype=np.float64).reshape(-1)[:3]
    m = float(np.clip(metallic, 0.0, 1.0))
    r = float(np.clip(roughness, PBR_MIN_ROUGHNESS, 1.0))
    alpha = r * r
    n = max(2.0 / (alpha * alpha) - 2.0, 0.0)
    f0 = 0.04 * (1 - m) + bc * m
    ks = float(np.max(f0)) * (n + 8.0) / 8.0
    kd = float(np.max(bc)) * (1 - m)
    return Material(kd=kd, ks=ks, shininess=n, name=name)


@dataclass(frozen=True, eq=False)
class FaceMaterials:
    """Blinn-Phong parameters per face.

    Attributes
    ----------
    kd, ks, shininess : (F,) float64
    source : (F,) int8
        0 = default material, 1 = by mesh name, 2 = by glTF material name, 3 = derived from
        the glTF metallic-roughness material.
    """

    kd: np.ndarray
    ks: np.ndarray
    shininess: np.ndarray
    source: np.ndarray

    @property
    def has_specular(self) -> bool:
        return bool(np.any(self.ks > 0))


def _mesh_name(mesh):
    p = getattr(mesh, "path", None)
    return Path(p).stem if p else None


def _named_material(mesh, mats: dict):
    """The scene material named like a non-glTF mesh (its file stem), or None."""
    name = _mesh_name(mesh)
    return mats.get(name) if name is not None else None


def gltf_material(info: dict | None, mesh_name: str = "", scene: Scene | None = None
                  ) -> tuple[Material, int]:
    """The material :func:`face_materials` gives the faces of one glTF primitive.

    Parameters
    ----------
    info : dict or None
        The primitive's material as in ``FaceSource.materials`` (``name``, ``metallic``,
        ``roughness``, ``base_color``); None when the primitive has no material.
    mesh_name : str
        Name of the primitive's glTF mesh ("" when unnamed).
    scene : Scene or None

    Returns
    -------
    (Material, int)
        The material and its source code (0 default, 1 by mesh name, 2 by glTF material
        name, 3 derived from metallic-roughness), as in :class:`FaceMaterials`.
    """
    mats = {} if scene is None else scene.materials
    if mesh_name and mesh_name in mats:
        return mats[mesh_name], 1
    derive = scene is None or scene.gltf_materials == "derive"
    if info is None:
        if derive:
            return material_from_pbr(), 3                # the glTF default material
    else:
        name = str(info.get("name") or "")
        if name in mats:
            return mats[name], 2
        if derive:
            return material_from_pbr(info.get("metallic", 1.0), info.get("roughness", 1.0),
                                     info.get("base_color", (1, 1, 1, 1)), name), 3
    return (Material() if scene is None else scene.default_material), 0


def uniform_material(mesh, scene: Scene | None = None) -> Material | None:
    """The material of every face of ``mesh`` when it is one for all of them (any format but
    glTF: the scene material named like the mesh, else the default; :func:`face_materials`'
    rule), else None (glTF: per primitive). Lets a caller decide without (F,) arrays."""
    if getattr(mesh, "face_source", None) is not None:
        return None
    named = _named_material(mesh, {} if scene is None else scene.materials)
    if named is not None:
        return named
    return Material() if scene is None else scene.default_material


def face_materials(mesh, scene: Scene | None = None) -> FaceMaterials:
    """The material of every face: by mesh name, by glTF material name, derived, or default.

    Parameters
    ----------
    mesh : Mesh
        For glTF inputs ``mesh.face_source`` gives each face's mesh and material; for other
        formats the mesh name is the file stem.
    scene : Scene or None
        None: glTF faces get :func:`material_from_pbr` of their material, every other face the
        purely diffuse ``Material()`` (ks = 0).

    Returns
    -------
    FaceMaterials
    """
    n_faces = int(mesh.faces.shape[0])
    mats = {} if scene is None else scene.materials
    default = Material() if scene is None else scene.default_material
    kd = np.full(n_faces, float(default.kd))
    ks = np.full(n_faces, float(default.ks))
    sh = np.full(n_faces, float(default.shininess))
    src = np.zeros(n_faces, dtype=np.int8)

    def assign(mask, m, code):
        kd[mask] = m.kd
        ks[mask] = m.ks
        sh[mask] = m.shininess
        src[mask] = code

    fs = getattr(mesh, "face_source", None)
    if fs is not None and n_faces:
        # one row per glTF material (row 0: no material), then a table lookup per face
        n_mat = len(fs.materials)
        table = np.empty((n_mat + 1, 4))
        for i, info in enumerate((None,) + tuple(fs.materials)):   # materials, not faces
            m, code = gltf_material(info, "", scene)
            table[i] = (m.kd, m.ks, m.shininess, code)
        fm = np.asarray(fs.face_material, dtype=np.int64)
        row = np.where((fm >= 0) & (fm < n_mat), fm + 1, 0)
        per_face = table[row]
        kd, ks, sh = per_face[:, 0].copy(), per_face[:, 1].copy(), per_face[:, 2].copy()
        src = per_face[:, 3].astype(np.int8)
        named = [i for i, name in enumerate(fs.mesh_names) if name and name in mats]
        if named:
            fmesh = np.asarray(fs.face_mesh)
            for i in named:
                sel = fmesh == i
                if sel.any():
                    assign(sel, mats[fs.mesh_names[i]], 1)
    else:
        named = _named_material(mesh, mats)
        if named is not None:
            assign(slice(None), named, 1)
    return FaceMaterials(kd=kd, ks=ks, shininess=sh, source=src)
