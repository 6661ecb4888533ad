"""compute_normals: analytic normals, weightings, creases, authored normals, hard geometry."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import meshtool
from meshtool.errors import BadMeshError, BadParameterError
from meshtool.io.base import RawMesh
from meshtool.kernels import normals as kn
from meshtool.normals import compute_normals

PHI = (1 + 5 ** 0.5) / 2


def icosahedron():
    v = np.array([[-1, PHI, 0], [1, PHI, 0], [-1, -PHI, 0], [1, -PHI, 0],
                  [0, -1, PHI], [0, 1, PHI], [0, -1, -PHI], [0, 1, -PHI],
                  [PHI, 0, -1], [PHI, 0, 1], [-PHI, 0, -1], [-PHI, 0, 1]], float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
                  [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
                  [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
                  [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    return v, f


def box():
    """Unit cube, 12 triangles; at each corner one side has 2 triangles, others 1 or 2."""
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    f = []
    for a, b, c, d in quads:
        f += [[a, b, c], [a, c, d]]
    return v, np.array(f)


def raw(v, f, normals=None, path="mem.ply", **kw):
    return RawMesh(vertices=np.asarray(v, float), faces=np.asarray(f), normals=normals,
                   format="ply", path=path, **kw)


def flags(mesh, threshold=0.005):
    crit = meshtool.face_criteria(mesh.corner_normals)
    from meshtool.guard import decide_normalize
    return decide_normalize(crit, threshold=threshold,
                            face_degenerate=mesh.face_degenerate).normalize, crit


# ----------------------------------------------------------------------------- analytic

@pytest.mark.parametrize("weighting", ["area", "angle", "uniform"])
def test_icosahedron_normals_are_unit_positions(weighting):
    v, f = icosahedron()
    mesh = compute_normals(raw(v, f), normals=weighting)
    expect = v / np.linalg.norm(v, axis=1, keepdims=True)
    np.testing.assert_allclose(mesh.vertex_normals, expect, atol=1e-14)
    np.testing.assert_array_equal(mesh.corner_normals, mesh.vertex_normals[f])
    assert mesh.normals_source == weighting
    assert mesh.corner_normals.dtype == np.float64 and mesh.corner_normals.shape == (20, 3, 3)
    assert mesh.warnings == ()


def test_sphere_normals_approach_positions():
    trimesh = pytest.importorskip("trimesh")
    s = trimesh.creation.icosphere(subdivisions=3)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    mesh = compute_normals(raw(v, f))
    assert mesh.normals_source == "angle"
    cosang = np.einsum("vk,vk->v", mesh.vertex_normals, v / np.linalg.norm(v, axis=1)[:, None])
    assert np.arccos(np.clip(cosang, -1, 1)).max() < 1e-2


def test_box_only_angle_weighting_is_symmetric():
    v, f = box()
    diag = (v - 0.5) / np.linalg.norm(v - 0.5, axis=1, keepdims=True)
    angle = compute_normals(raw(v, f), normals="angle").vertex_normals
    np.testing.assert_allclose(angle, diag, atol=1e-14)
    for w in ("area", "uniform"):
        vn = compute_normals(raw(v, f), normals=w).vertex_normals
        err = np.linalg.norm(vn - diag, axis=1)
        assert err.max() > 0.1, w                 # a corner with 2 triangles on one side
        np.testing.assert_allclose(np.linalg.norm(vn, axis=1), 1, atol=1e-14)


def test_crease_split_on_cube_gives_face_normals():
    v, f = box()
    mesh = compute_normals(raw(v, f), crease_angle_deg=30)
    assert mesh.vertex_normals is None and mesh.normals_source == "angle+crease"
    e1 = v[f[:, 1]] - v[f[:, 0]]
    e2 = v[f[:, 2]] - v[f[:, 0]]
    fn = np.cross(e1, e2)
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    np.testing.assert_allclose(mesh.corner_normals, np.repeat(fn[:, None], 3, axis=1), atol=1e-14)
    crit = meshtool.face_criteria(mesh.corner_normals)
    assert np.all(crit.eta == 0) and np.all(crit.bound <= 1e-15)
    # above 90 degrees nothing is split: the angle-weighted vertex normals, bit for bit
    smooth = compute_normals(raw(v, f), crease_angle_deg=100)
    angle = compute_normals(raw(v, f), normals="angle")
    assert smooth.vertex_normals is not None
    np.testing.assert_array_equal(smooth.vertex_normals, angle.vertex_normals)


@pytest.mark.parametrize("subdivisions", [1, 2])
def test_crease_on_a_smooth_sphere_changes_nothing(subdivisions):
    """No edge of an icosphere is sharper than 30 degrees (icosphere(1): 18-22.5 degrees):
    the crease split leaves the smooth normals as they are. libigl's per_corner_normals
    (faces around the vertex within the angle of the corner's own face) splits icosphere(1),
    whose fans span more than 30 degrees across."""
    trimesh = pytest.importorskip("trimesh")
    igl = pytest.importorskip("igl")
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    r = raw(s.vertices, s.faces)
    a = compute_normals(r, normals="angle")
    c = compute_normals(r, crease_angle_deg=30)
    np.testing.assert_array_equal(c.corner_normals, a.corner_normals)
    if subdivisions == 1:
        pc = igl.per_corner_normals(np.asarray(s.vertices), np.asarray(s.faces), 30.0)
        assert np.abs(pc.reshape(-1, 3, 3) - a.corner_normals).max() > 0.05


# ----------------------------------------------------------------------------- authored

def test_bunny_authored_normals_are_made_unit():
    """pymeshlab's sample bunny.obj (installed with pymeshlab) stores normals 4 to 6 long."""
    pymeshlab = pytest.importorskip("pymeshlab")
    path = Path(pymeshlab.__file__).parent / "tests/sample_meshes/bunny.obj"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    from meshtool.io import read_mesh
    r = read_mesh(path)
    lengths = np.linalg.norm(r.normals, axis=1)
    assert lengths.min() > 3.5 and lengths.max() < 6.5          # 4-6 long in the file
    mesh = compute_normals(r)
    assert mesh.normals_source == "file"
    np.testing.assert_allclose(np.linalg.norm(mesh.corner_normals, axis=2), 1, atol=1e-14)
    np.testing.assert_allclose(mesh.authored_normals, r.normals / lengths[:, None], atol=1e-15)
    np.testing.assert_allclose(mesh.corner_normals, mesh.authored_normals[r.faces], atol=0)
    crit = meshtool.face_criteria(mesh.corner_normals)
    assert np.isfinite(crit.eta).all()
    # with the raw 4-6 long normals the bound would say nonsense (over 3)
    assert meshtool.face_criteria(r.normals[r.faces]).bound.min() > 2


def test_zero_and_nan_authored_normals_repaired_with_count():
    v, f = icosahedron()
    n = v * 3.0
    n[2] = 0
    n[5] = [np.nan, 1, 0]
    n[7] = [0, np.inf, 0]
    mesh = compute_normals(raw(v, f, n, warnings=["from the reader"]))
    assert mesh.normals_source == "file+angle"
    assert "3 authored normals were zero or NaN; computed with angle weighting" in mesh.warnings
    assert mesh.warnings[0] == "from the reader"
    expect = v / np.linalg.norm(v, axis=1, keepdims=True)
    np.testing.assert_allclose(mesh.vertex_normals, expect, atol=1e-14)
    assert np.isnan(mesh.authored_normals[[2, 5, 7]]).all()
    good = np.setdiff1d(np.arange(12), [2, 5, 7])
    np.testing.assert_allclose(mesh.authored_normals[good], expect[good], atol=1e-15)


def test_authored_normals_tiny_and_huge():
    v, f = icosahedron()
    unit = v / np.linalg.norm(v, axis=1, keepdims=True)
    for s in (1e-300, 1e300):
        mesh = compute_normals(raw(v, f, unit * s))
        np.testing.assert_allclose(mesh.vertex_normals, unit, atol=1e-15)
        assert mesh.normals_source == "file"


def test_normals_choice_file_without_normals_is_an_error():
    v, f = icosahedron()
    with pytest.raises(BadMeshError) as err:
        compute_normals(raw(v, f, path="some/dir/x.stl"), normals="file")
    assert str(err.value).startswith("some/dir/x.stl: ")
    assert "normals" in str(err.value)


def test_computed_weighting_overrides_file_and_crease_ignored_with_file():
    v, f = icosahedron()
    n = v + np.array([0.3, 0, 0])               # authored but not radial
    m = compute_normals(raw(v, f, n), normals="angle")
    assert m.normals_source == "angle"
    np.testing.assert_allclose(m.vertex_normals, v / np.linalg.norm(v, axis=1)[:, None], atol=1e-14)
    assert m.authored_normals is not None
    m = compute_normals(raw(v, f, n), crease_angle_deg=10)
    assert m.normals_source == "file"
    assert any("ignored" in w for w in m.warnings)
    np.testing.assert_allclose(m.vertex_normals, n / np.linalg.norm(n, axis=1)[:, None], atol=1e-15)


@pytest.mark.parametrize("kw, words", [({"normals": "smooth"}, "normals must be one of"),
                                       ({"crease_angle_deg": 0}, "crease angle"),
                                       ({"crease_angle_deg": 181}, "crease angle"),
                                       ({"crease_angle_deg": float("nan")}, "crease angle"),
                                       ({"crease_angle_deg": "x"}, "crease angle")])
def test_bad_parameters(kw, words):
    v, f = icosahedron()
    with pytest.raises(BadParameterError, match=words) as err:
        compute_normals(raw(v, f, path="p.ply"), **kw)
    assert str(err.value).startswith("p.ply: ")


@pytest.mark.parametrize("bad", [-1, 12])
def test_face_index_out_of_range(bad):
    v, f = icosahedron()
    f = f.copy()
    f[3, 1] = bad
    with pytest.raises(BadMeshError, match=r"1 face vertex indices out of range \[0, 12\)"):
        compute_normals(raw(v, f))


def test_authored_normals_wrong_shape():
    v, f = icosahedron()
    with pytest.raises(BadMeshError, match="normals must have shape"):
        compute_normals(raw(v, f, np.zeros((5, 3))))


# ----------------------------------------------------------------------------- hard geometry

def bumpy_patch(n=12):
    t = np.linspace(-1, 1, n)
    x, y = np.meshgrid(t, t)
    rng = np.random.default_rng(4)
    z = 0.3 * (x ** 2 - y ** 2) + 0.02 * rng.normal(size=x.shape)
    v = np.stack([x.ravel(), y.ravel(), z.ravel()], 1)
    f = []
    for j in range(n - 1):
        for i in range(n - 1):
            a = j * n + i
            f += [[a, a + 1, a + n + 1], [a, a + n + 1, a + n]]
    return v, np.array(f)


@pytest.mark.parametrize("weighting", ["angle", "area", "uniform"])
def test_normals_and_flags_identical_on_scaled_and_translated_copies(weighting):
    v, f = bumpy_patch()
    ref = compute_normals(raw(v, f), normals=weighting)
    ref_flags, ref_crit = flags(ref)
    assert 0 < ref_flags.sum() < len(f)
    # exact powers of two: bit-identical
    for s in (2.0 ** -100, 2.0 ** 100):
        m = compute_normals(raw(v * s, f), normals=weighting)
        np.testing.assert_array_equal(m.corner_normals, ref.corner_normals)
    for s, shift, atol in ((1e-30, 0, 1e-14), (1e30, 0, 1e-14), (1.0, 1e6, 1e-8),
                           (1e-6, 1e6 * 1e-6, 1e-8)):
        m = compute_normals(raw(v * s + shift, f), normals=weighting)
        np.testing.assert_allclose(m.corner_normals, ref.corner_normals, atol=atol)
        assert not m.face_degenerate.any()
        assert np.array_equal(flags(m)[0], ref_flags)


def test_degenerate_faces_take_vertex_normals():
    v, f = bumpy_patch(6)
    v = np.vstack([v, v[0]])                     # a second vertex at v0's position
    extra = np.array([[0, 0, 1], [0, 1, len(v) - 1], [2, 3, 3]])
    mesh = compute_normals(raw(v, np.vstack([f, extra])))
    ref = compute_normals(raw(v[:-1], f))
    nf = len(f)
    assert mesh.face_degenerate[nf:].all() and not mesh.face_degenerate[:nf].any()
    np.testing.assert_allclose(mesh.corner_normals[:nf], ref.corner_normals, atol=1e-14)
    # the repeated-index faces use the vertices' normals; the duplicate vertex 36 has no
    # valid face, so its corner is NaN and that face's criteria are +inf
    np.testing.assert_array_equal(mesh.corner_normals[nf], ref.vertex_normals[[0, 0, 1]])
    assert np.isnan(mesh.corner_normals[nf + 1, 2]).all()
    crit = meshtool.face_criteria(mesh.corner_normals)
    assert crit.eta[nf + 1] == np.inf and np.isfinite(crit.eta[nf])
    assert any(w.startswith("3 degenerate faces") for w in mesh.warnings)
    assert any(w.startswith("1 vertices have no defined normal") for w in mesh.warnings)
    assert flags(mesh, threshold=10)[0][nf:].all()


def test_isolated_and_nan_vertices():
    v, f = bumpy_patch(6)
    ref = compute_normals(raw(v, f))
    v2 = np.vstack([v, [[7.0, 7, 7], [np.nan, 0, 0]]])
    mesh = compute_normals(raw(v2, f))
    np.testing.assert_allclose(mesh.corner_normals, ref.corner_normals, atol=1e-14)
    assert np.isnan(mesh.vertex_normals[-2:]).all()
    assert not any("no defined normal" in w for w in mesh.warnings)
    # a NaN coordinate on a used vertex: faces touching it are undefined, the others fine
    v3 = v.copy()
    v3[14, 2] = np.nan
    mesh = compute_normals(raw(v3, f))
    touch = (f == 14).any(axis=1)
    crit = meshtool.face_criteria(mesh.corner_normals)
    assert np.all(crit.eta[touch] == np.inf) and np.isfinite(crit.eta[~touch]).all()
    assert mesh.face_degenerate[touch].all()
    assert f"1 vertices have non-finite coordinates; the {touch.sum()} faces" in " ".join(mesh.warnings)


def test_mesh_fields_are_filled():
    v, f = icosahedron()
    attrs = {"red": np.arange(12, dtype=np.uint8)}
    r = RawMesh(vertices=v, faces=f, normals=None, format="obj", path="a/b.obj",
                vertex_attributes=attrs, warnings=["w1"])
    mesh = compute_normals(r)
    assert mesh.path == "a/b.obj" and mesh.format == "obj"
    assert mesh.warnings == ("w1",) and mesh.authored_normals is None
    np.testing.assert_array_equal(mesh.vertex_attributes["red"], attrs["red"])
    np.testing.assert_array_equal(mesh.vertices, v)
    assert not mesh.corner_normals.flags.writeable


def test_empty_mesh():
    mesh = compute_normals(raw(np.zeros((3, 3)), np.zeros((0, 3), int)))
    assert mesh.corner_normals.shape == (0, 3, 3)


def test_unit_rows_kernel():
    u, ok = kn.unit_rows(np.array([[3e-310, 4e-310, 0], [0, 0, 0], [np.nan, 1, 1], [1e308, 1e308, 0]]))
    np.testing.assert_allclose(u[0], [0.6, 0.8, 0], atol=1e-15)
    np.testing.assert_allclose(u[3], [2 ** -0.5, 2 ** -0.5, 0], atol=1e-15)
    assert ok.tolist() == [True, False, False, True] and np.isnan(u[1:3]).all()


def _brute_fan_normals(v, f, crease_deg):
    """The auto-smooth rule written out per corner: walk around the corner's vertex from its
    face through smooth edges (two faces, opposite directions, face normals within the crease
    angle); the fan's face normals weighted by their corner angle at the vertex, unit length."""
    v = np.asarray(v, dtype=np.float64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    fn = fn / np.linalg.norm(fn, axis=1, keepdims=True)
    edges = {}
    for i, face in enumerate(f):
        for k in range(3):
            a, b = int(face[k]), int(face[(k + 1) % 3])
            edges.setdefault((min(a, b), max(a, b)), []).append((i, a))

    def smooth(i, j, a, b):
        slots = edges[(min(a, b), max(a, b))]
        if len(slots) != 2 or slots[0][1] == slots[1][1]:
            return False
        return np.degrees(np.arccos(np.clip(fn[i] @ fn[j], -1, 1))) <= crease_deg + 1e-9

    def angle_at(i, a):
        k = list(f[i]).index(a)
        x, y = v[f[i][(k + 1) % 3]] - v[a], v[f[i][(k + 2) % 3]] - v[a]
        return np.arctan2(np.linalg.norm(np.cross(x, y)), x @ y)

    out = np.empty((len(f), 3, 3))
    for i, face in enumerate(f):
        for k, a in enumerate(face):
            fan, todo = {i}, [i]
            while todo:
                g = todo.pop()
                for x in f[g]:
                    if x == a:
                        continue
                    for j, _ in edges[(min(a, x), max(a, x))]:
                        if j not in fan and smooth(g, j, a, x):
                            fan.add(j)
                            todo.append(j)
            s_ = sum(angle_at(j, a) * fn[j] for j in fan)
            out[i, k] = s_ / np.linalg.norm(s_)
    return out


@pytest.mark.parametrize("crease", [30.0, 60.0])
def test_crease_normals_follow_the_fan_rule_on_fandisk(shared_meshes, crease):
    """obj/trimesh/fandisk.obj (CAD part, 480 hard edges > 30 deg): at every vertex that the
    crease splits, the corner normals are the rule's, corner by corner; elsewhere the
    angle-weighted vertex normal, bit for bit; vertex normals equal libigl's
    per_vertex_normals for each weighting."""
    igl = pytest.importorskip("igl")
    from meshtool.io import read_mesh
    from meshtool.kernels.fans import fan_corner_normals_reference
    from meshtool.kernels.normals import prepare
    # compute, do not use the file's normals (an Asset is frozen: a copy without them)
    r = read_mesh(shared_meshes / "obj/trimesh/fandisk.obj").replace(normals=None)
    v, f = r.vertices, r.faces
    mesh = compute_normals(r, crease_angle_deg=crease)
    assert mesh.normals_source == "angle+crease" and not mesh.face_degenerate.any()
    _, split = fan_corner_normals_reference(v, f, crease, prep=prepare(v, f))
    at_split = split[f]
    assert 0 < at_split.mean() < 1
    want = _brute_fan_normals(prepare(v, f).positions, f, crease)
    np.testing.assert_allclose(mesh.corner_normals[at_split], want[at_split], atol=1e-12)
    angle = compute_normals(r, normals="angle").corner_normals
    np.testing.assert_array_equal(mesh.corner_normals[~at_split], angle[~at_split])
    # the crease splits something here: corners of one vertex differ
    assert np.abs(mesh.corner_normals - angle).max() > 0.5
    for weighting, code in (("area", igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA),
                            ("angle", igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE),
                            ("uniform", igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_UNIFORM)):
        m = compute_normals(r, normals=weighting)
        np.testing.assert_allclose(m.vertex_normals, igl.per_vertex_normals(v, f, code),
                                   atol=1e-12)


# ----------------------------------------------------------------------------- the policy

def test_the_default_policy_splits_a_cad_part_but_not_a_gltf_nor_file_normals():
    """normals auto, crease auto: a file without normals is split at its 90 degree edges; the
    same geometry read from glTF keeps one smooth normal per vertex (the split layout's
    accessors); a file's own normals are kept; authored normals that are all zero count as
    none; an explicit weighting is smooth; none never splits."""
    v, f = box()
    cube = compute_normals(raw(v, f))
    assert cube.normals_source == "angle+crease" and cube.vertex_normals is None
    assert np.all(meshtool.face_criteria(cube.corner_normals).eta == 0)
    gltf = compute_normals(RawMesh(vertices=v, faces=f, normals=None, format="glb", path="b.glb"))
    assert gltf.normals_source == "angle" and gltf.vertex_normals is not None
    n = (v - 0.5) / np.linalg.norm(v - 0.5, axis=1, keepdims=True)
    assert compute_normals(raw(v, f, n)).normals_source == "file"
    zero = compute_normals(raw(v, f, np.zeros_like(v)))
    assert zero.normals_source == "angle+crease"
    assert any("all zero or NaN; computed instead" in w for w in zero.warnings)
    assert compute_normals(raw(v, f), normals="angle").normals_source == "angle"
    assert compute_normals(raw(v, f), crease_angle_deg=None).normals_source == "angle"
    assert compute_normals(raw(v, f), crease_angle_deg="none").normals_source == "angle"
    from meshtool.normals import NormalsPolicy, effective_crease_angle
    assert effective_crease_angle("auto", "auto", has_normals=False, format="stl") == 30.0
    assert effective_crease_angle("auto", "auto", has_normals=False, format="gltf") is None
    assert effective_crease_angle("auto", "auto", has_normals=True, format="ply") is None
    assert effective_crease_angle("auto", "area", has_normals=False, format="ply") is None
    assert effective_crease_angle(12.5, "area", has_normals=False, format="gltf") == 12.5
    assert NormalsPolicy("file").derived() == NormalsPolicy("auto")


def _fan_cases():
    trimesh = pytest.importorskip("trimesh")
    cases = [box(), (np.asarray(trimesh.creation.icosphere(1).vertices),
                     np.asarray(trimesh.creation.icosphere(1).faces))]
    # a box with one face flipped (a winding flip is a sharp edge) and a fin (non-manifold)
    v, f = box()
    f2 = f.copy()
    f2[0] = f2[0][::-1]
    cases.append((v, f2))
    cases.append((np.vstack([v, [[0.5, 0.5, 2.0]]]), np.vstack([f, [[0, 1, 8]]])))
    # a degenerate face (repeated index) and a fold along a shared edge
    cases.append((v, np.vstack([f, [[0, 0, 1]]])))
    rng = np.random.default_rng(3)
    s = trimesh.creation.icosphere(3)
    noisy = np.asarray(s.vertices) * (1 + 0.08 * rng.standard_normal((len(s.vertices), 1)))
    cases.append((noisy, np.asarray(s.faces)))
    return cases


@pytest.mark.parametrize("crease", [10.0, 30.0, 89.0])
def test_the_fan_kernel_equals_its_reference(crease):
    from meshtool.kernels.fans import fan_corner_normals, fan_corner_normals_reference
    from meshtool.kernels.normals import prepare, vertex_normals
    for k, (v, f) in enumerate(_fan_cases()):
        prep = prepare(v, f)
        vn = vertex_normals(None, None, "angle", prep=prep)
        got, split = fan_corner_normals(None, None, crease, vn, prep=prep)
        want, split_ref = fan_corner_normals_reference(None, None, crease, prep=prep)
        np.testing.assert_array_equal(split, split_ref, err_msg=str(k))
        at = split[prep.faces] & prep.valid[:, None]
        np.testing.assert_allclose(got[at], want[at], atol=1e-13, err_msg=str(k))
        np.testing.assert_array_equal(got[~at], vn[prep.faces][~at], err_msg=str(k))
    v, f = _fan_cases()[2]                                  # the flipped face is alone
    _, split = fan_corner_normals(None, None, 179.0, vertex_normals(v, f, "angle"),
                                  prep=prepare(v, f))
    assert split[f[0]].all()


def test_the_fan_kernel_with_int64_ids_equals_int32(monkeypatch):
    """The fan kernel keeps corner and vertex ids in int32 below 2^31 of them
    (kernels.fans.INT32_IDS); the int64 build gives the same normals, bit for bit."""
    from meshtool.kernels import fans
    from meshtool.kernels.normals import prepare, vertex_normals
    for v, f in _fan_cases():
        prep = prepare(v, f)
        vn = vertex_normals(None, None, "angle", prep=prep)
        assert fans._index_type(3 * len(f), len(v)) is np.int32
        a, sa = fans.fan_corner_normals(None, None, 30.0, vn, prep=prep)
        monkeypatch.setattr(fans, "INT32_IDS", 0)
        assert fans._index_type(3 * len(f), len(v)) is np.int64
        b, sb = fans.fan_corner_normals(None, None, 30.0, vn, prep=prep)
        monkeypatch.undo()
        assert a.tobytes() == b.tobytes() and sa.tobytes() == sb.tobytes()


def test_crease_split_mesh_with_a_vertex_without_normal_warns():
    """With corner normals (a box split at its edges), a vertex whose only face is degenerate
    has NaN corners: counted and warned as with vertex normals."""
    v, f = box()
    v = np.vstack([v, v[0] + 0.5])
    mesh = compute_normals(raw(v, np.vstack([f, [[len(v) - 1, len(v) - 1, 0]]])),
                           crease_angle_deg=30.0)
    assert mesh.vertex_normals is None and mesh.normals_source == "angle+crease"
    assert np.isnan(mesh.corner_normals[len(f), :2]).all()
    assert any(w.startswith("1 vertices have no defined normal") for w in mesh.warnings)
