"""The shading simulator: rasterize once, shade the same pixels with each method, compare.

Public API::

    rr = render_views(mesh, normalize=None, scene=None, size=(W, H), methods=("exact", "adaptive"))
    rr.images["exact"], rr.images["adaptive"], rr.images["error"], rr.images["flags"]
    rr.metrics["adaptive"]["max_rel_error"], rr.bound_check.ok

    img = render(mesh, method="exact", size=(W, H))        # (H, W, 3) uint8

The compiled kernels (numba, cached) live in :mod:`.raster` and :mod:`.shade`; the
normalization formulas are those of :mod:`meshtool.kernels.shading`.
"""

from __future__ import annotations

import numpy as np

from .core import RenderResult, ShadingParams, face_flags, rasterize_mesh, render_views

__all__ = ["render_views", "render", "RenderResult", "ShadingParams", "face_flags",
           "rasterize_mesh"]


def render(mesh, *, method: str = "exact", scene=None, size=(512, 512), normalize=None,
           camera=None, dtype=np.float32) -> np.ndarray:
    """Render ``mesh`` with one shading method; returns an (H, W, 3) uint8 image."""
    rr = render_views(mesh, normalize=normalize, scene=scene, size=size, methods=(method,),
                      camera=camera, dtype=dtype, check=False)
    return rr.images[method]
