"""Per-mesh sums the bake statistics need, without per-face temporaries (numba)."""

from __future__ import annotations

import numpy as np

try:
    import numba as _nb
except ImportError:  # pragma: no cover
    _nb = None

__all__ = ["area_sums"]


def _area_sums_py(vertices, faces, skip):
    a = vertices[faces[:, 0]]
    e1 = vertices[faces[:, 1]] - a
    e2 = vertices[faces[:, 2]] - a
    c = np.cross(e1, e2)
    area = 0.5 * np.sqrt(np.einsum("ij,ij->i", c, c))
    area = np.where(np.isfinite(area), area, 0.0)
    return float(area.sum()), float(area[skip].sum())


if _nb is not None:
    @_nb.njit(cache=True, nogil=True)
    def _area_sums_nb(vertices, faces, skip):  # pragma: no cover - compiled
        total = 0.0
        skipped = 0.0
        for i in range(faces.shape[0]):
            a, b, c = faces[i, 0], faces[i, 1], faces[i, 2]
            e1x = vertices[b, 0] - vertices[a, 0]
            e1y = vertices[b, 1] - vertices[a, 1]
            e1z = vertices[b, 2] - vertices[a, 2]
            e2x = vertices[c, 0] - vertices[a, 0]
            e2y = vertices[c, 1] - vertices[a, 1]
            e2z = vertices[c, 2] - vertices[a, 2]
            cx = e1y * e2z - e1z * e2y
            cy = e1z * e2x - e1x * e2z
            cz = e1x * e2y - e1y * e2x
            area = 0.5 * np.sqrt(cx * cx + cy * cy + cz * cz)
            if not np.isfinite(area):
                area = 0.0
            total += area
            if skip[i]:
                skipped += area
        return total, skipped


def area_sums(vertices, faces, skip) -> tuple[float, float]:
    """Total surface area and the area of the faces in ``skip``.

    Parameters
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    skip : (F,) bool

    Returns
    -------
    total, skipped : float
        Sums of the triangle areas ``|e1 x e2| / 2``; a non-finite area counts as 0. Callers
        that need robustness to coordinates beyond ~1e150 use
        :func:`meshtool.kernels.geometry.face_areas` (scale-robust) instead.
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    s = np.ascontiguousarray(skip, dtype=np.bool_)
    if _nb is None or len(f) == 0:
        return _area_sums_py(v, f, s)
    t, k = _area_sums_nb(v, f, s)
    return float(t), float(k)
