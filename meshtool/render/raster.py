"""The compiled z-buffer rasterizer: coverage as face id + perspective-correct barycentrics.

Rules (D3D / Vulkan conventions):

- Pixel ``(i, j)`` (row i, column j; y down) is sampled at its centre ``(j + 0.5, i + 0.5)``.
- Top-left fill rule: a centre exactly on an edge belongs to the triangle for which that edge
  is a top edge (horizontal, triangle below it) or a left edge, so a pixel on an edge shared
  by two triangles is drawn exactly once. Edge functions are evaluated with the two end
  points in a canonical order, so the two triangles of a shared edge see exactly opposite
  values (no cracks, no double hits from rounding).
- Both windings are drawn (no back-face culling). The nearest fragment wins; on equal depth
  the face with the lower index wins.
- Barycentrics are perspective-correct: ``l_k = (b_k / w_k) / sum_j (b_j / w_j)`` with
  ``b`` the screen-space weights; depth is interpolated with ``b`` (it is affine in screen).

The screen is split into horizontal bands, one per thread; every band walks all faces in
order, so the result does not depend on the number of threads.
"""

from __future__ import annotations

import numpy as np
from meshtool.kernels import jit as _jit_config  # noqa: F401  (threading layer)
from numba import njit, prange, get_num_threads

__all__ = ["rasterize", "project_vertices", "bounding_sphere", "readonly"]


@njit(cache=True)
def _edge(ax, ay, bx, by, px, py):
    # canonical order of the end points: E(a, b, p) == -E(b, a, p) bit for bit
    if ax < bx or (ax == bx and ay < by):
        return (bx - ax) * (py - ay) - (by - ay) * (px - ax)
    return -((ax - bx) * (py - by) - (ay - by) * (px - bx))


@njit(cache=True)
def _top_left(ax, ay, bx, by):
    dy = by - ay
    return dy < 0.0 or (dy == 0.0 and bx - ax > 0.0)


@njit(cache=True, parallel=True)
def _raster(screen, visible, faces, width, height, n_bands, face_id, bary, depth):
    n_faces = faces.shape[0]
    for band in prange(n_bands):
        y_lo = band * height // n_bands
        y_hi = (band + 1) * height // n_bands
        for f in range(n_faces):
            i0 = faces[f, 0]
            i1 = faces[f, 1]
            i2 = faces[f, 2]
            if not (visible[i0] and visible[i1] and visible[i2]):
                continue
            x0 = screen[i0, 0]
            y0 = screen[i0, 1]
            x1 = screen[i1, 0]
            y1 = screen[i1, 1]
            x2 = screen[i2, 0]
            y2 = screen[i2, 1]
            ymin = min(y0, y1, y2)
            ymax = max(y0, y1, y2)
            r_lo = max(int(np.ceil(ymin - 0.5)), y_lo)
            r_hi = min(int(np.floor(ymax - 0.5)), y_hi - 1)
            if r_lo > r_hi:
                continue
            xmin = min(x0, x1, x2)
            xmax = max(x0, x1, x2)
            c_lo = max(int(np.ceil(xmin - 0.5)), 0)
            c_hi = min(int(np.floor(xmax - 0.5)), width - 1)
            if c_lo > c_hi:
                continue
            area = _edge(x0, y0, x1, y1, x2, y2)
            if area == 0.0 or not np.isfinite(area):
                continue
            # corners in positive orientation: (a, b, c) = (0, 1, 2) or (0, 2, 1)
            ka = 0
            kb = 1
            kc = 2
            ax = x0
            ay = y0
            bx = x1
            by = y1
            cx = x2
            cy = y2
            if area < 0.0:
                kb = 2
                kc = 1
                bx = x2
                by = y2
                cx = x1
                cy = y1
            tl_a = _top_left(bx, by, cx, cy)   # edge b -> c, opposite a
            tl_b = _top_left(cx, cy, ax, ay)   # edge c -> a
            tl_c = _top_left(ax, ay, bx, by)   # edge a -> b
            ia = faces[f, ka]
            ib = faces[f, kb]
            ic = faces[f, kc]
            za = screen[ia, 2]
            zb = screen[ib, 2]
            zc = screen[ic, 2]
            qa = screen[ia, 3]
            qb = screen[ib, 3]
            qc = screen[ic, 3]
            for r in range(r_lo, r_hi + 1):
                py = r + 0.5
                for col in range(c_lo, c_hi + 1):
                    px = col + 0.5
                    wa = _edge(bx, by, cx, cy, px, py)
                    if wa < 0.0 or (wa == 0.0 and not tl_a):
                        continue
                    wb = _edge(cx, cy, ax, ay, px, py)
                    if wb < 0.0 or (wb == 0.0 and not tl_b):
                        continue
                    wc = _edge(ax, ay, bx, by, px, py)
                    if wc < 0.0 or (wc == 0.0 and not tl_c):
                        continue
                    s = wa + wb + wc
                    ba = wa / s
                    bb = wb / s
                    bc = wc / s
                    z = ba * za + bb * zb + bc * zc
                    if not (z < depth[r, col]) or z > 1.0:
                        continue
                    depth[r, col] = z
                    face_id[r, col] = f
                    pa = ba * qa
                    pb = bb * qb
                    pc = bc * qc
                    q = pa + pb + pc
                    bary[r, col, ka] = pa / q
                    bary[r, col, kb] = pb / q
                    bary[r, col, kc] = pc / q


@njit(cache=True)
def project_vertices(v, eye, right, up, fwd, ortho, sx_scale, sy_scale, z_a, z_b, near, width,
                     height, screen, visible):
    """Fill screen (V, 4) = (x px, y px, z ndc, 1/w) and visible (V,) for one camera.

    Eye coordinates ``xe = (v - eye).right``, ``ye = .up``, ``ze = .fwd``. Orthographic:
    ``x = (xe sx_scale + 1) W / 2``, ``y = (1 - ye sy_scale) H / 2``, ``z = z_a + z_b ze``.
    Perspective: the same with ``xe / ze``, ``ye / ze`` and ``z = z_a + z_b / ze``, ``1/w = 1/ze``.
    One thread: memory bound, it was no faster on two (12 vs 17 ms for 655k vertices) and
    the parallel version took a second longer to compile.
    """
    for i in range(v.shape[0]):
        rx = v[i, 0] - eye[0]
        ry = v[i, 1] - eye[1]
        rz = v[i, 2] - eye[2]
        xe = rx * right[0] + ry * right[1] + rz * right[2]
        ye = rx * up[0] + ry * up[1] + rz * up[2]
        ze = rx * fwd[0] + ry * fwd[1] + rz * fwd[2]
        if ortho:
            screen[i, 0] = (xe * sx_scale + 1.0) * (width / 2)
            screen[i, 1] = (1.0 - ye * sy_scale) * (height / 2)
            screen[i, 2] = z_a + z_b * ze
            screen[i, 3] = 1.0
            visible[i] = np.isfinite(xe) and np.isfinite(ye) and np.isfinite(ze)
        else:
            vis = ze > near and np.isfinite(xe) and np.isfinite(ye) and ze < np.inf
            visible[i] = vis
            if not vis:
                ze = 1.0
            screen[i, 0] = (xe / ze * sx_scale + 1.0) * (width / 2)
            screen[i, 1] = (1.0 - ye / ze * sy_scale) * (height / 2)
            screen[i, 2] = z_a + z_b / ze
            screen[i, 3] = 1.0 / ze


@njit(cache=True)
def bounding_sphere(v):
    """Centre of the bounding box and the largest distance of a vertex from it.

    Non-finite vertices are ignored (their faces are not drawn).
    """
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for i in range(v.shape[0]):
        if not (np.isfinite(v[i, 0]) and np.isfinite(v[i, 1]) and np.isfinite(v[i, 2])):
            continue
        for k in range(3):
            lo[k] = min(lo[k], v[i, k])
            hi[k] = max(hi[k], v[i, k])
    c = (lo + hi) / 2
    r2 = 0.0
    for i in range(v.shape[0]):
        d = (v[i, 0] - c[0]) ** 2 + (v[i, 1] - c[1]) ** 2 + (v[i, 2] - c[2]) ** 2
        if d < np.inf:
            r2 = max(r2, d)
    return c, np.sqrt(r2)


def readonly(*arrays):
    """Read-only C-contiguous views: numba types a read-only array apart from a writable one,
    so inputs of either kind would each compile the whole kernel again (seconds, cold)."""
    out = []
    for a in arrays:
        v = np.ascontiguousarray(a).view()
        v.flags.writeable = False
        out.append(v)
    return out


def rasterize(screen, visible, faces, size, *, dtype=np.float32):
    """Rasterize once: which face covers each pixel centre, with its barycentric weights.

    Parameters
    ----------
    screen : (V, 4) float64
        Screen x, y (pixels), depth z in [-1, 1], 1/w (see :class:`~.camera.Projected`).
    visible : (V,) bool
        Vertices in front of the near plane.
    faces : (F, 3) int
    size : (W, H)
    dtype : float32 or float64
        Dtype of the stored barycentrics (computed in float64).

    Returns
    -------
    face_id : (H, W) int32, -1 where no face covers the pixel centre
    bary : (H, W, 3) dtype, perspective-correct weights of corners 0, 1, 2 of that face
    depth : (H, W) float64, +inf where empty
    """
    w, h = int(size[0]), int(size[1])
    face_id = np.full((h, w), -1, dtype=np.int32)
    bary = np.zeros((h, w, 3), dtype=dtype)
    depth = np.full((h, w), np.inf)
    n_bands = max(1, min(get_num_threads(), h))
    _raster(*readonly(np.asarray(screen, dtype=np.float64), visible,
                      np.asarray(faces, dtype=np.int64)), w, h, n_bands, face_id, bary, depth)
    return face_id, bary, depth
