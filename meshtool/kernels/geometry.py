"""Small geometric kernels on (V, 3) vertices and (F, 3) faces."""

from __future__ import annotations

import numpy as np


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangle areas.

    Parameters
    ----------
    vertices : (V, 3) float array
    faces : (F, 3) int array

    Returns
    -------
    (F,) float64
        Areas; computed relative to the first corner (no cancellation from a far-away origin)
        and with a scale factor so that tiny or huge coordinates neither underflow nor overflow.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if len(f) == 0:
        return np.zeros(0)
    a = v[f[:, 0]]
    e1 = v[f[:, 1]] - a
    e2 = v[f[:, 2]] - a
    with np.errstate(all="ignore"):
        s = np.maximum(np.abs(e1).max(axis=1), np.abs(e2).max(axis=1))
        s = np.where(s > 0, s, 1.0)
        c = np.cross(e1 / s[:, None], e2 / s[:, None])
        area = 0.5 * np.linalg.norm(c, axis=1) * s * s
    return np.where(np.isfinite(area), area, 0.0)


def face_degenerate(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Faces that are degenerate: a repeated vertex index, zero area, or non-finite positions.

    Returns
    -------
    (F,) bool
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if len(f) == 0:
        return np.zeros(0, dtype=bool)
    rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    finite = np.isfinite(v[f]).all(axis=(1, 2))
    return rep | ~finite | (face_areas(v, f) <= 0.0)
