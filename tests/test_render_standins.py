"""Cold start of ``meshtool render`` (issue 17 item 1): the numpy stand-ins of the renderer's
kernels (bounding sphere, projection, rasterizer, shading, diffuse pair) give the compiled
kernels' numbers bit for bit, through each kernel and through the whole render; they are
taken only while a kernel is not compiled and the input is small; a cold render compiles
nothing and writes the compiled render's PNG; ``meshtool warmup`` compiles the render's
kernels (docs/numerics.md, "Cold start")."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import trimesh
from hypothesis import example, given, settings
from hypothesis import strategies as st

from conftest import cold_env, kernel_misses, stand_ins
from meshtool.kernels import jit
from meshtool.mesh import Mesh
from meshtool.render import raster, render_views, shade
from meshtool.render.camera import fit_camera, project
from meshtool.render.core import rasterize_mesh, shading_params
from meshtool.render.shade import METHOD_CODE, tier_codes
from meshtool.scene import DEFAULT_SCENE, Camera, DirectionalLight, Material, PointLight, Scene

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_PLY = os.path.join(REPO, "data", "default.ply")




def _same(got, want, name=""):
    got, want = np.asarray(got), np.asarray(want)
    assert got.dtype == want.dtype and got.shape == want.shape, name
    # bytes: NaN payloads and signed zeros included
    assert got.tobytes() == want.tobytes(), (name, np.argwhere(
        (got != want) & ~(np.isnan(got) & np.isnan(want)) if got.dtype.kind == "f"
        else got != want)[:5])


def _default_mesh():
    import meshtool
    return meshtool.load(DEFAULT_PLY)


def _tricky_mesh():
    """An icosphere with flipped (back-facing) faces, degenerate faces (a repeated vertex,
    three collinear corners, a zero-area sliver), faces beside and behind the view, a NaN
    vertex, and a face drawn three times (both windings; the same corners again, at equal
    depth: the lower index wins)."""
    s = trimesh.creation.icosphere(subdivisions=2)
    v = np.asarray(s.vertices, dtype=np.float64)
    f = np.asarray(s.faces, dtype=np.int64).copy()
    f[::5] = f[::5, ::-1]                                      # back faces
    n = len(v)
    extra_v = np.array([[0.0, 0.0, 1.2], [0.5, 0.0, 1.2], [1.0, 0.0, 1.2],  # collinear
                        [9.0, 0.2, 0.0], [9.5, 0.2, 0.0], [9.0, 0.8, 0.0],  # beside the view
                        [0.1, 0.1, 40.0], [0.3, 0.1, 40.0], [0.1, 0.3, 40.0],  # behind the eye
                        [np.nan, 0.0, 0.0],
                        [-0.6, -0.6, 1.3], [0.6, -0.6, 1.3], [0.0, 0.6, 1.3]])
    extra_f = np.array([[n, n, n + 1], [n, n + 1, n + 2], [n + 3, n + 4, n + 5],
                        [n + 6, n + 7, n + 8], [n + 9, 0, 1], [n + 10, n + 11, n + 12],
                        [n + 12, n + 11, n + 10], [n + 10, n + 11, n + 12]])
    v = np.vstack([v, extra_v])
    f = np.vstack([f, extra_f])
    # unit vertex normals, each corner scaled by 0.9 .. 1.1 (the methods differ)
    cn = np.asarray(s.vertex_normals, np.float64)[np.minimum(f, len(s.vertices) - 1)]
    cn = cn * np.random.default_rng(1).uniform(0.9, 1.1, size=cn.shape[:2] + (1,))
    return Mesh(vertices=v, faces=f, corner_normals=cn)


def _scenes():
    spec = Material(kd=0.6, ks=0.5, shininess=27.5)
    return {
        "default": (DEFAULT_SCENE, None),
        "specular, point light, perspective": (
            Scene(lights=(DirectionalLight(direction=(-0.3, -0.5, -1.0), intensity=0.7),
                          PointLight(position=(0.5, 1.5, 3.0), intensity=0.6)),
                  default_material=spec, ambient=0.05), None),
        "specular, orthographic": (
            Scene(lights=(DirectionalLight(direction=(0.2, -0.4, -1.0)),),
                  default_material=spec), "orthographic"),
    }


#: Cameras close to the tricky mesh's sphere: the far faces are beside the view (partly
#: off-screen) and behind the eye (behind the near plane: not drawn).
CLOSE = {None: Camera(position=(0.3, 0.4, 4.0), target=(0.0, 0.0, 0.0), fov_deg=50.0),
         "orthographic": Camera(position=(0.3, 0.4, 4.0), target=(0.0, 0.0, 0.0),
                                projection="orthographic", ortho_height=3.0)}


def _kernel_outputs(mesh, scene, cam, size, dtype, flags, tiers):
    """Everything the stand-ins stand in for, through the renderer's functions."""
    out = {}
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    out["sphere_c"], out["sphere_r"] = raster.sphere(raster.readonly(v)[0])
    proj = project(mesh.vertices, cam, size)
    out["screen"], out["visible"] = proj.screen, proj.visible
    out["face_id"], out["bary"], out["depth"] = raster.rasterize(proj.screen, proj.visible,
                                                                 mesh.faces, size, dtype=dtype)
    cov = (out["face_id"], out["bary"])
    cn = np.ascontiguousarray(mesh.corner_normals, dtype=dtype)
    verts = np.ascontiguousarray(mesh.vertices, dtype=dtype)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    params = shading_params(mesh, scene, proj, dtype)
    codes = tier_codes(tiers, ("none", "newton", "taylor", "rsqrt", "exact"))
    for m in ("exact", "rsqrt", "taylor", "newton", "none", "adaptive", "tiered"):
        out["shade_" + m] = shade.shade(cov, cn, verts, faces, m, flags, params, codes=codes)
    for m in ("none", "newton", "tiered"):
        for name, a in zip(("exact", "method", "abs"),
                           shade.diffuse_pair(cov, cn, verts, faces, params, m, codes=codes)):
            out[f"pair_{m}_{name}"] = a
    return out


def _assert_kernels_same(mesh, scene, cam, size, dtype):
    rng = np.random.default_rng(7)
    flags = rng.random(mesh.n_faces) < 0.5
    tiers = rng.integers(0, 5, mesh.n_faces)
    with stand_ins(cold=False):
        compiled = _kernel_outputs(mesh, scene, cam, size, dtype, flags, tiers)
    with stand_ins(cold=True):
        stand_in = _kernel_outputs(mesh, scene, cam, size, dtype, flags, tiers)
    assert (compiled["face_id"] >= 0).any()
    for name, want in compiled.items():
        _same(stand_in[name], want, name)
    return compiled


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["f32", "f64"])
@pytest.mark.parametrize("scene", list(_scenes()))
@pytest.mark.parametrize("size", [(128, 128), (61, 97), (7, 5)], ids=str)
def test_stand_ins_equal_the_kernels_on_the_default_mesh(scene, size, dtype):
    sc, kind = _scenes()[scene]
    mesh = _default_mesh()
    cam = fit_camera(mesh.vertices, projection=kind or "perspective", size=size)
    out = _assert_kernels_same(mesh, sc, cam, size, dtype)
    if sc is not DEFAULT_SCENE and size[0] > 10:
        # the specular term was evaluated (ks > 0: exact and none differ from the diffuse)
        assert not np.array_equal(out["shade_exact"], out["pair_none_exact"])


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["f32", "f64"])
@pytest.mark.parametrize("scene", list(_scenes()))
@pytest.mark.parametrize("size", [(64, 48), (3, 3), (1, 1)], ids=str)
def test_stand_ins_equal_the_kernels_on_back_degenerate_and_hidden_faces(scene, size, dtype):
    sc, kind = _scenes()[scene]
    mesh = _tricky_mesh()
    out = _assert_kernels_same(mesh, sc, CLOSE[kind], size, dtype)
    if kind is None:
        assert not out["visible"].all()             # the face behind the eye


@st.composite
def _screens(draw):
    """Screen-space vertices on a 1/2- or 1/4-pixel grid over the image (edges through pixel
    centres, horizontal and vertical edges, shared edges, equal depths), faces over them in
    both windings and drawn twice, maybe a vertex not visible or a non-finite coordinate."""
    w = draw(st.integers(2, 10))
    h = draw(st.integers(2, 10))
    n_v = draw(st.integers(3, 10))
    step = draw(st.sampled_from([0.5, 0.25]))            # 0.5: many edges through centres
    xs = [draw(st.integers(-1, int(w / step) + 1)) * step for _ in range(n_v)]
    ys = [draw(st.integers(-1, int(h / step) + 1)) * step for _ in range(n_v)]
    zs = [draw(st.sampled_from([-1.5, -1.0, -0.25, 0.0, -0.0, 0.25, 0.5, 1.0, 1.25]))
          for _ in range(n_v)]
    qs = [draw(st.sampled_from([1.0, 0.5, 2.0, 0.1])) for _ in range(n_v)]
    screen = np.array([xs, ys, zs, qs], dtype=np.float64).T.copy()
    visible = np.ones(n_v, dtype=bool)
    if draw(st.booleans()):
        visible[draw(st.integers(0, n_v - 1))] = False
    if draw(st.booleans()):
        screen[draw(st.integers(0, n_v - 1)), draw(st.integers(0, 3))] = draw(
            st.sampled_from([np.nan, np.inf, -np.inf, 1e300]))
    n_f = draw(st.integers(1, 12))
    faces = np.array([draw(st.permutations(range(n_v)))[:3] for _ in range(n_f)],
                     dtype=np.int64)
    more = draw(st.sampled_from(["", "reversed", "again"]))
    if more == "reversed":
        faces = np.vstack([faces, faces[:, ::-1]])            # the same faces, both windings
    elif more == "again":
        faces = np.vstack([faces, faces])                     # equal depth: the first wins
    return screen, visible, faces, w, h


#: A square (0.5 .. 4.5)^2 split along its diagonal, every edge through pixel centres (top,
#: bottom, left, right and diagonal: the fill rule decides each), its first half drawn again
#: at equal depth (the first face wins).
_SQUARE = (np.array([[0.5, 0.5, 0.25, 1.0], [4.5, 0.5, 0.25, 0.5], [0.5, 4.5, -0.0, 2.0],
                     [4.5, 4.5, 0.0, 1.0]]), np.ones(4, dtype=bool),
           np.array([[0, 1, 2], [1, 3, 2], [0, 1, 2]]), 6, 6)


# cheap examples (milliseconds): more than the profile's 40, so that rare ties turn up
@settings(max_examples=max(300, settings().max_examples))
@given(case=_screens(), dtype=st.sampled_from([np.float32, np.float64]),
       chunk=st.sampled_from([raster.RASTER_CHUNK, 1, 7]))
@example(case=_SQUARE, dtype=np.float32, chunk=raster.RASTER_CHUNK)
@example(case=_SQUARE, dtype=np.float64, chunk=5)
def test_raster_stand_in_equals_the_kernel_on_hard_screens(case, dtype, chunk):
    """Pixel-centre ties, shared edges, equal depths, both windings, points behind the near
    plane and non-finite coordinates: the same coverage, barycentrics and depth, whatever
    number of (pixel, face) pairs the stand-in takes at a time."""
    screen, visible, faces, w, h = case
    outs = []
    before = raster.RASTER_CHUNK
    for cold in (False, True):
        raster.RASTER_CHUNK = chunk
        try:
            with stand_ins(cold), np.errstate(all="ignore"):
                outs.append(raster.rasterize(screen, visible, faces, (w, h), dtype=dtype))
        finally:
            raster.RASTER_CHUNK = before
    for name, got, want in zip(("face_id", "bary", "depth"), outs[1], outs[0]):
        _same(got, want, name)


def test_raster_stand_in_in_steps_equals_one_step(monkeypatch):
    """The stand-in takes the (pixel, face) pairs a chunk at a time: any chunk size gives
    the same images (a later face replaces an earlier one only where strictly nearer)."""
    m = _tricky_mesh()
    with stand_ins(cold=True):
        whole = rasterize_mesh(m, size=(40, 30), camera=CLOSE[None])[:3]
        monkeypatch.setattr(raster, "RASTER_CHUNK", 37)
        steps = rasterize_mesh(m, size=(40, 30), camera=CLOSE[None])[:3]
    # the face drawn twice with the same corners (equal depth): the lower index wins
    assert (whole[0] == m.n_faces - 3).any() and not (whole[0] == m.n_faces - 1).any()
    for a, b in zip(steps, whole):
        _same(a, b)


def test_bounding_sphere_stand_in_keeps_the_first_zero():
    """numba's ``min``/``max`` keep the first of equal values: the centre's signed zeros
    come out as the kernel's."""
    v = np.array([[-0.0, 0.0, 1.0], [0.0, -0.0, -1.0], [np.nan, 5.0, 5.0], [0.0, 0.0, 0.0],
                  [-0.0, 0.0, -0.0]])
    for rows in (v, v[::-1], v[[1, 0, 3, 4, 2]]):
        (r,) = raster.readonly(rows)
        with stand_ins(cold=False):
            want = raster.sphere(r)
        with stand_ins(cold=True):
            got = raster.sphere(r)
        _same(got[0], want[0], "centre")
        assert float(got[1]) == float(want[1])
    (none,) = raster.readonly(np.full((2, 3), np.nan))
    with stand_ins(cold=False):
        want = raster.sphere(none)
    with stand_ins(cold=True):
        got = raster.sphere(none)
    _same(got[0], want[0], "no finite vertex")
    assert np.isnan(got[0]).all() and float(got[1]) == float(want[1]) == 0.0


def test_libm_pow_is_the_compiled_power():
    """numpy's ``power`` is not the C library's (SIMD, last-bit differences): the shading
    stand-in calls the C library's, as numba's compiled ``x ** y`` does."""
    import numba

    @numba.njit
    def power_loop(x, y, out):
        for i in range(len(x)):
            out[i] = x[i] ** y[i]

    rng = np.random.default_rng(2)
    for dt in (np.float32, np.float64):
        x = rng.random(20_000).astype(dt)
        y = rng.choice([1.0, 2.0, 5.0, 27.5, 32.0, 128.0], 20_000).astype(dt)
        out = np.empty_like(x)
        power_loop(x, y, out)
        assert shade.libm_pow(dt)(x, y).tobytes() == out.tobytes()


def _render_outputs(mesh, scene, methods, size, dtype, camera=None):
    rr = render_views(mesh, scene=scene, size=size, methods=methods, dtype=dtype,
                      camera=camera)
    out = {f"image_{k}": v for k, v in rr.images.items()}
    out.update({f"intensity_{k}": v for k, v in rr.intensity.items()})
    out["face_id"], out["bary"], out["normalize"] = rr.face_id, rr.bary, rr.normalize
    out["violations"] = rr.bound_check.violations
    out["face_max_error"] = rr.bound_check.face_max_error
    if rr.tier_check is not None:
        out["tier_violations"] = rr.tier_check.violations
    return out


@pytest.mark.parametrize("methods", [("exact", "adaptive"), ("exact",), ("exact", "none"),
                                     ("exact", "tiered"), ("exact", "rsqrt", "taylor", "newton")],
                         ids=["adaptive", "exact", "none", "tiered", "scale"])
@pytest.mark.parametrize("scene", ["default", "specular, point light, perspective"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["f32", "f64"])
def test_a_render_with_the_stand_ins_equals_the_compiled_render(methods, scene, dtype):
    """The whole ``render_views`` (the bake's flags, the bound check, the images): the same
    arrays with every kernel compiled and with every stand-in."""
    mesh = _default_mesh()
    sc = _scenes()[scene][0]
    with stand_ins(cold=False):
        compiled = _render_outputs(mesh, sc, methods, (128, 96), dtype)
    with stand_ins(cold=True):
        stand_in = _render_outputs(mesh, sc, methods, (128, 96), dtype)
    assert set(stand_in) == set(compiled)
    for name, want in compiled.items():
        _same(stand_in[name], want, name)


def test_slerp_has_no_stand_in_and_compiles(monkeypatch):
    mesh = _default_mesh()
    with stand_ins(cold=True):
        face_id, bary, _, proj, _ = rasterize_mesh(mesh, size=(16, 16))
        params = shading_params(mesh, DEFAULT_SCENE, proj, np.float32)
        cn = np.ascontiguousarray(mesh.corner_normals, np.float32)
        v = np.ascontiguousarray(mesh.vertices, np.float32)
        calls = _spy(monkeypatch, shade, "_shade_numpy")
        shade.shade((face_id, bary), cn, v, mesh.faces, "exact", np.zeros(1, bool), params)
        assert calls, "exact: the stand-in"
        calls.clear()
        img = shade.shade((face_id, bary), cn, v, mesh.faces, "slerp", np.zeros(1, bool),
                          params)
        assert not calls and img.max() > 0, "slerp: compiled"
    codes = np.full(mesh.n_faces, METHOD_CODE["slerp"], np.int8)
    assert shade._cold(face_id, shade._shade, METHOD_CODE["tiered"], codes, ()) is False


def _spy(monkeypatch, module, name):
    calls = []
    real = getattr(module, name)
    monkeypatch.setattr(module, name, lambda *a, **kw: calls.append(1) or real(*a, **kw))
    return calls


@pytest.mark.parametrize("stand_in, module", [
    ("bounding_sphere_numpy", raster), ("project_vertices_numpy", raster),
    ("_raster_numpy", raster), ("_shade_numpy", shade), ("_diffuse_pair_numpy", shade)])
def test_stand_in_only_while_cold_and_small(monkeypatch, stand_in, module):
    """The stand-ins run while the kernel is not compiled and the input is small: vertices
    (sphere, projection), (pixel, face) pairs tested (rasterizer, ``RASTER_PAIRS_PER_FACE``
    per ``COLD_FACES``), covered pixels (shading); never with ``COLD_FACES = 0``."""
    mesh = _tricky_mesh()
    size = (24, 16)
    calls = _spy(monkeypatch, module, stand_in)
    ready = [False]
    monkeypatch.setattr(jit, "is_ready", lambda *a: ready[0])

    def run():
        render_views(mesh, size=size, methods=("exact", "adaptive"), camera=CLOSE[None])

    monkeypatch.setattr(jit, "COLD_FACES", 10 ** 6)
    run()
    assert calls, "cold and small: the stand-in"
    with stand_ins(cold=False):
        fid, bary, _, proj, _ = rasterize_mesh(mesh, size=size, camera=CLOSE[None])
    assert (fid >= 0).sum() > 50
    n = {"bounding_sphere_numpy": len(mesh.vertices), "project_vertices_numpy": len(mesh.vertices),
         "_raster_numpy": (raster.candidate_pairs(proj.screen, proj.visible, mesh.faces, *size)
                           // raster.RASTER_PAIRS_PER_FACE),
         "_shade_numpy": int((fid >= 0).sum()), "_diffuse_pair_numpy": int((fid >= 0).sum())}
    calls.clear()
    monkeypatch.setattr(jit, "COLD_FACES", n[stand_in])                  # not below
    run()
    assert not calls, "not small: compiled"
    monkeypatch.setattr(jit, "COLD_FACES", n[stand_in] + 1)
    run()
    assert calls, "just below: the stand-in"
    calls.clear()
    monkeypatch.setattr(jit, "COLD_FACES", 0)
    run()
    assert not calls, "MESHTOOL_COLD_FACES=0: compiled"
    monkeypatch.setattr(jit, "COLD_FACES", 10 ** 6)
    ready[0] = True
    run()
    assert not calls, "compiled already: compiled"


def test_is_ready_on_the_render_kernels_compiles_nothing():
    """The readiness checks of the render's calls do not compile: in a fresh cache a process
    that only asks is left with no compiled specialization."""
    script = textwrap.dedent("""
        import numpy as np
        from meshtool.kernels import jit
        from meshtool.render import raster, shade
        f = np.zeros((1, 3), np.int64); f.flags.writeable = False
        s = np.zeros((3, 4)); s.flags.writeable = False
        vis = np.ones(3, bool); vis.flags.writeable = False
        out = (np.full((2, 2), -1, np.int32), np.zeros((2, 2, 3), np.float32), np.zeros((2, 2)))
        print(jit.is_ready(raster._raster, s, vis, f, 2, 2, 1, *out),
              len(raster._raster.overloads), len(shade._shade.overloads))
    """)
    env = {k: v for k, v in os.environ.items() if k != "MESHTOOL_COLD_FACES"}
    import tempfile
    with tempfile.TemporaryDirectory() as cache:
        env.update(NUMBA_CACHE_DIR=cache,
                   PYTHONPATH=os.pathsep.join([REPO, *filter(None, [env.get("PYTHONPATH")])]))
        out = subprocess.run([sys.executable, "-c", script], env=env, cwd=REPO, text=True,
                             capture_output=True, check=True).stdout.split()
    assert out == ["False", "0", "0"]


@pytest.mark.parametrize("method", ["adaptive", "exact", "none"])
def test_a_cold_render_compiles_nothing_and_writes_the_compiled_renders_png(tmp_path, method):
    """Fresh numba cache, default COLD_FACES: ``meshtool render`` of the 20k-face mesh
    compiles no meshtool kernel, and its PNG is byte for byte a compiled render's."""
    pngs = {}
    for mode, env in (("cold", cold_env(NUMBA_CACHE_DIR=tmp_path / "empty-cache")),
                      ("compiled", cold_env(MESHTOOL_COLD_FACES=0))):
        out = tmp_path / f"{mode}.png"
        n, names = kernel_misses(["render", DEFAULT_PLY, "-o", out, "--size", "96x64",
                                  "--method", method], env)
        if mode == "cold":
            assert n == 0, names
        pngs[mode] = out.read_bytes()
    assert pngs["cold"] == pngs["compiled"]


def test_warmup_compiles_the_renders_kernels(monkeypatch):
    """``meshtool warmup --commands render`` runs with the stand-ins off, and afterwards the
    render's kernels are ready for the signatures a render uses (float32 shading)."""
    from meshtool.cli import warmup
    monkeypatch.setattr(jit, "COLD_FACES", 123)
    taken = []
    for module, name in ((raster, "_raster_numpy"), (raster, "project_vertices_numpy"),
                         (raster, "bounding_sphere_numpy"), (shade, "_shade_numpy"),
                         (shade, "_diffuse_pair_numpy")):
        monkeypatch.setattr(module, name, lambda *a, _n=name, **kw: taken.append(_n))
    secs = warmup.warm(["render"])
    assert set(secs) == {"render"} and not taken
    assert jit.COLD_FACES == 123
    seen = []
    real = jit.is_ready
    monkeypatch.setattr(jit, "is_ready", lambda d, *a: seen.append(real(d, *a)) or seen[-1])
    mesh = _default_mesh()
    render_views(mesh, size=(8, 8), methods=("exact", "adaptive"))
    assert not taken and seen and all(seen)
