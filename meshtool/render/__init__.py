"""The shading simulator: rasterize once, shade the same pixels with each method, compare.

Public API::

    rr = render_views(mesh, normalize=None, scene=None, size=(W, H), methods=("exact", "adaptive"))
    rr.images["exact"], rr.images["adaptive"], rr.images["error"], rr.images["flags"]
    rr.metrics["adaptive"]["max_rel_error"], rr.bound_check.ok

    img = render_image(mesh, method="exact", size=(W, H))  # (H, W, 3) uint8

``meshtool.render`` is this package; ``meshtool.render_image`` is the function. Calling the
package itself, ``meshtool.render(mesh)`` (the earlier name of the function), still works,
with a DeprecationWarning.

The compiled kernels (numba, cached) live in :mod:`.raster` and :mod:`.shade`; the
normalization formulas are those of :mod:`meshtool.kernels.shading`.
"""

from __future__ import annotations

import sys
import types
import warnings

import numpy as np

from .core import RenderResult, ShadingParams, face_flags, rasterize_mesh, render_views

__all__ = ["render_views", "render_image", "render", "RenderResult", "ShadingParams",
           "face_flags", "rasterize_mesh"]


def render_image(mesh, *, method: str = "exact", scene=None, size=(512, 512), normalize=None,
                 camera=None, dtype=np.float32) -> np.ndarray:
    """Render ``mesh`` with one shading method; returns an (H, W, 3) uint8 image."""
    rr = render_views(mesh, normalize=normalize, scene=scene, size=size, methods=(method,),
                      camera=camera, dtype=dtype, check=False)
    return rr.images[method]


#: The function's earlier name, inside the package (``from meshtool.render import render``).
render = render_image


class _CallablePackage(types.ModuleType):
    """``meshtool.render``: the package, which can still be called as the function was."""

    def __call__(self, mesh, **kwargs):
        warnings.warn("meshtool.render(mesh) is the package meshtool.render; call "
                      "meshtool.render_image(mesh) instead", DeprecationWarning, stacklevel=2)
        return render_image(mesh, **kwargs)


sys.modules[__name__].__class__ = _CallablePackage
