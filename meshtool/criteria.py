"""The per-face criteria record: :func:`face_criteria` (public API)."""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import numpy as np

from .asset import index_range
from .errors import BadParameterError
from .kernels import criteria as _ref

__all__ = ["FaceCriteria", "face_criteria", "CRITERIA", "FIELDS"]

#: Criterion names accepted by ``bake(criterion=...)`` and the CLI, mapped to record fields.
CRITERIA = {"eta": "eta", "eta-quadratic": "eta_quadratic", "eta-linear": "eta_linear",
            "bound": "bound"}

#: The fields :func:`face_criteria` can compute (its default: the first five).
FIELDS = ("eta", "eta_naive", "eta_linear", "eta_quadratic", "bound", "excess")


@dataclass(frozen=True, eq=False)
class FaceCriteria:
    """Per-face criteria, each an (F,) array in the compute dtype, or None when not asked for.

    Attributes
    ----------
    eta : paper eq. (1), cancellation-free.
    eta_naive : eq. (1) as printed (cancels in float32 at small angles).
    eta_linear, eta_quadratic : the paper's Chebyshev forms, evaluated in e = 1 - d.
    bound : exact worst relative diffuse error of skipping normalization.
    specular : 1 - (1 - bound)^n, only when a shininess was given (else None).
    excess : max_i |N_i| - 1, how far an interpolated normal can exceed unit length.
    method_error : read-only mapping, method name -> (F,) worst relative length error of that
        normalization method over the face (:mod:`meshtool.kernels.tiers`), for the methods
        asked for (else None).
    """

    eta: np.ndarray | None = None
    eta_naive: np.ndarray | None = None
    eta_linear: np.ndarray | None = None
    eta_quadratic: np.ndarray | None = None
    bound: np.ndarray | None = None
    specular: np.ndarray | None = None
    excess: np.ndarray | None = None
    method_error: Mapping[str, np.ndarray] | None = None

    def get(self, criterion: str) -> np.ndarray:
        """The array of a criterion by its CLI name (``eta``, ``eta-quadratic``, ...)."""
        return getattr(self, CRITERIA.get(criterion, criterion))


def _fields(criteria, shininess) -> tuple:
    if criteria is None:
        want = list(FIELDS[:5])
    else:
        names = [criteria] if isinstance(criteria, str) else list(criteria)
        want = [CRITERIA.get(c, c) for c in names]
        bad = [c for c in want if c not in FIELDS]
        if bad:
            raise BadParameterError(
                f"unknown criteria {bad} (choose from {', '.join(FIELDS)})")
    if shininess is not None and "bound" not in want:
        want.append("bound")                       # the specular error is a function of it
    return tuple(dict.fromkeys(want))


def _check_shininess(shininess, n_faces):
    if shininess is None:
        return
    try:
        n = np.asarray(shininess, dtype=np.float64)
    except (TypeError, ValueError):
        n = np.array(np.nan)
    if not (np.all(np.isfinite(n)) and np.all(n >= 0)) or n.ndim > 1 or (
            n.ndim == 1 and len(n) != n_faces):
        raise BadParameterError(
            f"shininess must be a finite number >= 0 (or one per face), got {shininess!r}")


def _normals_input(corner_normals, vertex_normals, faces):
    """(corner normals or None, vertex normals or None, faces or None, F), validated."""
    if (corner_normals is None) == (vertex_normals is None):
        raise BadParameterError("give corner_normals, or vertex_normals with faces (not both)")
    if corner_normals is not None:
        if faces is not None:
            raise BadParameterError("faces go with vertex_normals, not with corner_normals")
        cn = _ref._as_corners(corner_normals)
        return cn, None, None, cn.shape[0]
    vn = np.asarray(vertex_normals)
    if vn.ndim != 2 or vn.shape[1] != 3:
        raise BadParameterError(f"vertex normals must have shape (V, 3), got {vn.shape}")
    if vn.dtype not in (np.float32, np.float64):
        vn = vn.astype(np.float64)
    if faces is None:
        raise BadParameterError("vertex_normals need faces")
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or (f.size and f.dtype.kind not in "iu"):
        raise BadParameterError(f"faces must be an (F, 3) integer array, got {f.dtype} {f.shape}")
    lo, hi = index_range(f) if f.size else (0, -1)
    if lo < 0 or hi >= len(vn):
        raise BadParameterError(f"face vertex indices must be in [0, {len(vn)}), got {lo}..{hi}")
    return None, vn, f.astype(np.int64, copy=False) if f.dtype.kind == "u" else f, len(f)


def _method_errors(methods, out) -> Mapping[str, np.ndarray]:
    """name -> (F,) worst length error, from the pass's outputs (none = the bound)."""
    errors = {}
    for name in methods:
        if name == "none":
            errors[name] = out["bound"]
        elif name == "exact":
            b = out["bound"]
            errors[name] = np.where(np.isfinite(b), 0, np.inf).astype(b.dtype)
        else:
            errors[name] = out["error_" + name]
    return MappingProxyType(errors)


def face_criteria(corner_normals=None, *, vertex_normals=None, faces=None, shininess=None,
                  criteria=None, methods=None, dtype=None) -> FaceCriteria:
    """Per-face criteria of the paper, every requested one from one compiled pass.

    Parameters
    ----------
    corner_normals : (F, 3, 3) float32 or float64, optional
        ``[face, corner, xyz]`` (libigl's ``per_corner_normals`` layout); or else
    vertex_normals : (V, 3) float32 or float64, optional
        Read through ``faces`` (no (F, 3, 3) array is built: what the bake does).
    faces : (F, 3) int array, with ``vertex_normals``; indices in [0, V)
    shininess : float or (F,) float array, optional
        Blinn-Phong exponent n >= 0; when given, ``specular`` is filled (and ``bound``).
    criteria : sequence of str, optional
        Which fields to compute, from :data:`FIELDS` (CLI names such as ``eta-quadratic``
        too); default the five of the paper, ``eta`` ... ``bound``. The others stay None.
    methods : sequence of str, optional
        Normalization methods (``none``, ``newton``, ``taylor``, ``exact``) whose worst length
        error over each face fills ``method_error`` (computed in the same pass; ``bound`` and
        ``excess`` come with them, the inputs of :func:`meshtool.kernels.tiers.face_tier`).
    dtype : float32 or float64, optional
        Compute and output dtype; default the normals' dtype (float64 for other dtypes).
        ``float64`` with float32 normals evaluates the float32 numbers exactly widened.

    Returns
    -------
    FaceCriteria
        Fields are (F,) arrays of ``dtype``; undefined faces (a corner normal that is NaN,
        infinite, zero or of a length outside [2**-60, 2**60]) hold +inf, so they always
        normalize.

    Raises
    ------
    BadParameterError
        Normals not of shape (F, 3, 3) (or (V, 3) with (F, 3) faces in range), an unknown
        criterion or method, a negative / non-finite shininess.

    Notes
    -----
    The normals are read once, by :func:`meshtool.kernels.criteria_fast.fused` (numba); the
    specular error is an elementwise function of the bound, evaluated after it. Without
    numba the numpy reference :mod:`meshtool.kernels.criteria` gives the same numbers.

    Examples
    --------
    >>> import numpy as np
    >>> n = np.array([[[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0]]])
    >>> float(face_criteria(n).eta[0])
    0.0
    >>> c = face_criteria(vertex_normals=n[0], faces=[[0, 1, 2]], criteria=["eta", "bound"])
    >>> float(c.bound[0]), c.eta_naive is None
    (0.0, True)
    """
    cn, vn, f, n_faces = _normals_input(corner_normals, vertex_normals, faces)
    _check_shininess(shininess, n_faces)
    want = _fields(criteria, shininess)
    meths = ()
    if methods is not None:
        from .kernels.tiers import METHODS
        meths = tuple(dict.fromkeys([methods] if isinstance(methods, str) else methods))
        bad = [m for m in meths if m not in METHODS]
        if bad:
            raise BadParameterError(
                f"unknown normalization methods {bad} (choose from {', '.join(METHODS)})")
        want = tuple(dict.fromkeys(want + ("bound", "excess") + tuple(
            "error_" + m for m in meths if m in ("newton", "taylor"))))
    in_dtype = (cn if cn is not None else vn).dtype
    dt = np.dtype(dtype) if dtype is not None else in_dtype
    if dt not in (np.float32, np.float64):
        raise BadParameterError(f"dtype must be float32 or float64, got {dt}")
    try:
        from .kernels import criteria_fast as _fast
    except ImportError:  # pragma: no cover - compiled path not available
        out = _ref.face_outputs(np.asarray(vn[f] if cn is None else cn, dtype=dt), want)
    else:
        out = _fast.fused(cn, vertex_normals=vn, faces=f, want=want, dtype=dt, check_faces=False)
    spec = None if shininess is None else _ref.face_specular(out["bound"], shininess)
    errors = _method_errors(meths, out) if methods is not None else None
    fields = {k: v for k, v in out.items() if not k.startswith("error_")}
    return FaceCriteria(specular=spec, method_error=errors, **fields)
