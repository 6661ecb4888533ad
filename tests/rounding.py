"""Tolerances from conditioning: how far two evaluations of a criterion may honestly differ.

A property test compares a criterion on two inputs that are equal in exact arithmetic (a face
and its rotated copy, a face and its corners permuted). They differ in floating point for two
reasons, and each is bounded here from the inputs, not guessed as a bare ``rtol``:

1. **The inputs differ.** Rotating a normal rounds it: every component of ``q @ N`` is a
   3-term dot product, off by at most ``gamma_3 * sum_j |q_ij| |N_j|`` whatever the summation
   order (FMA or not; Higham, *Accuracy and Stability of Numerical Algorithms*, 3.1), so the
   rotated corner is within ``delta`` of the exact rotation of ``N`` (:func:`rotation_error`).
   Each criterion's change for corners moved by at most ``delta`` is bounded by its derivative
   (:func:`perturbation_bounds`, rigorous, not first-order: every bound below holds for the
   finite perturbation).
2. **Each evaluation rounds.** :func:`evaluation_bounds` bounds ``|computed - exact|`` of one
   evaluation in units of the dtype's unit roundoff ``u``, per criterion (the derivation is on
   each line). A comparison allows the evaluation error of both sides.

``gamma_n = n u / (1 - n u)``.
"""

from __future__ import annotations

import numpy as np

EDGES = ((0, 1), (0, 2), (1, 2))

#: the paper's per-edge coefficients as the kernels use them (kernels/criteria.py)
LINEAR_C0, LINEAR_C1 = 0.006, 0.291
QUAD_C1, QUAD_C2 = 0.243, 0.049


def unit_roundoff(dtype) -> float:
    """u = eps / 2 of the dtype (2**-53 for float64, 2**-24 for float32)."""
    return float(np.finfo(dtype).eps) / 2


def gamma(n: int, u: float) -> float:
    """gamma_n = n u / (1 - n u): the relative error bound of n successive roundings."""
    return n * u / (1 - n * u)


def rotation_error(cn, q, dtype=np.float64) -> np.ndarray:
    """(F, 3) bound of |fl(q N) - q N| per corner for ``cn @ q.T`` evaluated in ``dtype``.

    Per component ``gamma_3 sum_j |q_ij| |N_j|`` (any order of the 3-term sum), as a Euclidean
    norm over the components; then, when the result is rounded to float32, ``u32 |N|`` more
    (each component rounded once). A factor 1.01 covers the rounding of this bound itself.
    """
    cn = np.asarray(cn, dtype=np.float64)
    comp = gamma(3, unit_roundoff(np.float64)) * (np.abs(cn) @ np.abs(q).T)
    delta = np.sqrt((comp * comp).sum(axis=2))
    if np.dtype(dtype) == np.float32:
        delta = delta + unit_roundoff(np.float32) * np.sqrt((cn * cn).sum(axis=2))
    return 1.01 * delta


def _norms(cn):
    return np.sqrt((cn * cn).sum(axis=-1))


def perturbation_bounds(cn, delta, shininess: float) -> dict:
    """Bounds of how much each criterion of the faces ``cn`` can change when every corner
    ``N_i`` moves by at most ``delta[:, i]`` (exact arithmetic, finite perturbations).

    Per edge (i, j): ``dd = delta_i + delta_j`` bounds the change of ``N_i - N_j`` and of
    ``N_i + N_j``, so with ``r = |N_i - N_j|``: ``|Delta D| <= 2 r dd + dd^2`` for
    ``D = r^2``, and ``|Delta S| <= dd`` for ``S = |N_i + N_j|``.

    - eta edge ``D / (4 (1 + S/2))``: ``<= |Delta D| / 4 + D |Delta S| / 8`` (the denominator
      is >= 1 before and after);
    - eta_linear edge ``c1 D / 2``: ``c1 |Delta D| / 2``; eta_quadratic ``e (c1 + c2 e)`` with
      ``e = D / 2``: ``|Delta e| (c1 + c2 (2 e + |Delta e|))``;
    - eta_naive edge ``1 - sqrt(h)``, ``h = max((1 + Ni.Nj) / 2, 0)``:
      ``|Delta h| <= (|N_i| delta_j + |N_j| delta_i + delta_i delta_j) / 2`` and
      ``|sqrt h - sqrt h'| <= min(sqrt|Delta h|, |Delta h| / sqrt h)``;
    - bound ``max(1 - min|p|, max|N_i| - 1)``: 1-Lipschitz in ``max_i delta_i`` (every
      ``p = sum l_i N_i`` moves by at most ``sum l_i delta_i``);
    - specular ``1 - (1 - b)^n``: ``n |Delta b|`` for n >= 1 (its slope on [0, 1]), and
      ``|Delta b|^n``-free at b >= 1 where it is 1.
    """
    cn = np.asarray(cn, dtype=np.float64)
    delta = np.asarray(delta, dtype=np.float64)
    nrm = _norms(cn)
    out = {k: np.zeros(len(cn)) for k in ("eta", "eta_linear", "eta_quadratic", "eta_naive")}
    for i, j in EDGES:
        dd = delta[:, i] + delta[:, j]
        r = _norms(cn[:, i] - cn[:, j])
        d_sq = r * r
        dD = 2 * r * dd + dd * dd
        out["eta"] += dD / 4 + d_sq * dd / 8
        de = dD / 2
        out["eta_linear"] += LINEAR_C1 * de
        out["eta_quadratic"] += de * (QUAD_C1 + QUAD_C2 * (d_sq + de))
        h = np.maximum((1 + (cn[:, i] * cn[:, j]).sum(axis=1)) / 2, 0)
        dh = (nrm[:, i] * delta[:, j] + nrm[:, j] * delta[:, i] + delta[:, i] * delta[:, j]) / 2
        with np.errstate(divide="ignore", invalid="ignore"):
            out["eta_naive"] += np.minimum(np.sqrt(dh), np.where(h > 0, dh / np.sqrt(h), np.inf))
    out["bound"] = delta.max(axis=1)
    out["specular"] = max(float(shininess), 1.0) * out["bound"]
    return out


def evaluation_bounds(cn, values: dict, dtype, shininess: float) -> dict:
    """Bounds of |computed - exact| of one evaluation of each criterion on the faces ``cn``
    in ``dtype`` (``values``: the computed criteria, used for their magnitudes).

    - eta: three positive edge terms; each rounds at most 12 times relative to itself
      (3 differences, 3 squares, 2 sums for D; the same for S, a square root, the
      denominator, the quotient), the sum 2 more: ``gamma_16 eta``.
    - eta_quadratic: ``e = D / 2`` (gamma_6) then ``e (c1 + c2 e)`` (3 more), the sum 2:
      ``gamma_12`` relative (all terms positive).
    - eta_linear: terms of either sign: ``gamma_8`` of the sum of their magnitudes
      ``3 c0 + c1 sum e``.
    - eta_naive: the dot product is within ``gamma_3 |N_i||N_j|`` and ``h`` within half that
      plus ``2 u``; a square root then turns an error ``eh`` of ``h`` into at most
      ``min(sqrt eh, eh / sqrt h)``; ``1 - sqrt`` and the sum add ``4 u`` per edge.
    - bound: ``1 - |N_i|^2`` is exact from the float64 ``|N_i|^2`` (within gamma_3 |N|^2),
      rounded once to ``dtype``; ``bound ~ f / 2`` and ``max|N| - 1 = (|N|^2 - 1) / (1 + |N|)``
      so each contributes ``2 u |N|^2`` at most; the ``D`` terms (differences, not
      cancelling) are relative, 32 roundings at most along the longest path (edge maximum,
      interior solve, the final ``f / (1 + sqrt(1 - f))``); near the origin ``1 - |p|`` from
      the barycentrics (a sum of three products that may cancel: ``gamma_5 max|N|``):
      ``8 u max(|N|^2, |N|) + gamma_32 bound``.
    - specular ``-expm1(n log1p(-b))`` from the computed bound: ``n`` times the bound's
      error (its slope), and ``y = n log1p(-b)`` within ``2 u |y|``,
      ``|d expm1(y)| = e^y |dy|`` with ``|y| e^y <= 1/e``: ``+ u + 2 u s``.
    """
    u = unit_roundoff(dtype)
    cn = np.asarray(cn, dtype=np.float64)
    nrm = _norms(cn)
    nmax = nrm.max(axis=1)
    out = {}
    out["eta"] = gamma(16, u) * np.abs(values["eta"])
    out["eta_quadratic"] = gamma(12, u) * np.abs(values["eta_quadratic"])
    e_sum = sum(_norms(cn[:, i] - cn[:, j]) ** 2 / 2 for i, j in EDGES)
    out["eta_linear"] = gamma(8, u) * (3 * LINEAR_C0 + LINEAR_C1 * e_sum)
    naive = np.zeros(len(cn))
    for i, j in EDGES:
        h = np.maximum((1 + (cn[:, i] * cn[:, j]).sum(axis=1)) / 2, 0)
        eh = gamma(3, u) * nrm[:, i] * nrm[:, j] / 2 + 2 * u
        with np.errstate(divide="ignore", invalid="ignore"):
            naive += np.minimum(np.sqrt(eh), np.where(h > 0, eh / np.sqrt(h), np.inf)) + 4 * u
    out["eta_naive"] = naive
    out["bound"] = 8 * u * np.maximum(nmax * nmax, nmax) + gamma(32, u) * np.abs(values["bound"])
    if "specular" in values and values["specular"] is not None:
        out["specular"] = (max(float(shininess), 1.0) * out["bound"]
                           + u + 2 * u * np.abs(values["specular"]))
    return out


def assert_close_by_conditioning(name, got, want, tol):
    """``|got - want| <= tol`` elementwise (inf == inf), with the worst offender in the message."""
    got = np.asarray(got, dtype=np.float64)
    want = np.asarray(want, dtype=np.float64)
    both_inf = np.isinf(got) & np.isinf(want) & (np.sign(got) == np.sign(want))
    with np.errstate(invalid="ignore"):
        err = np.where(both_inf, 0.0, np.abs(got - want))
    bad = ~(err <= tol)
    if bad.any():
        k = int(np.argmax(np.where(bad, err / np.maximum(tol, 1e-300), -1)))
        raise AssertionError(
            f"{name}: {int(bad.sum())} of {len(err)} faces differ by more than the rounding "
            f"allows; worst face {k}: |{got[k]!r} - {want[k]!r}| = {err[k]:.3e} > {tol[k]:.3e}")
