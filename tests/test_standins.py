"""Cold start (issue 17 item 1): the numpy stand-ins of the normals, crease-fan and area
kernels give the compiled kernels' numbers bit for bit, are taken only while a kernel is not
compiled and the mesh is small (``jit.COLD_FACES``, ``MESHTOOL_COLD_FACES=0`` off), a cold
bake compiles nothing and writes the same bytes as a compiled one, and a warm process
compiles nothing (docs/numerics.md, "Cold start")."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from hypothesis import example, given
from hypothesis import strategies as st

from conftest import cold_env, kernel_misses, stand_ins
from meshtool.kernels import fans, geometry, jit
from meshtool.kernels import normals as kn

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))




def _outputs(v, f):
    """Everything the stand-ins stand in for, through the public functions."""
    out = {}
    prep = kn.prepare(v, f)
    out["positions"], out["valid"] = prep.positions, prep.valid
    for w in kn.WEIGHTINGS:
        out["vn_" + w] = kn.vertex_normals(v, f, w, prep=prep)
    smooth = out["vn_angle"]
    for angle in (1.0, 30.0, 89.0, 180.0):
        out[f"fan_{angle}"], out[f"split_{angle}"] = fans.fan_corner_normals(
            v, f, angle, smooth, prep=prep)
    out["area"], out["degenerate"] = geometry.face_areas_and_degenerate(v, f)
    return out


def _assert_same(v, f):
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f, dtype=np.int64).reshape(-1, 3)
    with stand_ins(cold=False):
        compiled = _outputs(v, f)
    with stand_ins(cold=True):
        stand_in = _outputs(v, f)
    for name, want in compiled.items():
        got = stand_in[name]
        assert got.dtype == want.dtype and got.shape == want.shape, name
        # bytes: NaN payloads and signed zeros included
        assert got.tobytes() == want.tobytes(), (name, np.flatnonzero(
            (got != want) & ~(np.isnan(got) & np.isnan(want)))[:5])


def _base(name):
    if name == "icosphere":
        m = trimesh.creation.icosphere(subdivisions=2)
    elif name == "box":
        m = trimesh.creation.box()
    elif name == "cylinder":
        m = trimesh.creation.cylinder(radius=1.0, height=2.0, sections=12)
    else:
        m = trimesh.creation.torus(major_radius=1.0, minor_radius=0.3, major_sections=10,
                                   minor_sections=6)
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


@st.composite
def meshes(draw):
    """Closed meshes with creases, noise, flipped and duplicated faces, welded or split
    vertices, non-finite or repeated corners, tiny and huge scales; or random soups over a
    few grid vertices (coplanar and zero-area faces, non-manifold edges)."""
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    if draw(st.booleans()):
        v, f = _base(draw(st.sampled_from(["icosphere", "box", "cylinder", "torus"])))
        v = v + draw(st.sampled_from([0.0, 1e-3, 0.1])) * rng.normal(size=v.shape)
        f = f.copy()
        flip = rng.random(len(f)) < draw(st.sampled_from([0.0, 0.05]))
        f[flip] = f[flip][:, ::-1]
        if draw(st.booleans()):
            f = np.concatenate([f, f[rng.integers(0, len(f), 3)]])        # duplicates
    else:
        n = draw(st.integers(3, 12))
        v = rng.integers(-2, 3, size=(n, 3)).astype(np.float64)
        f = rng.integers(0, n, size=(draw(st.integers(1, 40)), 3))
    special = draw(st.sampled_from(["none", "nan", "inf", "zero-sign", "flat", "repeat"]))
    if special == "nan":
        v[rng.integers(0, len(v))] = np.nan
    elif special == "inf":
        v[rng.integers(0, len(v)), 1] = np.inf
    elif special == "zero-sign":
        v[v == 0] = -0.0
        v[rng.integers(0, len(v))] = 0.0
    elif special == "flat":                  # a flat mesh, its zero column of both signs
        v[:, 2] = np.where(rng.random(len(v)) < 0.5, -0.0, 0.0)
    elif special == "repeat":
        f[rng.integers(0, len(f)), 1] = f[rng.integers(0, len(f)), 0]
    v = v * draw(st.sampled_from([1.0, 2.0 ** -500, 2.0 ** 500, 3e-7]))
    if draw(st.booleans()):
        v = v + 1e6                           # (adding 0.0 would turn -0.0 into 0.0)
    return v, f


@given(meshes())
@example((np.zeros((3, 3)), np.array([[0, 1, 2]])))
@example((np.array([[1, 0, -0.0], [0, 1, 0.0], [0, 0, 0.0]]), np.array([[0, 1, 2]])))  # min: -0.0
@example((np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.zeros((0, 3), np.int64)))
def test_stand_ins_equal_the_compiled_kernels_bit_for_bit(mesh):
    _assert_same(*mesh)


@given(meshes(), st.sampled_from([np.float32, np.float64]), st.booleans())
def test_criteria_stand_in_equals_the_compiled_pass_on_mesh_normals(mesh, in_dtype, flat):
    """The criteria pass of a cold bake: smooth vertex normals, or flat faces (three equal,
    exactly unit normals: bound and excess are zeros, whose sign must agree too)."""
    from meshtool.kernels import criteria_fast as fast
    v, f = mesh
    with stand_ins(cold=False):
        vn = kn.vertex_normals(v, f)
        if flat:
            fn, _ = kn.face_normals(v, f)
            cn = np.repeat(fn[:, None, :], 3, axis=1).astype(in_dtype)
            src = {"corner_normals": cn}
        else:
            src = {"vertex_normals": vn.astype(in_dtype), "faces": f}
        for want, dtype in ((fast.OUTPUTS, None), (("eta", "bound"), np.float64)):
            compiled = fast.fused(**src, want=want, dtype=dtype)
            with stand_ins(cold=True):
                stand_in = fast.fused(**src, want=want, dtype=dtype)
            for name in want:
                assert stand_in[name].tobytes() == compiled[name].tobytes(), name


def test_stand_ins_equal_the_compiled_kernels_on_the_default_mesh():
    m = trimesh.load(os.path.join(REPO, "data", "default.ply"), process=False)
    _assert_same(m.vertices, m.faces)


def _angle_sample():
    """(s, c) pairs of the corner angle's domain: uniform angles, angles near 0, pi/2 and pi
    (1e-15 to 1), both sides of the reduction's two thresholds, lengths over 12 decades."""
    rng = np.random.default_rng(3)
    n = 60_000
    ang = rng.uniform(0.0, np.pi, n)
    tiny = 10.0 ** rng.uniform(-15, 0, n // 6)
    ang[: n // 6] = tiny
    ang[n // 6: n // 3] = np.pi - tiny
    ang[n // 3: n // 2] = np.pi / 2 + tiny * rng.choice([-1.0, 1.0], n // 6)
    edges = np.array([np.arctan(0.66), np.arctan(2.41421356237309504880)])
    ang[n // 2: 2 * n // 3] = (edges[rng.integers(0, 2, n // 6)]
                               * (1 + rng.uniform(-1e-9, 1e-9, n // 6)))
    r = 10.0 ** rng.uniform(-6, 6, n)
    s = np.abs(np.sin(ang)) * r
    c = np.cos(ang) * r
    keep = s > 0
    extra_s = np.array([1.0, 1.0, 1.0, 3.0, 5e-324, 1.0, 2.0, 1e-300])
    extra_c = np.array([1.0, 0.0, -1.0, -0.0, 1.0, -5e-324, -3.0, -1.0])
    return np.concatenate([s[keep], extra_s]), np.concatenate([c[keep], extra_c])


def test_corner_angle_within_one_ulp_of_atan2():
    """The kernels' corner angle (Cephes' atan) against the C library's atan2 (correctly
    rounded in practice): within 1 ulp everywhere, exact at the reduction's anchors."""
    s, c = _angle_sample()
    got = kn.corner_angle_numpy(s, c)
    ref = np.array([math.atan2(a, b) for a, b in zip(s, c)])
    ulp = np.abs(got - ref) / np.spacing(ref)
    assert ulp.max() <= 1.0, (s[ulp.argmax()], c[ulp.argmax()], ulp.max())
    for a, b in [(1.0, 1.0), (1.0, 0.0), (1.0, -1.0), (1.0, -0.0), (3.0, 3.0)]:
        assert kn.corner_angle(a, b) == math.atan2(a, b)
    assert 0 < got.min() and got.max() <= np.pi


def test_triangle_angles_within_four_ulp_the_largest_from_the_other_two():
    """The vertex-normal kernel's three corner angles of a face: the two smaller ones within
    1 ulp of atan2, the largest (pi minus their sum) within 4, on random triangles, slivers
    and needles included; the three sum to pi within rounding."""
    rng = np.random.default_rng(5)
    n = 20_000
    p = rng.standard_normal((n, 3, 3))
    q = n // 4
    p[:q, 2] = (p[:q, 0] + (p[:q, 1] - p[:q, 0]) * rng.uniform(0, 1, (q, 1))
                + 1e-7 * rng.standard_normal((q, 3)))          # slivers: an angle near pi
    p[q:2 * q, 1] = p[q:2 * q, 0] + 1e-6 * rng.standard_normal((q, 3))   # needles
    x, y, z = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 2] - p[:, 1]
    s = np.sqrt((np.cross(x, y) ** 2).sum(axis=1))
    d = np.stack([(x * y).sum(1), -(x * z).sum(1), (y * z).sum(1)], axis=1)
    got = kn.triangle_angles_numpy(s, d[:, 0], d[:, 1], d[:, 2])
    ref = np.array([[math.atan2(a, b) for b in row] for a, row in zip(s, d)])
    ulp = np.sort(np.abs(got - ref) / np.spacing(ref), axis=1)
    assert ulp[:, 2].max() <= 4.0 and ulp[:, 1].max() <= 1.0, ulp.max(axis=0)
    big = np.abs(got - ref).argmax(axis=1)
    assert np.all((ref[np.arange(n), big] >= np.pi / 3 - 1e-9) | (ulp[:, 2] <= 1.0))
    np.testing.assert_allclose(got.sum(axis=1), np.pi, rtol=0, atol=4e-15)


def test_corner_angle_compiled_equals_numpy_and_python():
    """The compiled angle (inlined into the normals kernels), the numpy stand-in's and the
    plain Python function give the same bits."""
    import numba

    angle = kn._corner_angle_compiled()

    @numba.njit
    def loop(y, x, out):
        for i in range(len(y)):
            out[i] = angle(y[i], x[i])

    s, c = _angle_sample()
    out = np.empty_like(s)
    loop(s, c, out)
    assert kn.corner_angle_numpy(s, c).tobytes() == out.tobytes()
    py = np.array([kn.corner_angle(a, b) for a, b in zip(s[:5000], c[:5000])])
    assert py.tobytes() == out[:5000].tobytes()


def _spy(monkeypatch, module, name):
    calls = []
    real = getattr(module, name)
    monkeypatch.setattr(module, name, lambda *a: calls.append(1) or real(*a))
    return calls


@pytest.mark.parametrize("module, stand_in, run", [
    (kn, "_vertex_normals_numpy", lambda v, f: kn.vertex_normals(v, f)),
    (kn, "_valid_numpy", lambda v, f: kn.prepare(v, f)),
    (kn, "_bbox_numpy", lambda v, f: kn.prepare(v, f)),
    (fans, "_fan_numpy", lambda v, f: fans.fan_corner_normals(v, f, 30.0, kn.vertex_normals(v, f))),
    (geometry, "_area_and_degenerate_numpy", lambda v, f: geometry.face_areas(v, f)),
], ids=["vertex_normals", "valid", "bbox", "fans", "areas"])
def test_stand_in_only_while_cold_and_small(monkeypatch, module, stand_in, run):
    v, f = _base("box")
    calls = _spy(monkeypatch, module, stand_in)
    ready = [False]
    monkeypatch.setattr(jit, "is_ready", lambda *a: ready[0])
    monkeypatch.setattr(jit, "COLD_FACES", 10 ** 6)
    run(v, f)
    assert calls, "cold and small: the stand-in"
    calls.clear()
    monkeypatch.setattr(jit, "COLD_FACES", min(len(v), len(f)))     # not below
    run(v, f)
    assert not calls, "not small: compiled"
    monkeypatch.setattr(jit, "COLD_FACES", 0)
    run(v, f)
    assert not calls, "MESHTOOL_COLD_FACES=0: compiled"
    monkeypatch.setattr(jit, "COLD_FACES", 10 ** 6)
    ready[0] = True
    run(v, f)
    assert not calls, "compiled already: compiled"


def test_cold_faces_from_the_environment():
    code = "from meshtool.kernels import jit; print(jit.COLD_FACES)"
    run = [sys.executable, "-c", code]
    assert subprocess.run(run, env=cold_env(), capture_output=True, text=True,
                          check=True).stdout.split() == ["400000"]
    assert subprocess.run(run, env=cold_env(MESHTOOL_COLD_FACES=0), capture_output=True,
                          text=True, check=True).stdout.split() == ["0"]


def test_a_cold_bake_compiles_nothing_and_writes_the_compiled_bakes_bytes(tmp_path):
    """Fresh numba cache, default COLD_FACES: the stand-ins run, nothing compiles, and the
    files (a smooth sphere, a creased box: both without normals, so normals and crease fans
    are computed) are byte for byte those of a bake with every kernel compiled."""
    src = tmp_path / "src"
    src.mkdir()
    trimesh.creation.icosphere(subdivisions=3).export(src / "sphere.ply",
                                                      include_attributes=False)
    trimesh.creation.box().export(src / "box.ply", include_attributes=False)
    outs = {}
    for mode, env in (("cold", cold_env(NUMBA_CACHE_DIR=tmp_path / "empty-cache")),
                      ("compiled", cold_env(MESHTOOL_COLD_FACES=0))):
        out = tmp_path / mode
        n, names = kernel_misses(["bake", src / "sphere.ply", src / "box.ply", "-o", out, "-q"],
                                 env)
        if mode == "cold":
            assert n == 0, names
        outs[mode] = {p.name: p.read_bytes() for p in sorted(out.rglob("*.ply"))}
    assert len(outs["cold"]) == 2 and outs["cold"] == outs["compiled"]


def test_a_warm_process_compiles_nothing():
    """After ``meshtool warmup`` a second warmup (every command on the same meshes, stand-ins
    off) loads every kernel from the cache and compiles none."""
    env = cold_env(MESHTOOL_COLD_FACES=0)      # the suite's cache: the kernels it compiled
    subprocess.run([sys.executable, "-m", "meshtool", "warmup", "-q"], env=env, cwd=REPO,
                   check=True, capture_output=True)
    n, names = kernel_misses(["warmup", "-q"], env)
    assert n == 0, names
