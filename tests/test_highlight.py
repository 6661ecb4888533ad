"""The highlight kernels: closed form of max H.n over a face, and the varying-H bound.

Brute force: normalized interpolated normals sampled densely (a barycentric grid over the face,
and a dense sampling of the three great-circle arcs). The closed form must never be exceeded
by a sample and must be reached within the sampling resolution.
"""

from __future__ import annotations

import numpy as np
import pytest

from meshtool.kernels.criteria import face_bound
from meshtool.kernels.highlight import (face_bounding_spheres, face_half_vector_cone, face_max_hn,
                                        face_max_hn_cone, face_max_hn_source, face_point_cone)

K_GRID = 40          # barycentric subdivisions of the face
N_ARC = 2000         # samples per arc


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _bary_grid(k):
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    m = i + j <= k
    return np.stack([i[m], j[m], k - i[m] - j[m]], axis=1) / k      # (S, 3)


def _normal_triangles(rng, n, lo=-3.0, hi=-0.1):
    """n pointed spherical triangles of sizes 10^lo .. 10^hi rad around random centres."""
    c = _unit(rng.normal(size=(n, 3)))
    spread = 10 ** rng.uniform(lo, hi, n)
    cn = _unit(c[:, None, :] + spread[:, None, None] * rng.normal(size=(n, 3, 3)))
    return cn[face_bound(cn) < 0.5]


def _grid_max(cn, h, k=K_GRID):
    """max h.x over the grid of normalized interpolated normals, and the grid's resolution."""
    lam = _bary_grid(k)
    x = np.einsum("sc,fck->fsk", lam, cn)
    x = _unit(x)
    best = np.einsum("fsk,fk->fs", x, np.broadcast_to(h, (len(cn), 3))).max(axis=1)
    # every point of the face is within (max edge)/k of a grid point in R^3; normalization
    # expands distances by at most 2 / r (r = distance of the triangle from the origin)
    edge = np.max([np.linalg.norm(cn[:, i] - cn[:, j], axis=1) for i, j in ((0, 1), (0, 2), (1, 2))],
                  axis=0)
    r = 1 - face_bound(cn)
    return best, 2 * edge / (k * r)


def _arc_max(cn, h, n=N_ARC):
    """max h.x over dense slerp samples of the three arcs, and the angular half-spacing."""
    best = np.full(len(cn), -np.inf)
    res = np.zeros(len(cn))
    t = np.linspace(0, 1, n + 1)
    for i, j in ((0, 1), (0, 2), (1, 2)):
        a, b = cn[:, i], cn[:, j]
        th = np.arccos(np.clip(np.einsum("fk,fk->f", a, b), -1, 1))
        s = np.sin(th)
        s = np.where(s > 0, s, 1)
        w0 = np.sin((1 - t)[None, :] * th[:, None]) / s[:, None]
        w1 = np.sin(t[None, :] * th[:, None]) / s[:, None]
        x = w0[..., None] * a[:, None, :] + w1[..., None] * b[:, None, :]
        x = np.where((th > 1e-9)[:, None, None], x, a[:, None, :])
        best = np.maximum(best, np.einsum("fsk,fk->fs", x, np.broadcast_to(h, (len(cn), 3))).max(axis=1))
        res = np.maximum(res, th / (2 * n))
    return best, res


def _cases(rng, n):
    """Half vectors of five kinds against random normal triangles."""
    cn = _normal_triangles(rng, n)
    f = len(cn)
    lam = rng.dirichlet([1, 1, 1], size=f)
    inside = _unit(np.einsum("fc,fck->fk", lam, cn))
    # outside, near an edge: a point on edge (a, b) pushed away from c by a small angle
    w = rng.uniform(0.05, 0.95, f)
    q = _unit((1 - w)[:, None] * cn[:, 0] + w[:, None] * cn[:, 1])
    m = _unit(np.cross(cn[:, 0], cn[:, 1]))
    m = m * -np.sign(np.einsum("fk,fk->f", m, cn[:, 2]))[:, None]
    near_edge = _unit(q + (10 ** rng.uniform(-7, -1, f))[:, None] * m)
    near_vertex = _unit(cn[:, 0] + (10 ** rng.uniform(-7, -1, f))[:, None] * _unit(rng.normal(size=(f, 3))))
    antipodal = -inside
    uniform = _unit(rng.normal(size=(f, 3)))
    return cn, {"inside": inside, "near_edge": near_edge, "near_vertex": near_vertex,
                "antipodal": antipodal, "uniform": uniform}


@pytest.mark.parametrize("seed", [0, 1])
def test_closed_form_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    cn, kinds = _cases(rng, 700)
    assert len(cn) > 500
    for kind, h in kinds.items():
        val = face_max_hn(cn, h)
        grid, grid_res = _grid_max(cn, h)
        arcs, arc_res = _arc_max(cn, h)
        # never exceeded by any sampled normalized interpolated normal
        assert np.all(grid <= val + 1e-12), kind
        assert np.all(arcs <= val + 1e-12), kind
        # and reached within the sampling resolution
        assert np.all(val - grid <= grid_res + 1e-12), kind
        if kind == "inside":
            assert np.all(val == 1.0)
        else:
            # outside the cone the maximum is on the boundary: the dense arc samples reach it
            out = val < 1
            assert np.all(val[out] - arcs[out] <= arc_res[out] + 1e-12), kind
        if kind == "antipodal":
            # -H inside the cone: the best is a corner, and far below 1
            corners = np.einsum("fck,fk->fc", cn, h).max(axis=1)
            np.testing.assert_allclose(val, np.maximum(corners, arcs), atol=1e-12)


def test_hand_cases():
    octant = np.array([[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]])
    # H on the bisector of the arc x-y, tilted below it: best point is the arc midpoint
    h = _unit(np.array([1.0, 1.0, -0.5]))
    assert face_max_hn(octant, h)[0] == pytest.approx(np.sqrt(2) / 1.5, abs=1e-15)
    # H outside beyond a corner: the corner
    h = _unit(np.array([1.0, -0.2, -0.3]))
    assert face_max_hn(octant, h)[0] == pytest.approx(h[0], abs=1e-15)
    # H = a corner normal, and inside
    assert face_max_hn(octant, np.array([0, 0, 1.0]))[0] == 1.0
    assert face_max_hn(octant, _unit(np.array([1.0, 2.0, 3.0])))[0] == 1.0


def test_flat_and_nearly_flat_faces_are_not_made_brighter():
    rng = np.random.default_rng(5)
    n = _unit(rng.normal(size=(400, 3)))
    h = _unit(rng.normal(size=(400, 3)))
    flat = np.repeat(n[:, None, :], 3, axis=1)
    np.testing.assert_allclose(face_max_hn(flat, h), np.einsum("fk,fk->f", n, h), atol=1e-15)
    # normals that differ in the last bits: the inside sign test is noise there, the answer
    # must still be the corner value (not a spurious 1)
    noisy = _unit(flat + 1e-13 * rng.normal(size=flat.shape))
    far = np.einsum("fk,fk->f", n, h) < 0.99
    val = face_max_hn(noisy, h)
    corners = np.einsum("fck,fk->fc", noisy, h).max(axis=1)
    assert np.all(val >= corners - 1e-15)
    np.testing.assert_allclose(val[far], corners[far], atol=1e-9)


def test_invariances_and_lengths():
    rng = np.random.default_rng(7)
    cn, kinds = _cases(rng, 300)
    h = kinds["uniform"]
    val = face_max_hn(cn, h)
    for perm in ((1, 0, 2), (2, 1, 0), (1, 2, 0)):                  # winding flips and rotations
        np.testing.assert_allclose(face_max_hn(cn[:, perm], h), val, atol=1e-13)
    scaled = cn * rng.uniform(0.5, 2.0, size=(len(cn), 3, 1))     # lengths do not matter
    np.testing.assert_allclose(face_max_hn(scaled, h), val, atol=1e-13)
    # rotation invariance
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    np.testing.assert_allclose(face_max_hn(cn @ q.T, h @ q.T), val, atol=1e-13)
    # one H for all faces equals the same H given per face
    np.testing.assert_array_equal(face_max_hn(cn, h[0]), face_max_hn(cn, np.tile(h[0], (len(cn), 1))))


def test_undefined_faces_get_one():
    h = np.array([0, 0, -1.0])
    cn = np.array([
        [[1.0, 0, 0], [-1.0, 0, 0], [0, 0, 1.0]],       # antipodal corners: not a pointed cone
        [[0, 0, 1.0], [0, 0, 0], [0, 0, 1.0]],          # zero normal
        [[0, 0, 1.0], [np.nan, 0, 0], [0, 0, 1.0]],     # NaN
        [[1.0, 0, 0], [-0.5, 0.8660254037844386, 0], [-0.5, -0.8660254037844386, 0]],  # 0 inside
        [[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0]],        # a normal face for contrast
    ])
    np.testing.assert_array_equal(face_max_hn(cn, h), [1, 1, 1, 1, -1])


def test_cone_bound_reduces_to_the_closed_form():
    rng = np.random.default_rng(3)
    cn, kinds = _cases(rng, 200)
    h = kinds["uniform"]
    np.testing.assert_array_equal(face_max_hn_cone(cn, h, 0.0), face_max_hn(cn, h))
    # a half-angle of pi bounds nothing
    np.testing.assert_array_equal(face_max_hn_cone(cn, h, np.pi), np.ones(len(cn)))
    # monotone in the half-angle
    a = face_max_hn_cone(cn, h, 0.01)
    b = face_max_hn_cone(cn, h, 0.1)
    assert np.all(a >= face_max_hn(cn, h)) and np.all(b >= a)


def _random_cone_samples(rng, axis, half, n):
    """n unit vectors within angle ``half`` of ``axis`` (boundary included)."""
    t = _unit(np.cross(axis, rng.normal(size=(n, 3))))
    ang = half * np.sqrt(rng.uniform(0, 1, n))
    ang[: n // 4] = half                                   # a quarter exactly on the boundary
    return np.cos(ang)[:, None] * axis + np.sin(ang)[:, None] * t


def test_half_vector_cone_holds_every_half_vector():
    rng = np.random.default_rng(11)
    for _ in range(200):
        lc = _unit(rng.normal(size=3))
        vc = _unit(lc + rng.uniform(0.0, 1.8) * _unit(rng.normal(size=3)))
        dl, dv = rng.uniform(0, 0.5, 2) * (rng.uniform(size=2) < 0.8)
        axis, half = face_half_vector_cone(lc, dl, vc, dv)
        ls = _random_cone_samples(rng, lc, dl, 200)
        vs = _random_cone_samples(rng, vc, dv, 200)
        hs = _unit(ls + vs)
        ang = np.arctan2(np.linalg.norm(np.cross(hs, axis), axis=1), hs @ axis)
        assert np.all(ang <= half + 1e-12)


def _spatial_faces(rng, n):
    """Triangles in space with corner normals near their face normal (some strongly curved)."""
    c = rng.uniform(-1, 1, size=(n, 3))
    size = 10 ** rng.uniform(-2, -0.5, n)
    tri = c[:, None, :] + size[:, None, None] * rng.normal(size=(n, 3, 3))
    fn = _unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    spread = 10 ** rng.uniform(-2.5, -0.3, n)
    cn = _unit(fn[:, None, :] + spread[:, None, None] * rng.normal(size=(n, 3, 3)))
    keep = face_bound(cn) < 0.5
    return tri[keep], cn[keep]


@pytest.mark.parametrize("light_kind,camera_kind", [("point", "perspective"), ("point", "orthographic"),
                                                    ("directional", "perspective")])
def test_varying_h_bound_is_conservative(light_kind, camera_kind):
    rng = np.random.default_rng({"point": 1, "directional": 2}[light_kind] + len(camera_kind))
    tri, cn = _spatial_faces(rng, 300)
    f = len(tri)
    verts = tri.reshape(-1, 3)
    faces = np.arange(3 * f).reshape(f, 3)
    centers, radii = face_bounding_spheres(verts, faces)
    # lights and eyes close to the faces (a few face sizes away) and farther
    def near_points():
        return centers + (radii * 10 ** rng.uniform(0.05, 1.5, f))[:, None] * _unit(rng.normal(size=(f, 3)))
    lam = _bary_grid(12)
    pos = np.einsum("sc,fck->fsk", lam, tri)                         # positions on the face
    normals = _unit(np.einsum("sc,fck->fsk", lam, cn))               # normals of the face's T
    def source(near):
        """(cone axis, cone half-angle, unit vectors from the sampled positions) of a point
        near each face (near=True) or of one distant direction."""
        if near:
            point = near_points()
            axis, half = np.empty((f, 3)), np.empty(f)
            for i in range(f):
                a, h = face_point_cone(centers[i:i + 1], radii[i:i + 1], point[i])
                axis[i], half[i] = a[0], h[0]
            return axis, half, _unit(point[:, None, :] - pos)
        axis = np.broadcast_to(_unit(rng.normal(size=3)), (f, 3))
        return axis, 0.0, np.broadcast_to(axis[:, None, :], pos.shape)

    l_axis, l_half, lp = source(light_kind == "point")
    v_axis, v_half, vp = source(camera_kind == "perspective")
    h_axis, h_half = face_half_vector_cone(l_axis, l_half, v_axis, v_half)
    bound = face_max_hn_cone(cn, h_axis, h_half)
    with np.errstate(all="ignore"):
        hp = _unit(lp + vp)                                          # (F, S, 3) H at each position
    sampled = np.einsum("fpk,fsk->fps", hp, normals)
    sampled = np.where(np.isfinite(sampled), sampled, -np.inf).max(axis=(1, 2))
    assert np.all(sampled <= bound + 1e-12)
    # the bound is informative: not all ones
    assert np.mean(bound < 1) > 0.3


def test_point_cone_inside_the_sphere_bounds_nothing():
    verts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    c, r = face_bounding_spheres(verts, np.array([[0, 1, 2]]))
    np.testing.assert_allclose(c[0], [1 / 3, 1 / 3, 0])
    axis, half = face_point_cone(c, r, [0.3, 0.3, 0.1])
    assert half[0] == np.pi
    axis, half = face_point_cone(c, r, [1 / 3, 1 / 3, 10.0])
    np.testing.assert_allclose(axis[0], [0, 0, 1])
    assert half[0] == pytest.approx(np.arcsin(r[0] / 10.0), rel=1e-10)


def test_far_light_and_eye_approach_the_constant_case():
    rng = np.random.default_rng(13)
    tri, cn = _spatial_faces(rng, 200)
    f = len(tri)
    c, r = face_bounding_spheres(tri.reshape(-1, 3), np.arange(3 * f).reshape(f, 3))
    ld, vd = _unit(rng.normal(size=3)), _unit(rng.normal(size=3))
    la, lh = face_point_cone(c, r, 1e7 * ld)
    va, vh = face_point_cone(c, r, 1e7 * vd)
    ha, hh = face_half_vector_cone(la, lh, va, vh)
    far = face_max_hn_cone(cn, ha, hh)
    const = face_max_hn(cn, _unit(ld + vd))
    assert np.all(far >= const - 1e-6)
    np.testing.assert_allclose(far, const, atol=1e-5)


def test_tiny_faces_with_h_inside_reach_one():
    # |det(Na, Nb, Nc)| ~ size^2 is below INSIDE_TOL here: the arc maximum plus the solid-angle
    # term must still reach 1 (the cap around H inside the face has area <= the face's)
    rng = np.random.default_rng(17)
    cn = _normal_triangles(rng, 2000, lo=-8.0, hi=-7.0)
    det = np.abs(np.einsum("fk,fk->f", cn[:, 0], np.cross(cn[:, 1], cn[:, 2])))
    assert np.mean(det <= 1e-13) > 0.9
    lam = rng.dirichlet([1, 1, 1], size=len(cn))
    h = _unit(np.einsum("fc,fck->fk", lam, cn))
    val = face_max_hn(cn, h)
    assert np.all(val >= 1 - 1e-15)
    # and H outside stays below 1: the corner value, not a spurious 1
    far = _unit(rng.normal(size=(len(cn), 3)))
    corners = np.einsum("fck,fk->fc", cn, far).max(axis=1)
    np.testing.assert_allclose(face_max_hn(cn, far), corners, atol=1e-9)


def test_numba_kernel_matches_numpy_reference():
    pytest.importorskip("numba")
    rng = np.random.default_rng(23)
    cn, kinds = _cases(rng, 1500)
    tiny = _normal_triangles(rng, 300, lo=-8.0, hi=-7.0)
    odd = np.array([[[1.0, 0, 0], [-1.0, 0, 0], [0, 0, 1.0]], [[0, 0, 1.0], [0, 0, 0], [0, 0, 1.0]],
                    [[0, 0, 1.0], [np.nan, 0, 0], [0, 0, 1.0]]])
    allcn = np.concatenate([cn, tiny, odd])
    from meshtool.kernels.highlight import prepare_normals
    ua, ba = prepare_normals(allcn * 1.5, backend="numpy")
    ub, bb = prepare_normals(allcn * 1.5, backend="numba")
    np.testing.assert_array_equal(ba, bb)
    np.testing.assert_allclose(ub, ua, rtol=0, atol=1e-15)
    assert ba[-3:].all() and not ba[:-3].any()
    for h in list(kinds.values()) + [kinds["uniform"][0], np.array([0.0, 0.0, 1.0])]:
        hh = h if h.ndim == 1 else np.concatenate([h, _unit(rng.normal(size=(len(allcn) - len(h), 3)))])
        a = face_max_hn(allcn, hh, backend="numpy")
        b = face_max_hn(allcn, hh, backend="numba")
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-15)
        half = rng.uniform(0, 0.3, len(allcn)) * (rng.uniform(size=len(allcn)) < 0.7)
        a = face_max_hn_cone(allcn, hh, half, backend="numpy")
        b = face_max_hn_cone(allcn, hh, half, backend="numba")
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-13)   # arccos near -1 amplifies ulps
        np.testing.assert_array_equal(face_max_hn_cone(allcn, hh, 0.0, backend="numba"),
                                      face_max_hn(allcn, hh, backend="numba"))



@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_fused_light_and_viewer_bound_is_conservative(backend):
    if backend == "numba":
        pytest.importorskip("numba")
    rng = np.random.default_rng(29)
    tri, cn = _spatial_faces(rng, 400)
    f = len(tri)
    c, r = face_bounding_spheres(tri.reshape(-1, 3), np.arange(3 * f).reshape(f, 3))
    lam = _bary_grid(12)
    pos = np.einsum("sc,fck->fsk", lam, tri)
    normals = _unit(np.einsum("sc,fck->fsk", lam, cn))
    light, eye = np.array([0.4, 1.3, 0.2]), np.array([-0.3, 0.2, 1.4])     # among the faces
    ldir, vdir = _unit(np.array([0.3, 1.0, 0.2])), _unit(np.array([-0.5, 0.1, 1.0]))
    for lp, ep in ((True, True), (True, False), (False, True), (False, False)):
        lv, ev = (light if lp else ldir), (eye if ep else vdir)
        bound = face_max_hn_source(cn, c, r, lv, lp, ev, ep, backend=backend)
        with np.errstate(all="ignore"):
            l = _unit(lv - pos) if lp else np.broadcast_to(lv, pos.shape)
            v = _unit(ev - pos) if ep else np.broadcast_to(ev, pos.shape)
            hp = _unit(l + v)
        sampled = np.einsum("fpk,fsk->fps", hp, normals)
        sampled = np.where(np.isfinite(sampled), sampled, -np.inf).max(axis=(1, 2))
        assert np.all(sampled <= bound + 1e-12), (lp, ep)
        assert np.mean(bound < 1) > 0.3
        if not lp and not ep:          # both constant: exactly the closed form
            np.testing.assert_allclose(bound, face_max_hn(cn, _unit(lv + ev)), atol=1e-15)
        if backend == "numba":
            ref = face_max_hn_source(cn, c, r, lv, lp, ev, ep, backend="numpy")
            np.testing.assert_allclose(bound, ref, rtol=0, atol=1e-13)


def test_bounding_spheres_backends_agree_and_contain_the_corners():
    pytest.importorskip("numba")
    rng = np.random.default_rng(31)
    v = rng.normal(size=(500, 3)) * 10 ** rng.uniform(-3, 3, size=(500, 1))
    f = rng.integers(0, 500, size=(2000, 3))
    ca, ra = face_bounding_spheres(v, f, backend="numpy")
    cb, rb = face_bounding_spheres(v, f, backend="numba")
    np.testing.assert_allclose(cb, ca, rtol=1e-15, atol=0)
    np.testing.assert_allclose(rb, ra, rtol=1e-15, atol=0)
    for c, r in ((ca, ra), (cb, rb)):
        d = np.linalg.norm(v[f] - c[:, None, :], axis=2).max(axis=1)
        assert np.all(d <= r)
