"""The shading simulator: coverage rules, analytic shading, bit-identity, float64 reference,
and the check that matters (measured diffuse error of skipping <= bound)."""

from __future__ import annotations

import numpy as np
import pytest

from meshtool.errors import BadParameterError
from meshtool.mesh import Mesh
from meshtool.render import render_views, rasterize_mesh
from meshtool.render.camera import fit_camera, project
from meshtool.scene import Camera, DirectionalLight, Material, PointLight, Scene

from conftest import SHARED_MESHES


def _mesh(vertices, faces, corner_normals=None):
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if corner_normals is None:
        corner_normals = np.tile([0.0, 0.0, 1.0], (len(f), 3, 1))
    return Mesh(vertices=v, faces=f, corner_normals=np.asarray(corner_normals, np.float64))


# Orthographic camera on +z looking down, ortho_height 8 on an 8x8 image: world (X, Y) maps to
# screen (X + 4, 4 - Y), one world unit per pixel.
TOP = Camera(position=(0, 0, 10), target=(0, 0, 0), up=(0, 1, 0), projection="orthographic",
             ortho_height=8.0)


def _world(sx, sy):
    return [sx - 4.0, 4.0 - sy, 0.0]


def _coverage(vertices_screen, faces):
    m = _mesh([_world(*p) for p in vertices_screen], faces)
    face_id, _, _, _, _ = rasterize_mesh(m, camera=TOP, size=(8, 8))
    return face_id


# Screen-space triangle (0.5, 0.5), (6.5, 0.5), (0.5, 6.5):
#
#   col: 0 1 2 3 4 5 6 7
#   row0 # # # # # # . .     top edge y = 0.5 runs through the centres of row 0: drawn
#   row1 # # # # # . . .     left edge x = 0.5 through the centres of col 0: drawn
#   row2 # # # # . . . .     hypotenuse x + y = 7 through centres with i + j = 6: NOT drawn
#   row3 # # # . . . . .     (a bottom-right edge)
#   row4 # # . . . . . .
#   row5 # . . . . . . .
#   row6 . . . . . . . .
#   row7 . . . . . . . .
TRI = [(0.5, 0.5), (6.5, 0.5), (0.5, 6.5)]


def test_single_triangle_covers_expected_pixels():
    i, j = np.mgrid[0:8, 0:8]
    expected = (i + j <= 5)
    for faces in ([[0, 1, 2]], [[0, 2, 1]], [[1, 2, 0]]):   # both windings, rotated corners
        face_id = _coverage(TRI, faces)
        np.testing.assert_array_equal(face_id >= 0, expected)
    assert expected.sum() == 21


def test_shared_edge_pixels_drawn_exactly_once():
    # the square (0.5..6.5)^2 split along the diagonal through pixel centres
    pts = TRI + [(6.5, 6.5)]
    count = np.zeros((8, 8), int)
    for face in ([0, 1, 2], [1, 3, 2]):
        count += _coverage(pts, [face]) >= 0
    i, j = np.mgrid[0:8, 0:8]
    np.testing.assert_array_equal(count, ((i <= 5) & (j <= 5)).astype(int))
    both = _coverage(pts, [[0, 1, 2], [1, 3, 2]])
    np.testing.assert_array_equal(both[(i <= 5) & (j <= 5)] >= 0, True)
    np.testing.assert_array_equal(both[(i + j <= 5)], 0)
    np.testing.assert_array_equal(both[(i <= 5) & (j <= 5) & (i + j >= 6)], 1)


def test_pixel_centre_not_corner():
    # a triangle covering the corner area of pixel (0,0) but not its centre draws nothing
    assert (_coverage([(0.0, 0.0), (0.45, 0.0), (0.0, 0.45)], [[0, 1, 2]]) < 0).all()
    assert (_coverage([(0.0, 0.0), (0.55, 0.0), (0.0, 0.55)], [[0, 1, 2]]) < 0).all()
    cov = _coverage([(0.0, 0.0), (1.2, 0.0), (0.0, 1.2)], [[0, 1, 2]])
    assert (cov >= 0).sum() == 1 and cov[0, 0] == 0


def test_plane_facing_light_gives_analytic_phong():
    kd, ks, n, amb = 0.6, 0.3, 16.0, 0.1
    ldir = np.array([0.0, 0.6, 0.8])                       # toward the light
    scene = Scene(lights=(DirectionalLight(direction=-ldir, intensity=0.9),), cameras=(TOP,),
                  default_material=Material(kd=kd, ks=ks, shininess=n), ambient=amb)
    m = _mesh([[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], [[0, 1, 2], [0, 2, 3]])
    h = ldir + [0, 0, 1]
    h /= np.linalg.norm(h)
    expected = amb * kd + 0.9 * (kd * 0.8 + ks * h[2] ** n)
    for dtype, tol in ((np.float64, 1e-13), (np.float32, 1e-6)):
        rr = render_views(m, scene=scene, size=(8, 8), methods=("exact", "none", "taylor"),
                          dtype=dtype)
        cov = rr.covered
        assert cov.sum() == 36
        for meth in ("exact", "none", "taylor"):
            np.testing.assert_allclose(rr.intensity[meth][cov], expected, rtol=tol, atol=0)
    assert rr.terms["specular"] and rr.terms["directional_lights"] == 1


def test_point_light_on_plane_analytic():
    # point light straight above pixel centre world (0.5, 0.5, 0) at height 2
    scene = Scene(lights=(PointLight(position=(0.5, 0.5, 2.0)),), cameras=(TOP,), ambient=0.0,
                  default_material=Material(kd=1.0))
    m = _mesh([[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], [[0, 1, 2], [0, 2, 3]])
    rr = render_views(m, scene=scene, size=(8, 8), methods=("exact",), dtype=np.float64)
    i, j = np.nonzero(rr.covered)
    x = j + 0.5 - 4
    y = 4 - (i + 0.5)
    d = np.sqrt((x - 0.5) ** 2 + (y - 0.5) ** 2 + 4.0)
    np.testing.assert_allclose(rr.intensity["exact"][i, j], 2.0 / d, rtol=1e-12)


def _sphere(level=2, seed=None, jitter=0.0):
    import trimesh
    s = trimesh.creation.icosphere(subdivisions=level)
    v = np.array(s.vertices)
    f = np.array(s.faces)
    vn = v / np.linalg.norm(v, axis=1, keepdims=True)
    cn = vn[f]
    if seed is not None:
        rng = np.random.default_rng(seed)
        v = v * (1 + 0.05 * rng.standard_normal((len(v), 1)))
        cn = cn + jitter * rng.standard_normal(cn.shape)
        cn /= np.linalg.norm(cn, axis=2, keepdims=True)
    return _mesh(v, f, cn)


ALL = ("exact", "rsqrt", "taylor", "newton", "slerp", "none", "adaptive")


def test_two_renders_bit_identical():
    m = _sphere(2, seed=1, jitter=0.05)
    scene = Scene(lights=(DirectionalLight(direction=(-0.3, -0.5, -1.0)),
                          PointLight(position=(2.0, 1.0, 3.0), intensity=0.5)),
                  default_material=Material(kd=0.7, ks=0.3, shininess=32.0))
    a = render_views(m, scene=scene, size=(48, 40), methods=ALL)
    b = render_views(m, scene=scene, size=(48, 40), methods=ALL)
    for k in a.images:
        assert a.images[k].dtype == np.uint8 and a.images[k].shape == (40, 48, 3)
        np.testing.assert_array_equal(a.images[k], b.images[k])
    for k in a.intensity:
        assert a.intensity[k].tobytes() == b.intensity[k].tobytes()
    assert a.face_id.tobytes() == b.face_id.tobytes()


def _ray_cast_reference(m, cam, size, scene):
    """Independent float64 per-pixel computation: cast a ray through each pixel centre."""
    w, h = size
    f = cam.target - cam.position
    f = f / np.linalg.norm(f)
    s = np.cross(f, cam.up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    t = np.tan(np.radians(cam.fov_deg) / 2)
    jj, ii = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    xn = 2 * jj / w - 1
    yn = 1 - 2 * ii / h
    d = f + (xn * t * w / h)[..., None] * s + (yn * t)[..., None] * u     # (H, W, 3)
    d = d.reshape(-1, 3)
    o = cam.position
    tri = m.vertices[m.faces]                                             # (F, 3, 3)
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    p = np.cross(d[:, None, :], e2[None])                                  # (P, F, 3)
    det = np.einsum("fk,pfk->pf", e1, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1 / det
        tv = o - tri[:, 0]
        bu = np.einsum("fk,pfk->pf", tv, p) * inv
        q = np.cross(tv, e1)
        bv = np.einsum("pk,fk->pf", d, q) * inv
        tt = np.einsum("fk,fk->f", e2, q)[None] * inv
    hit = (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (tt > 0) & np.isfinite(tt)
    tt = np.where(hit, tt, np.inf)
    fid = np.argmin(tt, axis=1)
    covered = np.isfinite(tt[np.arange(len(d)), fid])
    pix = np.nonzero(covered)[0]
    ff = fid[pix]
    l1 = bu[pix, ff]
    l2 = bv[pix, ff]
    l0 = 1 - l1 - l2
    lam = np.stack([l0, l1, l2], 1)
    n = np.einsum("pk,pkx->px", lam, m.corner_normals[ff])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    pos = o + tt[pix, ff][:, None] * d[pix]
    v = o - pos
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    mat = scene.default_material
    out = np.full(len(pix), scene.ambient * mat.kd)
    for light in scene.lights:
        if isinstance(light, DirectionalLight):
            L = np.broadcast_to(-light.direction / np.linalg.norm(light.direction), n.shape)
        else:
            L = light.position - pos
            L = L / np.linalg.norm(L, axis=1, keepdims=True)
        nl = np.einsum("px,px->p", n, L)
        hv = L + v
        hv /= np.linalg.norm(hv, axis=1, keepdims=True)
        nh = np.einsum("px,px->p", n, hv)
        out += light.intensity * (mat.kd * np.maximum(nl, 0) + mat.ks * np.maximum(nh, 0) ** mat.shininess)
    face_id = np.full(w * h, -1)
    face_id[pix] = ff
    img = np.zeros(w * h)
    img[pix] = out
    edge = np.full(w * h, np.inf)
    edge[pix] = lam.min(axis=1)
    return face_id.reshape(h, w), img.reshape(h, w), edge.reshape(h, w)


def test_exact_matches_independent_float64_ray_cast():
    m = _sphere(1, seed=3, jitter=0.1)
    scene = Scene(lights=(DirectionalLight(direction=(-0.3, -0.5, -1.0), intensity=0.7),
                          PointLight(position=(2.0, 1.0, 3.0), intensity=0.5)),
                  default_material=Material(kd=0.7, ks=0.3, shininess=20.0), ambient=0.1)
    size = (40, 32)
    cam = fit_camera(m.vertices, size=size)
    fid_ref, img_ref, edge = _ray_cast_reference(m, cam, size, scene)
    for dtype, tol in ((np.float64, 1e-10), (np.float32, 2e-5)):
        rr = render_views(m, scene=scene, size=size, methods=("exact",), camera=cam, dtype=dtype)
        same = rr.face_id == fid_ref
        # coverage may differ only where a pixel centre lies on an edge (to rounding)
        assert (~same <= (edge < 1e-9)).all()
        assert same.mean() > 0.99 and rr.covered.sum() > 300
        np.testing.assert_allclose(rr.intensity["exact"][same], img_ref[same], atol=tol, rtol=0)


def test_methods_match_analytic_length_error():
    """Diffuse-only, one light: I_method / I_exact - 1 is the method's length error."""
    from meshtool.kernels.shading import analytic_length_error

    m = _sphere(1, seed=5, jitter=0.15)      # coarse + jitter: N.N well below 1
    scene = Scene(lights=(DirectionalLight(direction=(-0.2, -0.3, -1.0)),), ambient=0.0,
                  default_material=Material(kd=1.0))
    rr = render_views(m, scene=scene, size=(48, 48), methods=ALL[:-1], dtype=np.float64)
    cov = rr.covered & (rr.intensity["exact"] > 1e-3)
    f = rr.face_id[cov]
    lam = rr.bary[cov].astype(np.float64)
    n = np.einsum("pk,pkx->px", lam, m.corner_normals[f])
    x = np.einsum("px,px->p", n, n)
    assert x.min() < 0.99                                 # the test has teeth
    for meth in ("rsqrt", "taylor", "newton", "none"):
        ratio = rr.intensity[meth][cov] / rr.intensity["exact"][cov] - 1
        np.testing.assert_allclose(ratio, analytic_length_error(x, meth), atol=1e-12, rtol=0)
    # slerp keeps unit length but moves the direction: small, nonzero error
    err = np.abs(rr.intensity["slerp"][cov] - rr.intensity["exact"][cov])
    assert 0 < err.max() < 0.05


def test_bound_never_exceeded_random_meshes():
    for seed in range(4):
        m = _sphere(2, seed=seed, jitter=0.08 * (seed + 1))
        rng = np.random.default_rng(seed)
        d = rng.standard_normal(3)
        scene = Scene(lights=(DirectionalLight(direction=d),
                              PointLight(position=rng.standard_normal(3) * 3)),
                      default_material=Material(kd=0.8))
        rr = render_views(m, scene=scene, size=(64, 64), methods=("exact", "none", "adaptive"))
        bc = rr.bound_check
        assert bc.n_checked > 300
        assert bc.ok, bc.summary()
        assert rr.metrics["none"]["bound_violations"] == 0
        # the measured error reaches close to the bound on some face (bound is tight)
        ratio = bc.face_max_error / bc.face_bound
        assert np.nanmax(ratio) > 0.5


def test_bound_check_detects_a_broken_bound():
    """A bound that is too small is reported, pixel by pixel."""
    from meshtool.render.metrics import check_bound
    from meshtool.render.shade import diffuse_pair
    from meshtool.render.core import shading_params
    from meshtool.criteria import face_criteria

    m = _sphere(1, seed=2, jitter=0.1)
    face_id, bary, _, proj, _ = rasterize_mesh(m, size=(32, 32))
    cn = m.corner_normals.astype(np.float32)
    params = shading_params(m, Scene(lights=(DirectionalLight(direction=(0, 0, -1.0)),)), proj,
                            np.float32)
    de, dn, da = diffuse_pair((face_id, bary), cn, m.vertices.astype(np.float32), m.faces, params)
    bound = face_criteria(m.corner_normals).bound
    assert check_bound(face_id, de, dn, da, bound, eps=1.2e-7).ok
    bc = check_bound(face_id, de, dn, da, bound * 0.5, eps=1.2e-7)
    assert not bc.ok and bc.summary()["n_violations"] == len(bc.violations) > 10
    r, c, f = bc.violations[0, :3].astype(int)
    assert face_id[r, c] == f


def _shared(name):
    import meshtool

    p = SHARED_MESHES / name
    if not p.is_file():
        pytest.skip(f"{p} not present")
    return meshtool.load(p)


@pytest.mark.parametrize("name", ["obj/odedstein/torus.obj", "obj/trimesh/fandisk.obj",
                                  "ply/geometry-central/spot.ply", "obj/odedstein/wingnut.obj",
                                  "ply/trimesh/suzanne.ply", "obj/trimesh/capsule/capsule.obj",
                                  "stl/trimesh/torus.STL", "ply/trimesh/cycloidal.ply"])
def test_bound_never_exceeded_shared_meshes(shared_meshes, name):
    m = _shared(name)
    rr = render_views(m, size=(96, 96), methods=("exact", "none", "adaptive"))
    assert rr.bound_check.n_checked > 1000
    assert rr.metrics["none"]["bound_violations"] == 0
    assert rr.bound_check.ok, rr.bound_check.summary()
    assert rr.metrics["adaptive"]["bound_violations"] == 0
    # adaptive: error at most the threshold on lit pixels of skipping faces (diffuse + ambient)
    assert rr.metrics["adaptive"]["max_rel_error"] <= 0.005 + 1e-5


def test_render_views_contract():
    m = _sphere(2)
    flags = np.zeros(m.n_faces, bool)
    flags[::2] = True
    rr = render_views(m, normalize=flags, size=(40, 30), methods=("exact", "adaptive"))
    assert set(rr.images) == {"exact", "adaptive", "error", "flags"}
    for im in rr.images.values():
        assert im.shape == (30, 40, 3) and im.dtype == np.uint8
    for key in ("max_rel_error", "mean_rel_error", "frac_half_level", "psnr_db",
                "bound_violations"):
        assert key in rr.metrics["adaptive"]
    assert rr.metrics["adaptive"]["skip_rate"] == 0.5
    np.testing.assert_array_equal(rr.normalize, flags)
    # adaptive equals exact on normalized faces and none on the others
    none = render_views(m, normalize=flags, size=(40, 30), methods=("none",))
    on = rr.covered & flags[np.maximum(rr.face_id, 0)]
    off = rr.covered & ~flags[np.maximum(rr.face_id, 0)]
    np.testing.assert_array_equal(rr.intensity["adaptive"][on], rr.intensity["exact"][on])
    np.testing.assert_array_equal(rr.intensity["adaptive"][off], none.intensity["none"][off])
    # the flags image colours the two groups differently
    a = rr.images["flags"][on].astype(int)
    b = rr.images["flags"][off].astype(int)
    assert (a[:, 0] > a[:, 2]).mean() > 0.9 and (b[:, 2] > b[:, 0]).mean() > 0.9


def test_render_views_bad_input():
    m = _sphere(1)
    with pytest.raises(BadParameterError, match="unknown shading method 'fast'"):
        render_views(m, methods=("fast",))
    with pytest.raises(BadParameterError, match="size"):
        render_views(m, size=(0, 10))
    with pytest.raises(BadParameterError, match="at most 8192"):
        render_views(m, size=(16384, 16384))
    with pytest.raises(BadParameterError, match=r"normalize flags must have shape \(80,\)"):
        render_views(m, normalize=np.ones(3, bool))
    with pytest.raises(BadParameterError, match="no camera 2"):
        render_views(m, camera=2)
    with pytest.raises(BadParameterError, match="coincide"):
        render_views(m, camera=Camera(position=(0, 0, 0), target=(0, 0, 0)))


def test_numpy_reference_methods_agree_with_renderer_bitwise():
    """kernels.shading (numpy) and the compiled kernel give the same float32 intensities."""
    from meshtool.kernels import shading as ks

    m = _sphere(1, seed=7, jitter=0.1)
    ldir = np.array([0.3, 0.4, 1.0])
    scene = Scene(lights=(DirectionalLight(direction=-ldir),), ambient=0.0,
                  default_material=Material(kd=1.0))
    rr = render_views(m, scene=scene, size=(32, 32), methods=ALL[:-1])
    cov = rr.covered
    f = rr.face_id[cov]
    cn = m.corner_normals.astype(np.float32)[f]
    lam = rr.bary[cov]
    n = ks.interpolate(cn, lam)
    L = (ldir / np.linalg.norm(ldir)).astype(np.float32)
    for meth in ("exact", "rsqrt", "taylor", "newton", "none"):
        nn = ks.normalize(n, meth)
        d = nn[:, 0] * L[0] + nn[:, 1] * L[1] + nn[:, 2] * L[2]
        d = np.where(d > 0, np.float32(1) * d, np.float32(0))
        np.testing.assert_array_equal(rr.intensity[meth][cov], d, err_msg=meth)
    nn = ks.slerp3(cn, lam)
    d = nn[:, 0] * L[0] + nn[:, 1] * L[1] + nn[:, 2] * L[2]
    np.testing.assert_allclose(rr.intensity["slerp"][cov], np.maximum(d, 0), atol=2e-6)


def test_render_independent_of_thread_count():
    import numba

    m = _sphere(2, seed=4, jitter=0.05)
    n0 = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        a = render_views(m, size=(40, 36), methods=("exact", "slerp", "adaptive"))
    finally:
        numba.set_num_threads(n0)
    b = render_views(m, size=(40, 36), methods=("exact", "slerp", "adaptive"))
    assert a.face_id.tobytes() == b.face_id.tobytes()
    assert a.bary.tobytes() == b.bary.tobytes()
    for k in a.intensity:
        assert a.intensity[k].tobytes() == b.intensity[k].tobytes()


def test_faces_with_non_finite_vertex_are_not_drawn():
    m = _sphere(1)
    v = np.array(m.vertices)
    v[3] = np.nan
    bad = Mesh(vertices=v, faces=m.faces, corner_normals=m.corner_normals, path="x.ply")
    rr = render_views(bad, size=(48, 48), methods=("exact", "none"))
    touching = np.nonzero((m.faces == 3).any(axis=1))[0]
    assert rr.covered.sum() > 500
    assert not np.isin(rr.face_id, touching).any()
    assert np.isfinite(rr.intensity["exact"]).all() and rr.bound_check.ok
    v = np.full_like(v, np.inf)
    none = Mesh(vertices=v, faces=m.faces, corner_normals=m.corner_normals, path="x.ply",
                face_degenerate=np.ones(m.n_faces, bool))
    with pytest.raises(BadParameterError, match=r"^x.ply: mesh has no finite vertex"):
        render_views(none, size=(16, 16))


def _jittered_tiling(rng, n=5):
    """A triangulation of the square [0, 8]^2 (no fold: every triangle has the same winding),
    vertices on a half-pixel grid, so some pixel centres are vertices and many lie on edges."""
    g = np.linspace(0.0, 8.0, n)
    while True:
        x, y = np.meshgrid(g, g)
        jit = rng.integers(-1, 2, size=(2, n, n)) * 0.5
        jit[:, [0, -1], :] = 0
        jit[:, :, [0, -1]] = 0
        x = x + jit[0]
        y = y + jit[1]
        pts = np.stack([x.ravel(), y.ravel()], 1)
        faces = []
        for i in range(n - 1):
            for j in range(n - 1):
                a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1
                faces += [[a, b, d], [a, d, c]] if rng.random() < 0.5 else [[a, b, c], [b, d, c]]
        t = pts[np.array(faces)]
        area = ((t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1])
                - (t[:, 1, 1] - t[:, 0, 1]) * (t[:, 2, 0] - t[:, 0, 0]))
        if (area > 0).all():
            return [tuple(p) for p in pts], faces


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_jittered_grid_covers_every_pixel_exactly_once(seed):
    """Each pixel of a tiled screen is drawn by exactly one triangle (top-left rule)."""
    rng = np.random.default_rng(seed)
    pts, faces = _jittered_tiling(rng)
    on_vertex = sum(1 for p in pts if (p[0] % 1 == 0.5) and (p[1] % 1 == 0.5))
    if seed % 2:
        faces = [f[::-1] for f in faces]          # the other winding
    count = np.zeros((8, 8), int)
    for f in faces:
        count += _coverage(pts, [f]) >= 0
    np.testing.assert_array_equal(count, 1)
    assert (_coverage(pts, faces) >= 0).all()
    if seed == 0:
        assert on_vertex > 0                       # the case that matters is exercised


def _expected_coverage_exact(tri):
    """Pixel centres inside a screen triangle, with the top-left rule, in exact rationals."""
    from fractions import Fraction as Q

    (ax, ay), (bx, by), (cx, cy) = [(Q(x), Q(y)) for x, y in tri]

    def edge(px, py, qx, qy, x, y):
        return (qx - px) * (y - py) - (qy - py) * (x - px)

    area = edge(ax, ay, bx, by, cx, cy)
    if area == 0:
        return np.zeros((8, 8), bool)
    if area < 0:
        bx, by, cx, cy = cx, cy, bx, by

    def top_left(px, py, qx, qy):
        return qy - py < 0 or (qy == py and qx - px > 0)

    out = np.zeros((8, 8), bool)
    for i in range(8):
        for j in range(8):
            x, y = Q(2 * j + 1, 2), Q(2 * i + 1, 2)
            ok = True
            for (px, py, qx, qy) in ((bx, by, cx, cy), (cx, cy, ax, ay), (ax, ay, bx, by)):
                e = edge(px, py, qx, qy, x, y)
                if e < 0 or (e == 0 and not top_left(px, py, qx, qy)):
                    ok = False
                    break
            out[i, j] = ok
    return out


def test_random_triangles_cover_exactly_the_rational_reference():
    """Random triangles with vertices on a 1/8-pixel grid (edge and vertex ties are common):
    the rasterizer's coverage equals an exact rational evaluation of the rules."""
    rng = np.random.default_rng(11)
    n_ties = 0
    for _ in range(60):
        tri = [tuple(rng.integers(0, 65, 2) / 8.0) for _ in range(3)]
        expected = _expected_coverage_exact(tri)
        got = _coverage(tri, [[0, 1, 2]]) >= 0
        np.testing.assert_array_equal(got, expected, err_msg=str(tri))
        n_ties += sum(1 for x, y in tri if x % 1 == 0.5 or y % 1 == 0.5)
    assert n_ties > 10


def test_writable_and_readonly_inputs_share_one_compiled_kernel():
    """numba types read-only arrays apart: the wrappers pass read-only views, so a caller's
    writable arrays do not compile the kernels a second time (seconds each, cold)."""
    from meshtool.render import raster, shade
    from meshtool.render.core import shading_params
    from meshtool.scene import DEFAULT_SCENE
    m = _mesh([_world(*p) for p in TRI], [[0, 1, 2]])
    face_id, bary, _, proj, _ = rasterize_mesh(m, camera=TOP, size=(8, 8))
    params = shading_params(m, DEFAULT_SCENE, proj, np.float32)
    cn = np.ascontiguousarray(m.corner_normals, np.float32)
    v = np.ascontiguousarray(m.vertices, np.float32)
    images, counts = [], []
    for writable in (True, False):
        args = [face_id.copy(), bary.copy(), cn.copy(), v.copy(), np.array(m.faces)]
        for a in args:
            a.flags.writeable = writable
        images.append(shade.shade((args[0], args[1]), *args[2:], "exact",
                                  np.zeros(1, bool), params))
        raster.rasterize(proj.screen.copy(), proj.visible.copy(), args[4], (8, 8))
        counts.append((len(shade._shade.signatures), len(raster._raster.signatures)))
    assert counts[0] == counts[1]
    # every compiled version (of this whole run) takes read-only inputs; outputs are writable
    from numba.core.types import Array
    for kernel, n_out in ((shade._shade, 1), (raster._raster, 3), (shade._diffuse_pair, 3)):
        for sig in kernel.signatures:
            arrays = [t for t in sig if isinstance(t, Array)]
            assert not any(t.mutable for t in arrays[:-n_out]), (kernel, sig)
            assert all(t.mutable for t in arrays[-n_out:]), (kernel, sig)
    assert np.array_equal(images[0], images[1]) and images[0].max() > 0


def test_bound_never_exceeded_on_the_bundled_input():
    """data/default.ply, the README's input, under a directional and a point light."""
    import meshtool
    from pathlib import Path
    m = meshtool.load(Path(__file__).resolve().parents[1] / "data" / "default.ply")
    scene = Scene(lights=(DirectionalLight(direction=(0.3, -0.5, -1.0)),
                          PointLight(position=(2.0, 3.0, 4.0), intensity=0.5)))
    rr = render_views(m, scene=scene, size=(96, 96), methods=("exact", "none", "adaptive"))
    assert rr.bound_check.n_checked > 3000
    assert rr.bound_check.ok, rr.bound_check.summary()
    assert rr.metrics["none"]["bound_violations"] == 0
    assert rr.metrics["adaptive"]["bound_violations"] == 0


def test_renderer_uses_the_bakes_materials_and_flags(shared_meshes):
    """The adaptive image shows what a baked file holds: the bake's flags (same scene, same
    threshold) and the guard's per-face materials, incl. those derived from glTF PBR."""
    import meshtool
    from meshtool.pipeline import bake
    from meshtool.render.core import shading_params
    from meshtool.scene import DEFAULT_SCENE, face_materials
    scene = Scene(lights=(DirectionalLight(direction=(0.3, -0.5, -1.0)),
                          PointLight(position=(2.0, 3.0, 4.0))),
                  cameras=(Camera(position=(0.0, 0.5, 4.0), target=(0.0, 0.0, 0.0)),),
                  default_material=Material(kd=0.7, ks=0.4, shininess=64))
    for rel in ("gltf/Suzanne-glTF/Suzanne.gltf", "ply/geometry-central/spot.ply"):
        m = meshtool.load(shared_meshes / rel)
        for sc in (None, scene):
            rr = render_views(m, scene=sc, size=(24, 24), threshold=0.002, check=False)
            baked = bake(m, scene=sc, threshold=0.002)
            assert np.array_equal(rr.normalize, baked.normalize), (rel, sc)
            params = shading_params(m, DEFAULT_SCENE if sc is None else sc, _proj(m), np.float64)
            fm = face_materials(m, sc)
            assert np.array_equal(params.kd, fm.kd) and np.array_equal(params.ks, fm.ks)
            assert np.array_equal(params.shininess, fm.shininess)
            if rel.endswith(".gltf") and sc is None:
                assert (fm.source == 3).all() and (fm.ks > 0).all()   # derived from PBR
                assert baked.highlight is not None                     # guard saw specular


def _proj(m):
    return project(m.vertices, fit_camera(m.vertices, size=(24, 24)), (24, 24))
