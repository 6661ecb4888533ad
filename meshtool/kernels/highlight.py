"""Highlight test kernels: the largest H . n over a face's normalized interpolated normals.

Arrays in, arrays out, float64. The set of normalized interpolated normals of a face with
corner normals Na, Nb, Nc is the spherical triangle T spanned by them (the cone of their
non-negative combinations, cut with the unit sphere), whatever their lengths.

- :func:`prepare_normals` : unit corner normals and the faces answered by 1 (once per mesh).
- :func:`face_max_hn` : max over T of H . n for one H (or one H per face), closed form
  (PAPER.md, "Specular error").
- :func:`face_bounding_spheres`, :func:`face_point_cone` : the cone of directions from a face
  toward a point (a point light or a perspective eye).
- :func:`face_half_vector_cone` : the cone holding every H = normalize(L + V) over a face.
- :func:`face_max_hn_cone` : a conservative bound of max H . n when H varies within a cone.
- :func:`face_max_hn_source` : the last three fused, for one light and one viewer.

Each takes ``backend="auto" | "numpy" | "numba"``: the numpy code here is the reference, the
compiled kernels (:mod:`meshtool.kernels.highlight_fast`) do the same operations in the same
order and are used when numba is available. Proofs: docs/scene.md.
"""

from __future__ import annotations

import numpy as np

__all__ = ["unit_corners", "prepare_normals", "face_max_hn", "face_bounding_spheres",
           "face_point_cone", "face_half_vector_cone", "face_max_hn_cone", "face_max_hn_source",
           "INSIDE_TOL", "POINTED_TOL"]

#: |det(Na, Nb, Nc)| above which the sign test "H inside the cone" is trusted; below it the
#: arc maximum is raised by the triangle's solid angle / 2 pi (conservative, docs/scene.md).
INSIDE_TOL = 1e-13
#: The cone of a face counts as pointed when every unit corner normal makes an angle below
#: 90 degrees with their sum by this margin (``N_i . g > POINTED_TOL |g|``); otherwise (very wide
#: or antipodal normals, some interpolated normal may be ~0) its max H . n is taken as 1.
POINTED_TOL = 1e-9
# Relative margin added to cone half-angles so that rounding never makes them too small.
_ANGLE_MARGIN = 1e-12


def _dot(a, b):
    return np.einsum("...k,...k->...", a, b)


def unit_corners(corner_normals):
    """Corner normals made unit length, and the faces where that is undefined.

    Parameters
    ----------
    corner_normals : (F, 3, 3) float array

    Returns
    -------
    unit : (F, 3, 3) float64
    undefined : (F,) bool
        A corner normal is zero or not finite.
    """
    cn = np.asarray(corner_normals, dtype=np.float64)
    with np.errstate(all="ignore"):
        length = np.sqrt(_dot(cn, cn))
        unit = cn / length[..., None]
    undefined = ~(np.isfinite(unit).all(axis=(1, 2)) & (length > 0).all(axis=1))
    return unit, undefined


def _arc_max(na, nb, h):
    """max of h . x over the minor great-circle arc from na to nb (unit vectors), (F,)."""
    m = np.cross(na, nb)
    ml = np.sqrt(_dot(m, m))
    end = np.maximum(_dot(h, na), _dot(h, nb))
    with np.errstate(all="ignore"):
        mu = m / ml[:, None]
        p = h - _dot(h, mu)[:, None] * mu             # projection of h onto the arc's plane
        inside = (ml > 0) & (_dot(np.cross(na, p), mu) >= 0) & (_dot(np.cross(p, nb), mu) >= 0)
        plen = np.sqrt(_dot(p, p))
    return np.where(inside, np.maximum(plen, end), end)


def prepare_normals(corner_normals, *, backend: str = "auto"):
    """Unit corner normals and the faces whose max H.n is 1 whatever H (computed once per mesh).

    Parameters
    ----------
    corner_normals : (F, 3, 3) float array
    backend : {"auto", "numpy", "numba"}

    Returns
    -------
    unit : (F, 3, 3) float64
        Corner normals made unit (undefined faces hold a placeholder).
    bad : (F,) bool
        Undefined (zero or non-finite normal), or a cone not known to be pointed: some unit
        corner normal has ``N_i . g <= POINTED_TOL |g|``, ``g = Na + Nb + Nc`` (a sufficient
        test: all three then lie in the open half-space around g, so the cone is pointed and
        its edges are minor arcs; a face it rejects has ``Na.Nb + Na.Nc <= -1`` for some
        corner, so two normals about 120 deg apart or more, a diffuse bound of about 0.5 or
        more, and normalizes anyway).
    """
    fast = _fast() if backend in ("auto", "numba") else None
    if fast is not None:
        return fast.prepare_unit(_c(corner_normals), POINTED_TOL)
    unit, undefined = unit_corners(corner_normals)
    unit = np.where(undefined[:, None, None], 1.0, unit)
    with np.errstate(all="ignore"):
        g = unit.sum(axis=1)
        glen = np.sqrt(_dot(g, g))
        not_pointed = ~(np.einsum("fck,fk->fc", unit, g) > POINTED_TOL * glen[:, None]).all(axis=1)
    return np.ascontiguousarray(unit), undefined | not_pointed


def _max_hn_numpy(unit, h, bad):
    """Numpy reference of the closed form on prepared normals; ``h`` (F, 3) or (3,)."""
    nf = unit.shape[0]
    h = np.broadcast_to(np.asarray(h, dtype=np.float64), (nf, 3))
    na, nb, nc = unit[:, 0], unit[:, 1], unit[:, 2]
    with np.errstate(all="ignore"):
        arcs = np.maximum(np.maximum(_arc_max(na, nb, h), _arc_max(na, nc, h)), _arc_max(nb, nc, h))
        cbc, cca, cab = np.cross(nb, nc), np.cross(nc, na), np.cross(na, nb)
        det = _dot(na, cbc)
        s = np.sign(det)
        trusted = np.abs(det) > INSIDE_TOL
        inside = (trusted & (s * _dot(h, cbc) >= 0) & (s * _dot(h, cca) >= 0)
                  & (s * _dot(h, cab) >= 0))
        # solid angle of the triangle (Van Oosterom & Strackee 1983)
        omega = 2 * np.arctan2(np.abs(det), 1 + _dot(na, nb) + _dot(na, nc) + _dot(nb, nc))
        value = np.where(trusted, arcs, arcs + omega / (2 * np.pi))
        value = np.where(inside, 1.0, np.minimum(value, 1.0))
    bad = bad | ~np.isfinite(value) | ~np.isfinite(h).all(axis=1)
    return np.where(bad, 1.0, np.maximum(value, -1.0))


def _fast():
    try:
        from . import highlight_fast
    except ImportError:  # pragma: no cover - numba not available
        return None
    return highlight_fast


def _c(a, dtype=np.float64):
    """C-contiguous, writable, of one dtype: the one signature the compiled kernels take."""
    return np.require(a, dtype=dtype, requirements=["C", "W"])


def _h_rows(h, nf):
    h = np.asarray(h, dtype=np.float64)
    if h.ndim == 1:
        return _c(h.reshape(1, 3))
    return _c(np.broadcast_to(h, (nf, 3)))


def face_max_hn(corner_normals, h, *, prepared=None, backend: str = "auto") -> np.ndarray:
    """Largest H . n over the normalized interpolated normals of each face, for a fixed H.

    Parameters
    ----------
    corner_normals : (F, 3, 3) float array
        Corner normals (any positive lengths: the normalized interpolants do not depend on them).
    h : (3,) or (F, 3) float array
        Unit half vector, one for all faces or one per face.
    prepared : tuple, optional
        ``prepare_normals(corner_normals)``, to reuse it over many H.
    backend : {"auto", "numpy", "numba"}
        ``auto``: the compiled kernel when numba is available.

    Returns
    -------
    (F,) float64 in [-1, 1]
        1 where H lies inside the cone spanned by Na, Nb, Nc; otherwise the best point of the
        three great-circle arcs (on each arc the projection of H onto the arc's plane if it falls
        inside the arc, else the better end point). 1 (the conservative value) where the face is
        undefined (zero or non-finite normal) or its cone is not pointed (some interpolated
        normal is ~0, e.g. antipodal corner normals).

    Notes
    -----
    PAPER.md "Specular error". The inside test uses the signs of the coordinates of H in the
    basis (Na, Nb, Nc); where ``|det(Na, Nb, Nc)| <= INSIDE_TOL`` those signs are rounding noise,
    so the arc maximum is used, raised by ``Omega / (2 pi)`` (Omega the solid angle of the
    triangle): if H were inside, the cap around H reaching the boundary would have area
    ``2 pi (1 - cos d) <= Omega``, so ``1 <= cos d + Omega / (2 pi)``.

    Examples
    --------
    >>> import numpy as np
    >>> n = np.array([[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]])
    >>> float(face_max_hn(n, np.ones(3) / np.sqrt(3))[0])
    1.0
    >>> round(float(face_max_hn(n, -np.ones(3) / np.sqrt(3))[0]), 6)   # best corner
    -0.57735
    """
    if prepared is None:
        prepared = prepare_normals(corner_normals, backend=backend)
    unit, bad = prepared
    fast = _fast() if backend in ("auto", "numba") else None
    if fast is None:
        return _max_hn_numpy(unit, h, bad)
    return fast.max_hn_unit(_c(unit), _h_rows(h, unit.shape[0]), _c(bad, np.bool_), INSIDE_TOL)


def face_bounding_spheres(vertices, faces, *, backend: str = "auto"):
    """A bounding sphere per face: centroid and the largest distance to a corner.

    Parameters
    ----------
    vertices : (V, 3) float array
    faces : (F, 3) int array
    backend : {"auto", "numpy", "numba"}

    Returns
    -------
    centers : (F, 3) float64
    radii : (F,) float64
        Slightly enlarged (relative 1e-12) so that rounding never leaves a corner outside.
    """
    fast = _fast() if backend in ("auto", "numba") else None
    if fast is not None:
        return fast.bounding_spheres(_c(vertices), _c(faces, np.int64), _ANGLE_MARGIN)
    v = np.asarray(vertices, dtype=np.float64)
    tri = v[np.asarray(faces)]
    c = tri.mean(axis=1)
    d = tri - c[:, None, :]
    r = np.sqrt(_dot(d, d)).max(axis=1) if len(tri) else np.zeros(0)
    return c, r * (1 + _ANGLE_MARGIN)


def face_point_cone(centers, radii, point):
    """Cone of unit directions from any point of a face toward ``point``.

    Parameters
    ----------
    centers : (F, 3) float64
    radii : (F,) float64
        Bounding spheres of the faces (:func:`face_bounding_spheres`).
    point : (3,) float array
        Light position or perspective eye.

    Returns
    -------
    axis : (F, 3) float64
        Unit direction from the centre toward ``point`` (arbitrary where they coincide).
    half_angle : (F,) float64
        ``arcsin(R / d)`` (d the distance from the centre to the point) plus a rounding margin;
        pi when the point lies in the bounding sphere (no bound).
    """
    rel = np.asarray(point, dtype=np.float64)[None, :] - centers
    d = np.sqrt(_dot(rel, rel))
    with np.errstate(all="ignore"):
        axis = rel / d[:, None]
        ratio = radii / d
        half = np.where(ratio < 1, np.arcsin(np.minimum(ratio, 1.0)) * (1 + _ANGLE_MARGIN) + 1e-15,
                        np.pi)
    half = np.where(np.isfinite(half) & np.isfinite(axis).all(axis=1), half, np.pi)
    axis = np.where(np.isfinite(axis), axis, 0.0)
    return axis, half


def face_half_vector_cone(l_axis, l_half, v_axis, v_half):
    """Cone holding every half vector H = normalize(L + V) with L, V in their cones.

    Parameters
    ----------
    l_axis, v_axis : (3,) or (F, 3) float64
        Unit axes of the cones of L (toward the light) and V (toward the viewer).
    l_half, v_half : float or (F,) float64
        Their half-angles (0 for a directional light or an orthographic camera).

    Returns
    -------
    axis : (F, 3) or (3,) float64
        ``Hc = normalize(Lc + Vc)``.
    half_angle : (F,) or () float64
        ``arcsin(eps / |Lc + Vc|)`` with ``eps = 2 sin(dL / 2) + 2 sin(dV / 2)`` the largest
        change of ``L + V`` (chord lengths); pi where ``eps >= |Lc + Vc|`` (no bound, e.g. light
        straight behind the viewer).
    """
    l_axis = np.asarray(l_axis, dtype=np.float64)
    v_axis = np.asarray(v_axis, dtype=np.float64)
    s = l_axis + v_axis
    slen = np.sqrt(_dot(s, s))
    eps = 2 * np.sin(np.minimum(np.asarray(l_half, dtype=np.float64), np.pi) / 2) \
        + 2 * np.sin(np.minimum(np.asarray(v_half, dtype=np.float64), np.pi) / 2)
    with np.errstate(all="ignore"):
        axis = s / slen[..., None]
        ratio = eps / slen
        half = np.where(ratio < 1, np.arcsin(np.minimum(ratio, 1.0)) * (1 + _ANGLE_MARGIN)
                        + np.where(eps > 0, 1e-15, 0.0), np.pi)
    ok = np.isfinite(half) & np.isfinite(axis).all(axis=-1) & (slen > 0)
    half = np.where(ok, half, np.pi)
    axis = np.where(ok[..., None], axis, 0.0)
    return axis, half


def face_max_hn_cone(corner_normals, h_axis, h_half, *, prepared=None,
                     backend: str = "auto") -> np.ndarray:
    """Conservative bound of max H . n over a face when H varies within a cone.

    Parameters
    ----------
    corner_normals : (F, 3, 3) float array
    h_axis : (3,) or (F, 3) float64
        Unit cone axis Hc (:func:`face_half_vector_cone`).
    h_half : float or (F,) float64
        Cone half-angle; 0 reduces to :func:`face_max_hn`.
    prepared, backend
        As for :func:`face_max_hn`.

    Returns
    -------
    (F,) float64
        ``cos(max(0, arccos(face_max_hn(Hc)) - half))``: for every H within ``half`` of Hc and
        every n in the face's spherical triangle T, ``angle(H, n) >= angle(Hc, T) - half``
        (triangle inequality on the sphere), so ``H . n`` is at most this.
    """
    if prepared is None:
        prepared = prepare_normals(corner_normals, backend=backend)
    unit, bad = prepared
    nf = unit.shape[0]
    half = np.asarray(h_half, dtype=np.float64)
    fast = _fast() if backend in ("auto", "numba") else None
    if fast is not None:
        hh = _c(half.reshape(1) if half.ndim == 0 else np.broadcast_to(half, (nf,)))
        return fast.max_hn_cone_unit(_c(unit), _h_rows(h_axis, nf), hh, _c(bad, np.bool_), INSIDE_TOL)
    m = _max_hn_numpy(unit, h_axis, bad)
    half = np.broadcast_to(half, m.shape)
    with np.errstate(all="ignore"):
        ang = np.arccos(np.clip(m, -1.0, 1.0))
        val = np.cos(np.maximum(ang - half, 0.0))
    val = np.where(half <= 0, m, val)
    return np.where(np.isfinite(val), val, 1.0)


def face_max_hn_source(corner_normals, centers, radii, light, light_is_point: bool, eye,
                       eye_is_point: bool, *, prepared=None, backend: str = "auto") -> np.ndarray:
    """Bound of max H . n over each face for one light and one viewer, H varying over the face.

    Parameters
    ----------
    corner_normals : (F, 3, 3) float array (or None with ``prepared``)
    centers, radii : (F, 3), (F,) float64
        Bounding spheres of the faces (:func:`face_bounding_spheres`).
    light : (3,) float array
        Point-light position when ``light_is_point``, else the unit vector toward the light
        (minus a directional light's direction of travel).
    eye : (3,) float array
        Perspective eye position when ``eye_is_point``, else the unit vector toward the viewer
        (minus an orthographic camera's view direction).
    prepared, backend
        As for :func:`face_max_hn`.

    Returns
    -------
    (F,) float64
        :func:`face_max_hn_cone` of the half-vector cone built from :func:`face_point_cone`
        (or the constant direction) for the light and the eye (docs/scene.md).
    """
    if prepared is None:
        prepared = prepare_normals(corner_normals, backend=backend)
    unit, bad = prepared
    light = np.array(light, dtype=np.float64).reshape(3)
    eye = np.array(eye, dtype=np.float64).reshape(3)
    fast = _fast() if backend in ("auto", "numba") else None
    if fast is not None:
        return fast.max_hn_source_unit(_c(unit), _c(bad, np.bool_), _c(centers), _c(radii), light,
                                       bool(light_is_point), eye, bool(eye_is_point), INSIDE_TOL,
                                       _ANGLE_MARGIN)
    if light_is_point:
        l_axis, l_half = face_point_cone(centers, radii, light)
    else:
        l_axis, l_half = light, 0.0
    if eye_is_point:
        v_axis, v_half = face_point_cone(centers, radii, eye)
    else:
        v_axis, v_half = eye, 0.0
    h_axis, h_half = face_half_vector_cone(l_axis, l_half, v_axis, v_half)
    if np.ndim(h_half) == 0:
        h_half = np.full(unit.shape[0], float(h_half))
        h_axis = np.broadcast_to(h_axis, (unit.shape[0], 3))
    return face_max_hn_cone(None, h_axis, h_half, prepared=(unit, bad), backend="numpy")
