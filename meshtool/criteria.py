"""The per-face criteria record: :func:`face_criteria` (public API)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import BadParameterError
from .kernels import criteria as _ref

__all__ = ["FaceCriteria", "face_criteria", "CRITERIA"]

#: Criterion names accepted by ``bake(criterion=...)`` and the CLI, mapped to record fields.
CRITERIA = {"eta": "eta", "eta-quadratic": "eta_quadratic", "eta-linear": "eta_linear",
            "bound": "bound"}


@dataclass(frozen=True, eq=False)
class FaceCriteria:
    """Per-face criteria, each an (F,) array in the dtype of the corner normals.

    Attributes
    ----------
    eta : paper eq. (1), cancellation-free.
    eta_naive : eq. (1) as printed (cancels in float32 at small angles).
    eta_linear, eta_quadratic : the paper's Chebyshev forms, evaluated in e = 1 - d.
    bound : exact worst relative diffuse error of skipping normalization.
    specular : 1 - (1 - bound)^n, only when a shininess was given (else None).
    """

    eta: np.ndarray
    eta_naive: np.ndarray
    eta_linear: np.ndarray
    eta_quadratic: np.ndarray
    bound: np.ndarray
    specular: np.ndarray | None = None

    def get(self, criterion: str) -> np.ndarray:
        """The array of a criterion by its CLI name (``eta``, ``eta-quadratic``, ...)."""
        return getattr(self, CRITERIA.get(criterion, criterion))


def face_criteria(corner_normals, *, shininess=None) -> FaceCriteria:
    """All per-face criteria of the paper for corner normals (F, 3, 3).

    Parameters
    ----------
    corner_normals : (F, 3, 3) float32 or float64
    shininess : float or (F,) float array, optional
        Blinn-Phong exponent n >= 0; when given, ``specular`` is filled.

    Returns
    -------
    FaceCriteria
        Fields are (F,) arrays of the input dtype (other dtypes are computed in float64);
        undefined faces (a corner normal that is NaN, infinite, zero or of a length outside
        [2**-60, 2**60]) hold +inf, so they always normalize.

    Raises
    ------
    BadParameterError
        Corner normals not of shape (F, 3, 3), or a negative / non-finite shininess.

    Examples
    --------
    >>> import numpy as np
    >>> n = np.array([[[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0]]])
    >>> float(face_criteria(n).eta[0])
    0.0
    """
    cn = _ref._as_corners(corner_normals)
    if shininess is not None:
        try:
            n = np.asarray(shininess, dtype=np.float64)
        except (TypeError, ValueError):
            n = np.array(np.nan)
        if not (np.all(np.isfinite(n)) and np.all(n >= 0)) or n.ndim > 1 or (
                n.ndim == 1 and len(n) != len(cn)):
            raise BadParameterError(
                f"shininess must be a finite number >= 0 (or one per face), got {shininess!r}")
    try:
        from .kernels import criteria_fast as _fast
    except ImportError:  # pragma: no cover - compiled path not available
        _fast = None
    if _fast is not None and hasattr(_fast, "face_all"):
        eta, naive, lin, quad, bound = _fast.face_all(cn)
    else:  # pragma: no cover - numpy reference
        eta, naive = _ref.face_eta(cn), _ref.face_eta_naive(cn)
        lin, quad = _ref.face_eta_linear(cn), _ref.face_eta_quadratic(cn)
        bound = _ref.face_bound(cn)
    spec = None if shininess is None else _ref.face_specular(bound, shininess)
    return FaceCriteria(eta=eta, eta_naive=naive, eta_linear=lin, eta_quadratic=quad,
                        bound=bound, specular=spec)
