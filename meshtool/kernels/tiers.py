"""Tiered normalization (issue 16): per face, the cheapest method whose proven error fits.

The paper gives two choices per face, skip or normalize exactly. Between them sit cheaper
approximations of ``N / |N|``. Each method scales the interpolated normal ``N`` by a function
of ``x = N.N``, so its output length is a function ``phi(r)`` of the input length ``r = |N|``:

=========  ===========================================  ==========================  =========
method     what the shader computes                     output length ``phi(r)``    cost rank
=========  ===========================================  ==========================  =========
none       ``N``                                        ``r``                       0
newton     ``N (3 - x) / 2`` (one Newton step of        ``r (3 - r^2) / 2``         1
           ``1/sqrt(x)`` from 1; Barrera et al.)
taylor     ``N (1 - (x - 1)/2 + 3/8 (x - 1)^2)``        ``(15 r - 10 r^3 + 3 r^5)/8``  2
           (Lyon, Apple TR 43)
exact      ``N / sqrt(x)``                              ``1``                       3
=========  ===========================================  ==========================  =========

Over a face, the interpolated length lies in ``[min|N'|, max|N'|] = [1 - s, 1 + x]``: the
shortfall ``s`` is the distance bound of :func:`meshtool.kernels.criteria.face_bound` (the
closest point of the triangle of corner normals), the excess ``x`` the longest corner normal
minus one (:func:`meshtool.kernels.criteria.face_excess`: ``|N'|`` is convex, its maximum over
the triangle is at a corner). The face bound is ``b = max(s, x)``. Each method's worst relative
length error over the face is (docs/numerics.md proves it, and that it is monotone in ``b``):

- none: ``max(b, x) = b``;
- newton: ``max(b^2 (3 - b) / 2, x^2 (3 + x) / 2)``;
- taylor: ``max(b^3 (20 - 15 b + 3 b^2) / 8, x^3 (20 + 15 x + 3 x^2) / 8)``;
- exact: 0;

with ``x`` clipped to ``[0, b]`` (``x = b``, the default, assumes nothing about the side).
The lighting term of a method is ``phi`` times the exact one, so the diffuse relative error is
``|phi - 1|`` and the specular one (``(H . n)^n`` scaled by ``phi^n``) ``|phi^n - 1|``, both at
the interval's two ends. Everything here is numpy, float64, arrays in and arrays out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BadParameterError

__all__ = ["Method", "METHODS", "DEFAULT_METHODS", "method_error", "length_deviation",
           "specular_error", "face_tier", "check_methods", "TIER_PROPERTY"]

#: The name of the class wherever a file holds it: the PLY face property, the split glTF
#: primitives' ``extras.meshtool`` key, the USD primvar / subset family ``meshtool:tier``.
TIER_PROPERTY = "tier"


@dataclass(frozen=True)
class Method:
    """A normalization method: its name, cost rank and shader form (see the module table)."""

    name: str
    cost: int
    shader: str

    def length(self, r):
        """Output length ``phi(r)`` for an input of length ``r`` (array or float)."""
        r = np.asarray(r, dtype=np.float64)
        if self.name == "none":
            return r
        if self.name == "newton":
            return r * (3 - r * r) / 2
        if self.name == "taylor":
            x = r * r
            return r * (1 - (x - 1) / 2 + 3 / 8 * (x - 1) ** 2)
        return np.ones_like(r)

    def apply(self, n):
        """The method applied to (..., 3) vectors, as a shader would (for brute-force tests)."""
        n = np.asarray(n, dtype=np.float64)
        x = (n * n).sum(axis=-1, keepdims=True)
        if self.name == "none":
            return n
        if self.name == "newton":
            return n * (3 - x) / 2
        if self.name == "taylor":
            return n * (1 - (x - 1) / 2 + 3 / 8 * (x - 1) ** 2)
        return n / np.sqrt(x)


METHODS = {m.name: m for m in (
    Method("none", 0, "N"),
    Method("newton", 1, "N * (3.0 - dot(N, N)) * 0.5"),
    Method("taylor", 2, "N * (1.0 - (dot(N, N) - 1.0) * 0.5 + 0.375 * (dot(N, N) - 1.0)^2)"),
    Method("exact", 3, "normalize(N)"),
)}

#: The default tiers, cheapest first.
DEFAULT_METHODS = ("none", "newton", "taylor", "exact")


def check_methods(methods) -> tuple:
    """Validated method names: known, strictly increasing cost, ending with ``exact`` (the
    class of faces no cheaper method fits, and of undefined faces).

    Raises
    ------
    BadParameterError
    """
    names = tuple([methods] if isinstance(methods, str) else methods)
    unknown = [m for m in names if m not in METHODS]
    if not names or unknown:
        raise BadParameterError(
            f"unknown normalization methods {unknown or list(names)} "
            f"(choose from {', '.join(METHODS)})")
    costs = [METHODS[m].cost for m in names]
    if any(b <= a for a, b in zip(costs, costs[1:])):
        raise BadParameterError(
            f"methods must be listed cheapest first, each once ({', '.join(DEFAULT_METHODS)} "
            f"order), got {', '.join(names)}")
    if names[-1] != "exact":
        raise BadParameterError(
            f"the last method must be 'exact' (faces no cheaper method fits, and undefined "
            f"faces, need it), got {', '.join(names)}")
    return names


def _sides(bound, excess):
    """(b, x) as the formulas take them: ``b = clip(bound, 0, 1)`` for the short side (a
    shortfall is at most 1), ``x = clip(excess, 0, bound)`` (the default: ``x = bound``)."""
    b = np.maximum(np.asarray(bound, dtype=np.float64), 0.0)
    x = b if excess is None else np.clip(np.asarray(excess, dtype=np.float64), 0.0, b)
    return np.minimum(b, 1.0), x


def length_deviation(method: str, bound, excess=None):
    """Signed ``phi(r) - 1`` at the two ends ``r = 1 - b`` and ``r = 1 + x`` of the face's
    length interval.

    Returns
    -------
    low, high : (F,) float64
        ``low <= 0`` for every method (each gives at most unit length below unit input);
        ``high`` >= 0 for none and taylor, <= 0 for newton (its output never exceeds 1).
    """
    b, x = _sides(bound, excess)
    with np.errstate(all="ignore"):
        if method == "none":
            return -b, x
        if method == "newton":             # phi - 1 = -(r - 1)^2 (r + 2) / 2
            return -(b * b) * (3 - b) / 2, -(x * x) * (3 + x) / 2
        if method == "taylor":             # phi - 1 = (r - 1)^3 (3 r^2 + 9 r + 8) / 8
            return (-(b * b * b) * ((20 - 15 * b) + 3 * (b * b)) / 8,
                    (x * x * x) * ((20 + 15 * x) + 3 * (x * x)) / 8)
        if method == "exact":
            return np.zeros_like(b), np.zeros_like(x)
    raise BadParameterError(f"unknown normalization method {method!r}")


def method_error(method: str, bound, excess=None) -> np.ndarray:
    """Worst relative length (= diffuse) error of ``method`` over each face.

    Parameters
    ----------
    method : {"none", "newton", "taylor", "exact"}
    bound : (F,) float array
        The exact face bound ``max(1 - min|N'|, max|N_i| - 1)``.
    excess : (F,) float array, optional
        ``max|N_i| - 1``; default ``bound`` (nothing known about the side: conservative).

    Returns
    -------
    (F,) float64
        ``max(|phi(1 - b) - 1|, |phi(1 + x) - 1|)``; +inf where ``bound`` is not finite.
    """
    low, high = length_deviation(method, bound, excess)
    err = np.maximum(-low, np.abs(high))
    return np.where(np.isfinite(np.asarray(bound, dtype=np.float64)), err, np.inf)


def specular_error(method: str, bound, shininess, excess=None) -> np.ndarray:
    """Worst relative error of the specular term ``(H . n)^n`` under ``method`` over each face:
    ``max(|(1 + low)^n - 1|, |(1 + high)^n - 1|)``, 1 where an end's length is <= 0 (the term
    vanishes), +inf where ``bound`` is not finite.

    A shortfall ``e`` gives ``1 - (1 - e)^n``, an excess ``(1 + e)^n - 1``; both are evaluated
    as ``expm1(n log1p(d))`` (no cancellation at small ``d``).
    """
    n = np.asarray(shininess, dtype=np.float64)
    out = []
    for d in length_deviation(method, bound, excess):
        with np.errstate(all="ignore"):
            e = np.abs(np.expm1(n * np.log1p(d)))
        out.append(np.where(d <= -1, 1.0, e))
    err = np.maximum(out[0], out[1])
    return np.where(np.isfinite(np.asarray(bound, dtype=np.float64)), err, np.inf)


def face_tier(bound, *, budget: float, methods=DEFAULT_METHODS, excess=None, highlight=None,
              shininess=None, specular_budget: float | None = None,
              face_degenerate=None) -> np.ndarray:
    """The class of each face: the cheapest method whose worst error fits the budget.

    Parameters
    ----------
    bound : (F,) float array
        The exact face bound (:func:`meshtool.face_criteria`'s ``bound``).
    budget : float
        Diffuse budget: a method fits where its worst relative length error is ``<= budget``.
    methods : sequence of str
        Cheapest first, ending with ``exact`` (:func:`check_methods`); default
        ``("none", "newton", "taylor", "exact")``.
    excess : (F,) float array, optional
        ``max|N_i| - 1`` (:func:`meshtool.face_criteria`'s ``excess``); default: the bound
        (conservative where corner normals may be longer than 1).
    highlight : (F,) bool array, optional
        Faces where a highlight is possible (the guard's ``Decision.highlight``); there the
        specular error must fit ``specular_budget`` too. None: no face is specular.
    shininess : float or (F,) float array
        Blinn-Phong exponent n >= 0; needed with ``highlight``.
    specular_budget : float, optional
        Default ``budget``.
    face_degenerate : (F,) bool array, optional
        Faces that always get ``exact`` (as undefined faces, non-finite ``bound``, do).

    Returns
    -------
    (F,) int8
        Index into ``methods``. Monotone in ``bound`` (for a fixed excess and shininess): a
        larger bound never gets a cheaper class.

    Raises
    ------
    BadParameterError
        Bad methods, a negative or non-finite budget, highlight without shininess, shapes.

    Examples
    --------
    >>> import numpy as np
    >>> face_tier(np.array([0.001, 0.02, 0.08, 0.3, np.inf]), budget=0.005).tolist()
    [0, 1, 2, 3, 3]
    """
    names = check_methods(methods)
    b = np.asarray(bound, dtype=np.float64)
    if b.ndim != 1:
        raise BadParameterError(f"bound must be a (F,) array, got shape {b.shape}")
    for label, value in (("budget", budget), ("specular_budget", specular_budget)):
        if value is not None and not (np.isfinite(value) and value >= 0):
            raise BadParameterError(f"{label} must be a finite number >= 0, got {value!r}")
    spec_budget = float(budget if specular_budget is None else specular_budget)
    for label, arr in (("excess", excess), ("highlight", highlight),
                       ("face_degenerate", face_degenerate)):
        if arr is not None and np.shape(arr) != b.shape:
            raise BadParameterError(f"{label} must have shape {b.shape}, got {np.shape(arr)}")
    hl = None
    if highlight is not None:
        hl = np.asarray(highlight, dtype=bool)
        if shininess is None:
            raise BadParameterError("highlight needs a shininess")
        n = np.asarray(shininess, dtype=np.float64)
        if not (np.all(np.isfinite(n)) and np.all(n >= 0)) or n.ndim > 1 or (
                n.ndim == 1 and n.shape != b.shape):
            raise BadParameterError(
                f"shininess must be a finite number >= 0 (or one per face), got {shininess!r}")
    exact = len(names) - 1
    tier = np.full(b.shape, exact, dtype=np.int8)
    todo = np.isfinite(b)
    if face_degenerate is not None:
        todo &= ~np.asarray(face_degenerate, dtype=bool)
    for k, name in enumerate(names[:-1]):              # cheapest first: first fit wins
        fits = todo & (method_error(name, b, excess) <= budget)
        if hl is not None:
            spec = specular_error(name, b, shininess, excess) <= spec_budget
            fits &= ~hl | spec
        tier[fits] = k
        todo &= ~fits
    return tier
