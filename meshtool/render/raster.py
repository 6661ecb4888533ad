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

Cold start (docs/numerics.md): while a kernel is not compiled (neither in memory nor in
numba's disk cache) and its input is small (:func:`meshtool.kernels.jit.cold`), a numpy
stand-in gives the same numbers bit for bit instead of compiling: :func:`_raster_numpy`
(size measure: the (pixel, face) pairs the rasterizer tests, :func:`candidate_pairs`),
:func:`project_vertices_numpy` and :func:`bounding_sphere_numpy` (vertices).
"""

from __future__ import annotations

import numpy as np
from meshtool.kernels import jit
from numba import njit, prange, get_num_threads

__all__ = ["rasterize", "project_vertices", "bounding_sphere", "readonly", "sphere",
           "project_into", "candidate_pairs", "project_vertices_numpy", "bounding_sphere_numpy"]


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


# ----------------------------------------------------------------------------- stand-ins
# numpy versions of the kernels above for a cold start, bit for bit: the same operations in
# the same order (no FMA: numba compiles without fastmath), numba's ``min``/``max`` (the first
# of equal values is kept), float to int casts as the compiled code's (x86: out of range and
# NaN give the lowest int64, as numpy's casts do).


def _first_min(a, b):
    """numba's ``min(a, b)``: ``b if b < a else a``."""
    return np.where(b < a, b, a)


def _first_max(a, b):
    """numba's ``max(a, b)``: ``b if b > a else a``."""
    return np.where(b > a, b, a)


def bounding_sphere_numpy(v):
    """Stand-in of :func:`bounding_sphere` (same numbers bit for bit)."""
    v = np.asarray(v, dtype=np.float64)
    fin = v[np.isfinite(v).all(axis=1)]
    if len(fin):
        # numba keeps the first of equal values (``min(lo, x)``: x only where x < lo), so a
        # zero bound takes the sign of the column's first zero: argmin/argmax pick the first
        cols = np.arange(3)
        lo = fin[np.argmin(fin, axis=0), cols]
        hi = fin[np.argmax(fin, axis=0), cols]
    else:
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
    with np.errstate(all="ignore"):
        c = (lo + hi) / 2
        d = (v[:, 0] - c[0]) ** 2 + (v[:, 1] - c[1]) ** 2 + (v[:, 2] - c[2]) ** 2
    d = d[d < np.inf]
    r2 = float(d.max()) if len(d) else 0.0
    return c, np.sqrt(r2)


def project_vertices_numpy(v, eye, right, up, fwd, ortho, sx_scale, sy_scale, z_a, z_b, near,
                           width, height, screen, visible):
    """Stand-in of :func:`project_vertices` (same numbers bit for bit)."""
    sx_scale, sy_scale, z_a, z_b, near = (np.float64(x) for x in (sx_scale, sy_scale, z_a, z_b,
                                                                   near))
    hw, hh = np.float64(width / 2), np.float64(height / 2)
    with np.errstate(all="ignore"):
        rx = v[:, 0] - eye[0]
        ry = v[:, 1] - eye[1]
        rz = v[:, 2] - eye[2]
        xe = rx * right[0] + ry * right[1] + rz * right[2]
        ye = rx * up[0] + ry * up[1] + rz * up[2]
        ze = rx * fwd[0] + ry * fwd[1] + rz * fwd[2]
        if ortho:
            screen[:, 0] = (xe * sx_scale + 1.0) * hw
            screen[:, 1] = (1.0 - ye * sy_scale) * hh
            screen[:, 2] = z_a + z_b * ze
            screen[:, 3] = 1.0
            visible[:] = np.isfinite(xe) & np.isfinite(ye) & np.isfinite(ze)
        else:
            vis = (ze > near) & np.isfinite(xe) & np.isfinite(ye) & (ze < np.inf)
            visible[:] = vis
            ze = np.where(vis, ze, 1.0)
            screen[:, 0] = (xe / ze * sx_scale + 1.0) * hw
            screen[:, 1] = (1.0 - ye / ze * sy_scale) * hh
            screen[:, 2] = z_a + z_b / ze
            screen[:, 3] = 1.0 / ze


def sphere(v):
    """:func:`bounding_sphere` of (V, 3) float64 read-only ``v``, or its stand-in while the
    kernel is not compiled and ``v`` has fewer than ``jit.COLD_FACES`` rows."""
    return jit.call(len(v), bounding_sphere, bounding_sphere_numpy, v)


def project_into(*args):
    """:func:`project_vertices` (same arguments), or its stand-in while the kernel is not
    compiled and there are fewer than ``jit.COLD_FACES`` vertices."""
    return jit.call(len(args[0]), project_vertices, project_vertices_numpy, *args)


def _edges(px, py, qx, qy):
    """Per face and edge p -> q, what :func:`_edge` evaluates for it: the canonical first end
    point ``(ux, uy)``, the differences ``(dx, dy)`` to the other one, and whether the result
    is negated (``(px, py)`` is not the first)."""
    first = (px < qx) | ((px == qx) & (py < qy))
    ux = np.where(first, px, qx)
    uy = np.where(first, py, qy)
    dx = np.where(first, qx - px, px - qx)
    dy = np.where(first, qy - py, py - qy)
    return ux, uy, dx, dy, ~first


def _edge_at(e, f, px, py):
    """:func:`_edge` of edge ``e`` (from :func:`_edges`) of faces ``f`` at pixel centres."""
    ux, uy, dx, dy, neg = (a[f] for a in e)
    w = dx * (py - uy) - dy * (px - ux)
    return np.where(neg, -w, w)


def _top_left_np(ax, ay, bx, by):
    dy = by - ay
    return (dy < 0.0) | ((dy == 0.0) & (bx - ax > 0.0))


def _face_setup(screen, visible, faces, width, height):
    """Per face: what :func:`_raster` computes before its pixel loop, for the faces it draws
    (the others dropped), and the number of pixel centres in each one's clipped box."""
    i0, i1, i2 = faces[:, 0], faces[:, 1], faces[:, 2]
    with np.errstate(all="ignore"):
        x0, y0 = screen[i0, 0], screen[i0, 1]
        x1, y1 = screen[i1, 0], screen[i1, 1]
        x2, y2 = screen[i2, 0], screen[i2, 1]
        ymin = _first_min(_first_min(y0, y1), y2)
        ymax = _first_max(_first_max(y0, y1), y2)
        xmin = _first_min(_first_min(x0, x1), x2)
        xmax = _first_max(_first_max(x0, x1), x2)
        r_lo = np.maximum(np.ceil(ymin - 0.5).astype(np.int64), 0)
        r_hi = np.minimum(np.floor(ymax - 0.5).astype(np.int64), height - 1)
        c_lo = np.maximum(np.ceil(xmin - 0.5).astype(np.int64), 0)
        c_hi = np.minimum(np.floor(xmax - 0.5).astype(np.int64), width - 1)
        e = _edges(x0, y0, x1, y1)
        area = _edge_at(e, slice(None), x2, y2)
    keep = (visible[i0] & visible[i1] & visible[i2] & (r_lo <= r_hi) & (c_lo <= c_hi)
            & (area != 0.0) & np.isfinite(area))
    f = np.flatnonzero(keep)
    neg = area[f] < 0.0          # corners in positive orientation: (0, 1, 2) or (0, 2, 1)
    ax, ay = x0[f], y0[f]
    bx, by = np.where(neg, x2[f], x1[f]), np.where(neg, y2[f], y1[f])
    cx, cy = np.where(neg, x1[f], x2[f]), np.where(neg, y1[f], y2[f])
    kb = np.where(neg, 2, 1)
    kc = 3 - kb
    ib = faces[f, 1:][np.arange(len(f)), kb - 1]
    ic = faces[f, 1:][np.arange(len(f)), kc - 1]
    ia = faces[f, 0]
    n_rows = r_hi[f] - r_lo[f] + 1
    n_cols = c_hi[f] - c_lo[f] + 1
    return {
        "face": f, "r_lo": r_lo[f], "c_lo": c_lo[f], "n_cols": n_cols,
        "count": n_rows * n_cols, "kb": kb, "kc": kc,
        "ea": _edges(bx, by, cx, cy), "eb": _edges(cx, cy, ax, ay), "ec": _edges(ax, ay, bx, by),
        "tla": _top_left_np(bx, by, cx, cy), "tlb": _top_left_np(cx, cy, ax, ay),
        "tlc": _top_left_np(ax, ay, bx, by),
        "z": (screen[ia, 2], screen[ib, 2], screen[ic, 2]),
        "q": (screen[ia, 3], screen[ib, 3], screen[ic, 3]),
    }


def candidate_pairs(screen, visible, faces, width, height) -> int:
    """The (pixel, face) pairs :func:`_raster` tests: the pixel centres in the clipped
    bounding boxes of the faces it draws (the size measure of its stand-in's work)."""
    return int(_face_setup(screen, visible, faces, width, height)["count"].sum())


#: The rasterizer's stand-in runs (cold) while it tests fewer than this many (pixel, face)
#: pairs per ``jit.COLD_FACES`` (1.6M pairs: ~0.7 s of numpy here, 0.44 us a pair, against
#: ~1.1 s to compile :func:`_raster`; a 20k-face mesh at 512 x 512 tests 0.52M).
RASTER_PAIRS_PER_FACE = 4

#: Candidate (pixel, face) pairs per step of :func:`_raster_numpy` (bounds its memory, about
#: 200 bytes per pair).
RASTER_CHUNK = 1 << 20


def _raster_numpy(screen, visible, faces, width, height, n_bands, face_id, bary, depth,
                  setup=None):
    """Stand-in of :func:`_raster` (same outputs bit for bit).

    Every (pixel, face) pair of the faces' clipped pixel boxes is tested with the kernel's
    edge functions, fill rule and depth; of the fragments that pass (``z`` finite or -inf,
    not above 1), each pixel keeps the nearest, the lowest face index on equal depth, as the
    kernel's face loop does (``z < depth`` strictly, in face order). The pairs are taken in
    face order, :data:`RASTER_CHUNK` at a time, each step's winners replacing the earlier
    ones only where strictly nearer. ``n_bands`` does not change the result.
    """
    s = _face_setup(screen, visible, faces, width, height) if setup is None else setup
    count = s["count"]
    end = np.cumsum(count)
    start = end - count
    total = int(end[-1]) if len(end) else 0
    depth_flat = depth.reshape(-1)
    fid_flat = face_id.reshape(-1)
    bary_flat = bary.reshape(-1, 3)
    for k0 in range(0, total, RASTER_CHUNK):
        k = np.arange(k0, min(k0 + RASTER_CHUNK, total), dtype=np.int64)
        j = np.searchsorted(end, k, side="right")          # which face, in face order
        local = k - start[j]
        n_cols = s["n_cols"][j]
        r = s["r_lo"][j] + local // n_cols
        c = s["c_lo"][j] + local % n_cols
        px = c + 0.5
        py = r + 0.5
        with np.errstate(all="ignore"):
            wa = _edge_at(s["ea"], j, px, py)
            wb = _edge_at(s["eb"], j, px, py)
            wc = _edge_at(s["ec"], j, px, py)
            inside = (~((wa < 0.0) | ((wa == 0.0) & ~s["tla"][j]))
                      & ~((wb < 0.0) | ((wb == 0.0) & ~s["tlb"][j]))
                      & ~((wc < 0.0) | ((wc == 0.0) & ~s["tlc"][j])))
            j, r, c, wa, wb, wc = (a[inside] for a in (j, r, c, wa, wb, wc))
            sw = wa + wb + wc
            ba = wa / sw
            bb = wb / sw
            bc = wc / sw
            za, zb, zc = (z[j] for z in s["z"])
            z = ba * za + bb * zb + bc * zc
        ok = (z < np.inf) & ~(z > 1.0)
        j, r, c, ba, bb, bc, z = (a[ok] for a in (j, r, c, ba, bb, bc, z))
        pix = r * width + c
        # per pixel the nearest fragment, on equal depth the first face (j is in face order;
        # lexsort is stable and treats -0.0 and 0.0 as equal, as ``<`` does)
        order = np.lexsort((j, z, pix))
        pix_s = pix[order]
        first = np.ones(len(order), dtype=bool)
        first[1:] = pix_s[1:] != pix_s[:-1]
        win = order[first]
        win = win[z[win] < depth_flat[pix[win]]]
        if not len(win):
            continue
        p, jw = pix[win], j[win]
        depth_flat[p] = z[win]
        fid_flat[p] = s["face"][jw]
        qa, qb, qc = (q[jw] for q in s["q"])
        with np.errstate(all="ignore"):
            pa = ba[win] * qa
            pb = bb[win] * qb
            pc = bc[win] * qc
            q = pa + pb + pc
            bary_flat[p, 0] = pa / q
            bary_flat[p, s["kb"][jw]] = pb / q
            bary_flat[p, s["kc"][jw]] = pc / q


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
    args = (*readonly(np.asarray(screen, dtype=np.float64), np.asarray(visible, dtype=bool),
                      np.asarray(faces, dtype=np.int64)), w, h, n_bands, face_id, bary, depth)
    if 0 < len(faces) and 0 < jit.COLD_FACES and not jit.is_ready(_raster, *args):
        # cold: the stand-in while its work, the pairs it tests, is small enough
        setup = _face_setup(*args[:5])
        if int(setup["count"].sum()) < RASTER_PAIRS_PER_FACE * jit.COLD_FACES:
            _raster_numpy(*args, setup=setup)
            return face_id, bary, depth
    _raster(*args)
    return face_id, bary, depth
