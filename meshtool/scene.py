"""Scene description: lights, viewers, materials and the error budgets (the specular guard).

Conventions (shared by the guard and the renderer):
- ``DirectionalLight.direction`` is the direction the light travels (as in glTF
  KHR_lights_punctual); the unit vector from a surface point toward the light is
  ``L = -direction``.
- Blinn-Phong: ``I = ambient * kd + sum_lights intensity * (kd * max(N.L, 0) + ks * max(N.H, 0)^n)``
  with ``H = normalize(L + V)``, ``V`` the unit vector from the surface point to the viewer.
- ``any_view=True`` (or no cameras) means the asset must be safe from every direction.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["DirectionalLight", "PointLight", "Camera", "Material", "Scene", "DEFAULT_SCENE"]


def _vec(x):
    a = np.asarray(x, dtype=np.float64).reshape(3)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class DirectionalLight:
    direction: np.ndarray          # (3,) unit, direction of travel
    intensity: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "direction", _vec(self.direction))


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


#: Built-in scene used when none is given: one directional light from the upper left front,
#: one perspective camera framing the mesh (the renderer fits the camera to the bounds),
#: a purely diffuse default material.
DEFAULT_SCENE = Scene(
    lights=(DirectionalLight(direction=-np.array([0.4, 0.6, 0.7]) / np.linalg.norm([0.4, 0.6, 0.7])),),
    cameras=(), any_view=True)
