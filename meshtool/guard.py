"""Deciding the flag per face: the diffuse criterion, then (with a scene) the specular guard.

This module is the one place where ``normalize`` is decided. The bake pipeline calls
:func:`decide_normalize`; the specular guard (scene, highlight test) extends it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .criteria import FaceCriteria

__all__ = ["Decision", "decide_normalize", "skip_allowed"]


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
        ``{"diffuse": 0.01}``; a report shows what a scene costs.
    """

    normalize: np.ndarray
    highlight: np.ndarray | None = None
    effects: dict = field(default_factory=dict)


def skip_allowed(value: np.ndarray, threshold: float) -> np.ndarray:
    """Faces whose criterion value permits skipping: ``value <= threshold``.

    The rule at the boundary: a value exactly equal to the threshold may skip (``<=``, in the
    dtype of ``value``, the threshold rounded to that dtype once). NaN and +inf never skip.
    """
    v = np.asarray(value)
    t = v.dtype.type(threshold) if v.dtype.kind == "f" else threshold
    with np.errstate(invalid="ignore"):
        return np.isfinite(v) & (v <= t)


def decide_normalize(criteria: FaceCriteria, *, criterion: str = "eta", threshold: float = 0.005,
                     face_degenerate: np.ndarray | None = None, **_unused) -> Decision:
    """Diffuse-only decision: normalize unless the criterion value is at most the threshold.

    Degenerate faces and undefined criteria always get normalize = True.
    """
    import time
    t0 = time.perf_counter()
    ok = skip_allowed(criteria.get(criterion), threshold)
    if face_degenerate is not None:
        ok &= ~np.asarray(face_degenerate, dtype=bool)
    return Decision(normalize=~ok, highlight=None,
                    effects={"diffuse": time.perf_counter() - t0})
