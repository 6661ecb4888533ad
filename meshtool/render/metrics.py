"""Error metrics of a shaded image against the exact reference, and the bound check."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["image_metrics", "BoundCheck", "check_bound", "bound_check_line", "to_uint8",
           "HALF_LEVEL"]

#: Half of one 8-bit level, in intensity units (1 = white).
HALF_LEVEL = 0.5 / 255


def to_uint8(intensity):
    """Intensities (..., ) in [0, 1] to 8-bit: ``round(255 * clip(I, 0, 1))`` (NaN -> 0)."""
    i = np.clip(np.nan_to_num(np.asarray(intensity, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return np.rint(i * 255.0).astype(np.uint8)


def relative_error(image, reference, covered):
    """|I - I_ref| / I_ref on lit pixels (covered, I_ref > 0); 0 elsewhere. (H, W) float64."""
    im = np.asarray(image, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    lit = covered & (ref > 0)
    err = np.zeros(ref.shape)
    err[lit] = np.abs(im[lit] - ref[lit]) / ref[lit]
    return err, lit


def image_metrics(image, reference, covered) -> dict:
    """Error of a shaded image against the exact one, over the same pixels.

    Parameters
    ----------
    image, reference : (H, W) float intensities (1 = white), same coverage
    covered : (H, W) bool

    Returns
    -------
    dict with
        ``max_rel_error``, ``mean_rel_error``: relative error |I - I_ref| / I_ref over lit
        pixels (covered and I_ref > 0);
        ``frac_half_level``: fraction of covered pixels where |I - I_ref| >= 0.5 / 255
        (in float, before quantization);
        ``frac_8bit_differs``: fraction of covered pixels whose 8-bit values differ;
        ``psnr_db``: PSNR of the 8-bit images over the covered pixels (inf if equal);
        ``max_abs_error``; ``n_covered``, ``n_lit``.
    """
    err, lit = relative_error(image, reference, covered)
    im = np.asarray(image, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    n_cov = int(covered.sum())
    n_lit = int(lit.sum())
    diff = np.abs(im - ref)[covered]
    q = to_uint8(im[covered]).astype(np.float64) - to_uint8(ref[covered]).astype(np.float64)
    mse = float(np.mean(q * q)) if n_cov else 0.0
    return {
        "max_rel_error": float(err[lit].max()) if n_lit else 0.0,
        "mean_rel_error": float(err[lit].mean()) if n_lit else 0.0,
        "max_abs_error": float(diff.max()) if n_cov else 0.0,
        "frac_half_level": float(np.mean(diff >= HALF_LEVEL)) if n_cov else 0.0,
        "frac_8bit_differs": float(np.mean(q != 0)) if n_cov else 0.0,
        "psnr_db": float("inf") if mse == 0 else float(10 * np.log10(255.0 ** 2 / mse)),
        "n_covered": n_cov,
        "n_lit": n_lit,
    }


@dataclass(frozen=True, eq=False)
class BoundCheck:
    """Measured relative diffuse error of skipping normalization against each face's bound.

    Attributes
    ----------
    face_max_error : (F,) float64
        Largest measured relative diffuse error |D_none - D_exact| / D_exact over the face's
        lit pixels (NaN for faces with no lit pixel).
    face_bound : (F,) float64
    violations : (K, 5) float64
        Rows ``(row, col, face, measured, bound)`` of every lit pixel whose error exceeds
        ``bound + tolerance`` (sorted by the excess, largest first).
    tolerance : float
        Rounding allowance: ``8 eps (1 + d_abs / D_exact)`` per pixel, eps of the working
        dtype, ``d_abs = sum_l kd I |n_x L_x| + |n_y L_y| + |n_z L_z|`` (the condition of the
        dot products); this is its largest value over the lit pixels.
    n_checked : int
        Pixels checked: lit pixels with a diffuse term (``D_exact > 0``).
    n_lit : int or None
        Lit pixels of the image (covered, reference intensity > 0: ``n_lit`` of
        :func:`image_metrics`); more than ``n_checked`` where some lit faces have no diffuse
        term (``kd = 0``, a metal) or face away from every light. None when not given.
    """

    face_max_error: np.ndarray
    face_bound: np.ndarray
    violations: np.ndarray
    tolerance: float
    n_checked: int
    n_lit: int | None = None

    @property
    def ok(self) -> bool:
        return len(self.violations) == 0

    def summary(self, limit: int = 10) -> dict:
        return {
            "n_lit_pixels": self.n_lit,
            "n_checked_pixels": self.n_checked,
            "n_violations": int(len(self.violations)),
            "max_tolerance": self.tolerance,
            "worst": [{"row": int(r), "col": int(c), "face": int(f), "measured": float(m),
                       "bound": float(b)} for r, c, f, m, b in self.violations[:limit]],
        }


def check_bound(face_id, d_exact, d_none, d_abs, face_bound, *, eps, faces_mask=None,
                n_lit=None):
    """Compare the measured relative diffuse error of skipping with ``bound`` per pixel.

    Parameters
    ----------
    face_id : (H, W) int32, -1 = empty
    d_exact, d_none, d_abs : (H, W) diffuse terms with exact normalization, without, and
        the dot-product magnitude (see :func:`meshtool.render.shade.diffuse_pair`)
    face_bound : (F,) float
    eps : float, machine epsilon of the working dtype
    faces_mask : (F,) bool, optional
        Check only these faces (e.g. the faces that skip under ``adaptive``).
    n_lit : int, optional
        Lit pixels of the image, for the record (:attr:`BoundCheck.n_lit`).
    """
    fid = np.asarray(face_id)
    de = np.asarray(d_exact, dtype=np.float64)
    dn = np.asarray(d_none, dtype=np.float64)
    da = np.asarray(d_abs, dtype=np.float64)
    bound = np.asarray(face_bound, dtype=np.float64)
    lit = (fid >= 0) & (de > 0)
    if faces_mask is not None:
        lit &= np.asarray(faces_mask, bool)[np.where(fid >= 0, fid, 0)]
    rows, cols = np.nonzero(lit)
    f = fid[rows, cols]
    meas = np.abs(dn[rows, cols] - de[rows, cols]) / de[rows, cols]
    tol = 8 * eps * (1.0 + da[rows, cols] / de[rows, cols])
    face_max = np.full(len(bound), -np.inf)
    np.maximum.at(face_max, f, meas)
    face_max[np.isneginf(face_max)] = np.nan
    excess = meas - (bound[f] + tol)
    bad = np.nonzero(excess > 0)[0]
    bad = bad[np.argsort(-excess[bad], kind="stable")]
    viol = np.column_stack([rows[bad], cols[bad], f[bad], meas[bad], bound[f[bad]]]).astype(
        np.float64) if len(bad) else np.zeros((0, 5))
    return BoundCheck(face_max_error=face_max, face_bound=bound, violations=viol,
                      tolerance=float(tol.max()) if len(tol) else 0.0, n_checked=int(len(f)),
                      n_lit=None if n_lit is None else int(n_lit))


def bound_check_line(summary: dict) -> str:
    """The line ``meshtool render`` prints for a bound check, from its JSON record
    (:meth:`BoundCheck.summary`, the ``bound_check`` of ``OUT.json``): one source for both.

    Examples
    --------
    >>> bound_check_line({"n_lit_pixels": 90, "n_checked_pixels": 80, "n_violations": 0})
    "bound check: 80 of 90 lit pixels have a diffuse term, every one within its face's bound"
    >>> bound_check_line({"n_lit_pixels": 90, "n_checked_pixels": 0, "n_violations": 0})
    ... # doctest: +ELLIPSIS
    'bound check: nothing to check: none of the 90 lit pixels has a diffuse term (kd = 0, ...)'
    """
    lit, checked, bad = (summary.get("n_lit_pixels"), summary["n_checked_pixels"],
                         summary["n_violations"])
    of_lit = f" of {lit}" if lit is not None else ""
    if bad:
        return (f"bound check FAILED: {bad} of {checked} lit pixels with a diffuse term have a "
                "diffuse error of skipping above their face's bound:")
    if checked == 0:
        if not lit:
            return "bound check: nothing to check: no lit pixel"
        return (f"bound check: nothing to check: none of the {lit} lit pixels has a diffuse "
                "term (kd = 0, e.g. a metallic glTF material, or facing away from every light)")
    return (f"bound check: {checked}{of_lit} lit pixels have a diffuse term, every one within "
            "its face's bound")
