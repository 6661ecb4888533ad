"""Compiled (numba) closed form of max H.n over a face: the hot path of the highlight test.

Same contract and the same operations, in the same order, as the numpy reference
``meshtool.kernels.highlight._max_hn_numpy`` (the tests hold the two together). Input: unit
corner normals (F, 3, 3) float64, half vectors (F, 3) or (1, 3), a precomputed ``bad`` mask
(undefined or not pointed: the result is 1 there). ``njit(cache=True)`` (serial: it compiles
fast and the loop is memory-bound), one signature each: every array argument is passed
C-contiguous, writable, float64 (bool for ``bad``). numba is imported only here.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["bounding_spheres", "prepare_unit", "max_hn_unit", "max_hn_cone_unit", "max_hn_source_unit"]


@njit(cache=True, inline="always", error_model="numpy")
def _arc(ax, ay, az, bx, by, bz, hx, hy, hz):
    mx = ay * bz - az * by
    my = az * bx - ax * bz
    mz = ax * by - ay * bx
    ml = np.sqrt(mx * mx + my * my + mz * mz)
    end = max(hx * ax + hy * ay + hz * az, hx * bx + hy * by + hz * bz)
    if not ml > 0:
        return end
    mx /= ml
    my /= ml
    mz /= ml
    hm = hx * mx + hy * my + hz * mz
    px = hx - hm * mx
    py = hy - hm * my
    pz = hz - hm * mz
    # (a x p) . mu >= 0 and (p x b) . mu >= 0
    c1 = (ay * pz - az * py) * mx + (az * px - ax * pz) * my + (ax * py - ay * px) * mz
    c2 = (py * bz - pz * by) * mx + (pz * bx - px * bz) * my + (px * by - py * bx) * mz
    if c1 >= 0 and c2 >= 0:
        return max(np.sqrt(px * px + py * py + pz * pz), end)
    return end


@njit(cache=True, inline="always", error_model="numpy")
def _one(u, i, hx, hy, hz, inside_tol):
    ax, ay, az = u[i, 0, 0], u[i, 0, 1], u[i, 0, 2]
    bx, by, bz = u[i, 1, 0], u[i, 1, 1], u[i, 1, 2]
    cx, cy, cz = u[i, 2, 0], u[i, 2, 1], u[i, 2, 2]
    arcs = max(max(_arc(ax, ay, az, bx, by, bz, hx, hy, hz),
                   _arc(ax, ay, az, cx, cy, cz, hx, hy, hz)),
               _arc(bx, by, bz, cx, cy, cz, hx, hy, hz))
    # cross products b x c, c x a, a x b
    bcx, bcy, bcz = by * cz - bz * cy, bz * cx - bx * cz, bx * cy - by * cx
    cax, cay, caz = cy * az - cz * ay, cz * ax - cx * az, cx * ay - cy * ax
    abx, aby, abz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    det = ax * bcx + ay * bcy + az * bcz
    if abs(det) > inside_tol:
        s = 1.0 if det > 0 else -1.0
        if (s * (hx * bcx + hy * bcy + hz * bcz) >= 0 and s * (hx * cax + hy * cay + hz * caz) >= 0
                and s * (hx * abx + hy * aby + hz * abz) >= 0):
            return 1.0
        value = arcs
    else:
        den = 1.0 + (ax * bx + ay * by + az * bz) + (ax * cx + ay * cy + az * cz) \
            + (bx * cx + by * cy + bz * cz)
        omega = 2.0 * np.arctan2(abs(det), den)
        value = arcs + omega / (2.0 * np.pi)
    value = min(value, 1.0)
    if not np.isfinite(value):
        return 1.0
    return max(value, -1.0)


@njit(cache=True, error_model="numpy")
def max_hn_unit(unit, h, bad, inside_tol):
    """(F,) max H.n over each face's spherical triangle; ``h`` is (F, 3) or (1, 3)."""
    n = unit.shape[0]
    out = np.empty(n)
    per_face = h.shape[0] == n and n != 1
    for i in range(n):
        j = np.int64(i) if per_face else np.int64(0)
        hx, hy, hz = h[j, 0], h[j, 1], h[j, 2]
        if bad[i] or not (np.isfinite(hx) and np.isfinite(hy) and np.isfinite(hz)):
            out[i] = 1.0
        else:
            out[i] = _one(unit, i, hx, hy, hz, inside_tol)
    return out


@njit(cache=True, error_model="numpy")
def max_hn_cone_unit(unit, h, half, bad, inside_tol):
    """(F,) ``cos(max(0, arccos(max_hn(Hc)) - half))``; ``half`` is (F,) or (1,)."""
    n = unit.shape[0]
    out = np.empty(n)
    per_face = h.shape[0] == n and n != 1
    half_per_face = half.shape[0] == n and n != 1
    for i in range(n):
        j = np.int64(i) if per_face else np.int64(0)
        d = half[np.int64(i) if half_per_face else np.int64(0)]
        hx, hy, hz = h[j, 0], h[j, 1], h[j, 2]
        if bad[i] or not (np.isfinite(hx) and np.isfinite(hy) and np.isfinite(hz)):
            out[i] = 1.0
            continue
        m = _one(unit, i, hx, hy, hz, inside_tol)
        if not d <= 0:                      # NaN half-angle: no bound
            ang = np.arccos(min(max(m, -1.0), 1.0))
            v = np.cos(max(ang - d, 0.0))
            out[i] = v if np.isfinite(v) else 1.0
        else:
            out[i] = m
    return out


@njit(cache=True, inline="always", error_model="numpy")
def _toward(p, px, py, pz, cx, cy, cz, r, margin):
    """Axis and half-angle of the directions from a ball (c, r) toward a point or along a direction."""
    if not p:
        return px, py, pz, 0.0
    rx, ry, rz = px - cx, py - cy, pz - cz
    d = np.sqrt(rx * rx + ry * ry + rz * rz)
    ax, ay, az = rx / d, ry / d, rz / d
    ratio = r / d
    if ratio < 1:
        half = np.arcsin(min(ratio, 1.0)) * (1 + margin) + 1e-15
    else:
        half = np.pi
    if not (np.isfinite(half) and np.isfinite(ax) and np.isfinite(ay) and np.isfinite(az)):
        return 0.0, 0.0, 0.0, np.pi
    return ax, ay, az, half


@njit(cache=True, error_model="numpy")
def max_hn_source_unit(unit, bad, centers, radii, light, light_is_point, eye, eye_is_point,
                       inside_tol, margin):
    """(F,) bound of max H.n over each face for one light and one viewer (fused cones + closed form).

    ``light`` / ``eye`` are (3,): a position when ``*_is_point``, else the unit direction toward
    the light (``-direction``) / toward the viewer (``-view direction``).
    """
    n = unit.shape[0]
    out = np.empty(n)
    for i in range(n):
        if bad[i]:
            out[i] = 1.0
            continue
        cx, cy, cz, r = centers[i, 0], centers[i, 1], centers[i, 2], radii[i]
        lx, ly, lz, hl = _toward(light_is_point, light[0], light[1], light[2], cx, cy, cz, r, margin)
        vx, vy, vz, hv = _toward(eye_is_point, eye[0], eye[1], eye[2], cx, cy, cz, r, margin)
        sx, sy, sz = lx + vx, ly + vy, lz + vz
        slen = np.sqrt(sx * sx + sy * sy + sz * sz)
        eps = 2 * np.sin(min(hl, np.pi) / 2) + 2 * np.sin(min(hv, np.pi) / 2)
        hx, hy, hz = sx / slen, sy / slen, sz / slen
        ratio = eps / slen
        if ratio < 1:
            half = np.arcsin(min(ratio, 1.0)) * (1 + margin) + (1e-15 if eps > 0 else 0.0)
        else:
            half = np.pi
        if not (np.isfinite(half) and np.isfinite(hx) and np.isfinite(hy) and np.isfinite(hz)
                and slen > 0):
            out[i] = 1.0
            continue
        m = _one(unit, i, hx, hy, hz, inside_tol)
        if half > 0:
            v = np.cos(max(np.arccos(min(max(m, -1.0), 1.0)) - half, 0.0))
            out[i] = v if np.isfinite(v) else 1.0
        else:
            out[i] = m
    return out


@njit(cache=True, error_model="numpy")
def prepare_unit(cn, pointed_tol):
    """Unit corner normals (F, 3, 3) and ``bad`` (F,): undefined or not known to be pointed."""
    n = cn.shape[0]
    unit = np.empty((n, 3, 3))
    bad = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        undefined = False
        for k in range(3):
            x, y, z = cn[i, k, 0], cn[i, k, 1], cn[i, k, 2]
            length = np.sqrt(x * x + y * y + z * z)
            ux, uy, uz = x / length, y / length, z / length
            if not (length > 0 and np.isfinite(ux) and np.isfinite(uy) and np.isfinite(uz)):
                undefined = True
            unit[i, k, 0], unit[i, k, 1], unit[i, k, 2] = ux, uy, uz
        if undefined:
            unit[i, :, :] = 1.0
            bad[i] = True
            continue
        gx = unit[i, 0, 0] + unit[i, 1, 0] + unit[i, 2, 0]
        gy = unit[i, 0, 1] + unit[i, 1, 1] + unit[i, 2, 1]
        gz = unit[i, 0, 2] + unit[i, 1, 2] + unit[i, 2, 2]
        glen = np.sqrt(gx * gx + gy * gy + gz * gz)
        for k in range(3):
            if not (unit[i, k, 0] * gx + unit[i, k, 1] * gy + unit[i, k, 2] * gz > pointed_tol * glen):
                bad[i] = True
    return unit, bad


@njit(cache=True, error_model="numpy")
def bounding_spheres(vertices, faces, margin):
    """Centroid (F, 3) and largest centroid-corner distance (F,) times ``1 + margin``."""
    n = faces.shape[0]
    centers = np.empty((n, 3))
    radii = np.empty(n)
    for i in range(n):
        a, b, c = faces[i, 0], faces[i, 1], faces[i, 2]
        for k in range(3):
            centers[i, k] = (vertices[a, k] + vertices[b, k] + vertices[c, k]) / 3.0
        r = 0.0
        for v in (a, b, c):
            dx = vertices[v, 0] - centers[i, 0]
            dy = vertices[v, 1] - centers[i, 1]
            dz = vertices[v, 2] - centers[i, 2]
            r = max(r, np.sqrt(dx * dx + dy * dy + dz * dz))
        radii[i] = r * (1 + margin)
    return centers, radii
