"""Cameras: fitting a default view to a mesh, and projecting vertices to the screen."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BadParameterError
from ..scene import Camera

__all__ = ["fit_camera", "project", "Projected"]

#: Direction (from the target toward the eye) of the default camera: front, a little above
#: and to the right, so that the default light (from the upper left front) shades the mesh.
DEFAULT_VIEW_DIR = np.array([0.25, 0.35, 1.0]) / np.linalg.norm([0.25, 0.35, 1.0])


def _bounding_sphere(vertices):
    from .raster import readonly, sphere
    if len(vertices) == 0:
        return np.zeros(3), 1.0
    (v,) = readonly(np.asarray(vertices, dtype=np.float64))
    c, r = sphere(v)
    if not (np.isfinite(r) and np.isfinite(c).all()):
        raise BadParameterError("mesh has no finite vertex coordinates")
    return c, max(float(r), 1e-12)


def fit_camera(vertices, *, projection: str = "perspective", fov_deg: float = 40.0,
               size=(512, 512)) -> Camera:
    """A camera that frames the bounding sphere of ``vertices`` (V, 3) from the default side."""
    v = np.asarray(vertices, dtype=np.float64)
    c, r = _bounding_sphere(v)
    w, h = size
    fov = np.radians(fov_deg)
    # the narrower of the two fields of view must hold the sphere
    half = min(fov / 2, np.arctan(np.tan(fov / 2) * w / h))
    dist = 1.05 * r / np.sin(half)
    return Camera(position=c + DEFAULT_VIEW_DIR * dist, target=c, up=(0.0, 1.0, 0.0),
                  projection=projection, fov_deg=fov_deg,
                  ortho_height=None if projection == "perspective" else 2.1 * r)


@dataclass(frozen=True, eq=False)
class Projected:
    """Vertices in screen space.

    Attributes
    ----------
    screen : (V, 4) float64
        ``x, y`` in pixels (x right, y down, pixel (i, j) has its centre at (j + .5, i + .5)),
        ``z`` normalized depth in [-1, 1] (affine in screen space), ``1 / w`` (1 for an
        orthographic camera).
    visible : (V,) bool
        In front of the near plane (a face with a corner behind it is not drawn).
    eye : (3,) float64
        Camera position; ``forward`` (3,) unit view direction; ``orthographic`` bool.
    """

    screen: np.ndarray
    visible: np.ndarray
    eye: np.ndarray
    forward: np.ndarray
    orthographic: bool


def _basis(cam: Camera):
    f = cam.target - cam.position
    nf = np.linalg.norm(f)
    if not np.isfinite(nf) or nf == 0:
        raise BadParameterError("camera position and target coincide")
    f = f / nf
    s = np.cross(f, cam.up)
    ns = np.linalg.norm(s)
    if ns < 1e-12:
        raise BadParameterError("camera up vector is parallel to the view direction")
    s = s / ns
    u = np.cross(s, f)
    return f, s, u


def project(vertices, cam: Camera, size, *, bounds_radius: float | None = None) -> Projected:
    """Project (V, 3) vertices with ``cam`` onto a (W, H) image.

    Near and far planes enclose the mesh's bounding sphere (near at least 1e-4 of the
    distance to its centre); a face with a corner behind the near plane is not drawn
    (no clipping), a fragment beyond the far plane is dropped.
    """
    from .raster import project_into, readonly

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    w, h = size
    f, s, u = _basis(cam)
    c, r = _bounding_sphere(v)
    dc = float((c - cam.position) @ f)
    far = dc + 1.01 * r
    screen = np.empty((len(v), 4))
    visible = np.empty(len(v), dtype=bool)
    if cam.projection == "orthographic":
        oh = cam.ortho_height if cam.ortho_height else 2.1 * r
        near = dc - 1.01 * r
        z_b = 2 / max(far - near, 1e-300)
        project_into(*readonly(v, cam.position, s, u, f), True, 1 / (oh * w / h / 2), 1 / (oh / 2),
                     -1 - near * z_b, z_b, near, w, h, screen, visible)
        ortho = True
    elif cam.projection == "perspective":
        near = max(dc - 1.01 * r, 1e-4 * max(dc, r))
        t = np.tan(np.radians(cam.fov_deg) / 2)
        # standard depth: affine in 1/z, maps near -> -1, far -> 1
        z_a = (far + near) / (far - near)
        z_b = -2 * far * near / (far - near)
        project_into(*readonly(v, cam.position, s, u, f), False, 1 / (t * w / h), 1 / t, z_a, z_b,
                     near, w, h, screen, visible)
        ortho = False
    else:
        raise BadParameterError(f"unknown camera projection {cam.projection!r}")
    return Projected(screen=screen, visible=visible,
                     eye=np.asarray(cam.position, dtype=np.float64), forward=f,
                     orthographic=ortho)
