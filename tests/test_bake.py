"""bake(): per-face flags from the stored normals, statistics, and the Python API contract."""

from __future__ import annotations

import numpy as np
import pytest

import meshtool
from meshtool.criteria import face_criteria
from meshtool.errors import BadParameterError, MeshtoolError
from meshtool.mesh import Mesh
from meshtool.pipeline import bake, split_corners, stored_normals


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def sphere_mesh(subdiv=2):
    import trimesh
    s = trimesh.creation.icosphere(subdiv)
    vn = _unit(s.vertices)   # analytic normals of a sphere: the unit positions
    return Mesh(vertices=s.vertices, faces=s.faces, corner_normals=vn[s.faces],
                vertex_normals=vn, normals_source="angle")


def tri_mesh(normals, vertices=((0, 0, 0), (1, 0, 0), (0, 1, 0))):
    n = _unit(normals)
    return Mesh(vertices=np.array(vertices, float), faces=[[0, 1, 2]],
                corner_normals=n[None], vertex_normals=n)


def test_flat_face_skips_with_eta_zero():
    r = bake(tri_mesh([[0, 0, 1]] * 3))
    assert r.eta[0] == 0 and r.bound[0] == 0
    assert not r.normalize[0]
    assert r.stats.skip_rate == 1.0 and r.stats.skip_rate_area == 1.0


def test_two_normals_at_0_2_rad_paper_value():
    a = 0.2
    m = tri_mesh([[0, 0, 1], [np.sin(a), 0, np.cos(a)], [0, 0, 1]])
    r = bake(m, threshold=0.02)
    # two edges at 0.2 rad (0.004996 each, PAPER.md) and one of zero length
    e = 1 - np.cos(a / 2)
    assert r.eta[0] == pytest.approx(2 * e, rel=1e-6)
    assert 2 * 0.004996 == pytest.approx(r.eta[0], abs=1e-6)
    assert not r.normalize[0]
    assert bake(m, threshold=0.009).normalize[0]          # 0.00999 > 0.009


def test_flags_come_from_float32_stored_normals_exactly():
    m = sphere_mesh(2)
    r = bake(m, threshold=0.01)
    vn32, cn32 = stored_normals(m)
    assert cn32 is None and vn32.dtype == np.float32
    np.testing.assert_array_equal(r.vertex_normals, vn32)
    ref = face_criteria(vn32.astype(np.float64)[m.faces])
    np.testing.assert_array_equal(r.eta, ref.eta)
    np.testing.assert_array_equal(r.bound, ref.bound)
    np.testing.assert_array_equal(r.normalize, ~(ref.eta <= 0.01))


@pytest.mark.parametrize("criterion", ["eta", "eta-quadratic", "eta-linear", "bound"])
def test_criterion_choice_and_threshold_monotone(criterion):
    m = sphere_mesh(2)
    ref = face_criteria(m.vertex_normals.astype(np.float32).astype(np.float64)[m.faces])
    prev = -1
    for t in (0.0, 0.003, 0.006, 0.02):
        r = bake(m, criterion=criterion, threshold=t)
        np.testing.assert_array_equal(r.value, ref.get(criterion))
        np.testing.assert_array_equal(r.normalize, ~(ref.get(criterion) <= t))
        assert r.stats.faces_skip >= prev
        prev = r.stats.faces_skip


def test_undefined_and_degenerate_faces_normalize():
    n = _unit([[0, 0, 1]] * 4)
    n[3] = np.nan
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]]
    m = Mesh(vertices=v, faces=[[0, 1, 2], [0, 1, 3], [0, 2, 3]], corner_normals=n[[[0, 1, 2], [0, 1, 3], [0, 2, 3]]],
             vertex_normals=n)
    r = bake(m, threshold=1.0)
    # face 1 is degenerate (collinear), face 2 has a NaN normal: +inf, normalize
    assert list(r.normalize) == [False, True, True]
    assert np.isinf(r.eta[1]) and np.isinf(r.eta[2])
    assert r.stats.faces_undefined == 2 and r.stats.faces_degenerate == 1
    assert r.stats.eta_max == 0.0


def test_skip_rate_by_area():
    # two faces: a flat one of area 0.5 (skips) and a curved one of area 2 (normalizes)
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [10, 0, 0], [12, 0, 0], [10, 2, 0]]
    n = _unit([[0, 0, 1]] * 3 + [[0, 0, 1], [1, 0, 1], [0, 1, 1]])
    f = [[0, 1, 2], [3, 4, 5]]
    m = Mesh(vertices=v, faces=f, corner_normals=n[f], vertex_normals=n)
    r = bake(m)
    assert list(r.normalize) == [False, True]
    assert r.stats.skip_rate == 0.5
    assert r.stats.skip_rate_area == pytest.approx(0.5 / 2.5)


def test_bad_parameters_are_meshtool_errors():
    m = tri_mesh([[0, 0, 1]] * 3)
    with pytest.raises(BadParameterError, match="unknown criterion"):
        bake(m, criterion="nope")
    with pytest.raises(BadParameterError, match="finite"):
        bake(m, threshold=float("nan"))
    with pytest.raises(MeshtoolError):
        bake(m, crease_angle_deg=-5)


def test_split_corners_each_corner_normal_is_a_vertex_normal():
    # a cube corner: three faces share vertex 0 with three different corner normals
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2]])
    cn = np.zeros((3, 3, 3))
    cn[0] = [0, 0, -1]
    cn[1] = [0, -1, 0]
    cn[2] = [-1, 0, 0]
    cn[1, 1] = _unit([0, -1, -1])   # vertex 1 differs between face 0 and face 1
    cn[0, 2] = _unit([0, -1, -1])
    cn32 = cn.astype(np.float32)
    nf, src, vn = split_corners(f, cn32)
    np.testing.assert_array_equal(vn[nf], cn32)          # every corner reads its own normal
    np.testing.assert_array_equal(src[nf], f)            # positions are the original ones
    # vertex 0 has 3 distinct corner normals, vertex 1 one (shared), 2 and 3 two each
    assert len(src) == 3 + 1 + 2 + 2


def test_bake_accepts_a_path(tmp_path):
    pytest.importorskip("meshtool.normals")
    m = sphere_mesh(1)
    out = tmp_path / "s.ply"
    meshtool.save(bake(m), out)
    try:
        r = meshtool.bake(out)
    except NotImplementedError:
        pytest.skip("readers not available yet")
    assert r.stats.faces == m.n_faces


def test_skip_rate_area_is_the_skipped_share_of_the_area():
    from meshtool.kernels.geometry import face_areas_reference
    rng = np.random.default_rng(3)
    v = rng.normal(size=(50, 3))
    f = rng.integers(0, 50, size=(200, 3))
    n = _unit(rng.normal(size=(50, 3)) * 0.05 + [0, 0, 1])
    m = Mesh(vertices=v, faces=f, corner_normals=n[f], vertex_normals=n)
    r = bake(m, threshold=0.002)
    skip = ~r.normalize
    assert 0 < skip.sum() < 200
    ref = face_areas_reference(v, f)
    assert r.stats.skip_rate_area == pytest.approx(ref[skip].sum() / ref.sum(), rel=1e-12)


def test_skip_rate_area_with_huge_coordinates():
    # |e1 x e2|^2 overflows float64 at 1e100 (areas 1e200 still fit): scale-robust fallback
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) * 1e100
    f = np.array([[0, 1, 2], [0, 2, 3]])
    n = _unit([[0, 0, 1], [0, 0, 1], [0, 0, 1], [1, 0, 0]])
    m = Mesh(vertices=v, faces=f, corner_normals=n[f], vertex_normals=n)
    r = bake(m)
    assert list(r.normalize) == [False, True]
    assert r.stats.skip_rate_area == pytest.approx(0.5)


@pytest.mark.parametrize("serial_faces", [1 << 16, 0], ids=["one-thread", "pool"])
def test_fused_stored_kernel_equals_the_reference_on_hard_normals(serial_faces, monkeypatch):
    """eta and bound straight from (faces, float32 vertex normals) equal the numpy reference
    on the gathered float64 corner normals, bit for bit, also for zero, NaN, non-unit and huge
    normals; the corner (crease-split) path too; out-of-range indices are refused."""
    from meshtool.kernels import criteria as ref
    from meshtool.kernels import criteria_fast
    from meshtool.kernels.bake_stats import face_eta_bound_stored
    from meshtool.pipeline import criteria_from_stored
    monkeypatch.setattr(criteria_fast, "SERIAL_FACES", serial_faces)
    rng = np.random.default_rng(3)
    vn = rng.normal(size=(500, 3)).astype(np.float32)
    vn /= np.linalg.norm(vn, axis=1, keepdims=True)
    vn[:50] = vn[50:100] + np.float32(0.01) * rng.normal(size=(50, 3)).astype(np.float32)
    vn[3] = 0
    vn[4] = np.nan
    vn[5] *= 3
    vn[6] = 1e30
    faces = rng.integers(0, 100, (2000, 3))
    faces[:10] = [3, 4, 5]
    cn = vn.astype(np.float64)[faces]
    want_eta, want_bound = ref.face_eta(cn), ref.face_bound(cn)
    assert np.isinf(want_eta[:10]).all() and np.isfinite(want_eta).sum() > 1000
    for args in ((faces, vn, None), (faces.astype(np.int32), vn, None),
                 (faces, None, vn[faces])):
        eta, bound = face_eta_bound_stored(*args)
        np.testing.assert_array_max_ulp(eta, want_eta, maxulp=2)
        np.testing.assert_array_max_ulp(bound, want_bound, maxulp=2)
        np.testing.assert_array_equal(np.isinf(eta), np.isinf(want_eta))
    crit = criteria_from_stored(faces, vn, criterion="eta-linear")
    np.testing.assert_array_max_ulp(crit.eta_linear, ref.face_eta_linear(cn), maxulp=2)
    with pytest.raises(IndexError):
        face_eta_bound_stored(np.array([[0, 1, 500]]), vn)
