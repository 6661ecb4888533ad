"""LOD chains and their statistics (meshtool.lod): analytic cases, brute force, errors, CLI."""

from __future__ import annotations

import doctest
import json

import numpy as np
import pytest
import trimesh

import meshtool
from meshtool import lod as L
from meshtool.criteria import face_criteria
from meshtool.errors import BadParameterError
from meshtool.guard import decide_normalize
from meshtool.mesh import Mesh


def _mesh(tm, path=None, method="angle") -> Mesh:
    """A Mesh from trimesh arrays with smooth normals of ``method`` weighting (a Mesh given to
    the chain is its original level as it is, like a Mesh given to bake)."""
    from meshtool.io.base import RawMesh
    from meshtool.normals import compute_normals
    raw = RawMesh(vertices=np.asarray(tm.vertices, dtype=np.float64),
                  faces=np.asarray(tm.faces, dtype=np.int64), normals=None, format="ply",
                  path=path or "<test>")
    return compute_normals(raw, normals=method, crease_angle_deg=None)


def _bumpy_sphere(sub=2):
    s = trimesh.creation.icosphere(subdivisions=sub)
    v = np.asarray(s.vertices)
    r = 1 + 0.1 * np.sin(3 * v[:, 0]) * np.cos(2 * v[:, 1])
    return trimesh.Trimesh(v * r[:, None], s.faces, process=False)


def _grid(n=8):
    """An n x n flat grid in z = 0, two triangles per cell: every normal is (0, 0, 1)."""
    x, y = np.meshgrid(np.arange(n + 1.0), np.arange(n + 1.0))
    v = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    f = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    return trimesh.Trimesh(v, f, process=False)


@pytest.fixture(scope="module")
def sphere_stats():
    mesh = _mesh(_bumpy_sphere(2))
    chain = L.lod_chain(mesh, ratios=(1 / 2, 1 / 4), refine=(1,))
    return chain, L.lod_statistics(chain, thresholds=(0.001, 0.005, 0.02))


def test_flat_grid_every_level_skips_everything():
    # Flat: every corner normal is +z, so eta = bound = eta_quad = 0 and eta_lin = -0.018 on
    # every face of every level (simplification and Loop subdivision keep the plane flat).
    st = L.lod_statistics(_mesh(_grid(8)), ratios=(1 / 2,), refine=(1,), thresholds=(0.0, 0.001))
    assert [lv.kind for lv in st.levels] == ["simplified", "original", "refined"]
    for lv in st.levels:
        assert lv.angle_median_deg == 0.0 and lv.angle_p95_deg == 0.0
        assert lv.distributions["eta"].quantiles["p99"] == 0.0
        for r in lv.rates:
            assert r.skip_count == lv.faces, (lv.name, r)
            assert r.skip_rate == 1.0 and r.skip_area_rate == pytest.approx(1.0, abs=1e-12)
            assert r.false_skip_count == 0
    assert st.levels[1].faces == 128 and st.levels[1].area == pytest.approx(64.0)
    assert st.levels[2].faces == 4 * 128


def test_loop_refinement_counts_on_closed_sphere():
    # Loop subdivision of a closed triangle mesh: F' = 4F, V' = V + E = V + 3F/2.
    st = L.lod_statistics(_mesh(trimesh.creation.icosphere(1)), ratios=(), refine=(1, 2),
                          thresholds=(0.005,))
    assert [(lv.name, lv.faces, lv.vertices) for lv in st.levels] == [
        ("original", 80, 42), ("loop x1", 320, 162), ("loop x2", 1280, 642)]
    # refining halves the angles between neighbouring normals (about)
    a = [lv.angle_median_deg for lv in st.levels]
    assert a[0] > 1.8 * a[1] > 1.8 * 1.8 * a[2]


def test_simplified_levels_near_target(sphere_stats):
    chain, st = sphere_stats
    f0 = next(lv.faces for lv in st.levels if lv.kind == "original")
    assert f0 == 320
    for lv in st.levels:
        if lv.kind == "simplified":
            target = round(lv.ratio * f0)
            assert abs(lv.faces - target) <= max(2, 0.05 * target), (lv.name, lv.faces)
    assert [lv.faces for lv in st.levels] == sorted(lv.faces for lv in st.levels)
    assert [lv.name for lv in st.levels] == ["1/4", "1/2", "original", "loop x1"]


@pytest.mark.parametrize("method", ["angle", "area"])
@pytest.mark.parametrize("source", ["mesh", "file", "soup file"])
def test_normals_recomputed_per_level_with_the_same_method(tmp_path, source, method):
    import igl
    tm = _bumpy_sphere(1)
    if source == "mesh":
        src = _mesh(tm, method=method)
    else:
        if source == "soup file":                           # 3 vertices per face: welded first
            tm = trimesh.Trimesh(np.asarray(tm.vertices)[tm.faces].reshape(-1, 3),
                                 np.arange(3 * len(tm.faces)).reshape(-1, 3), process=False)
        src = _write_ply(tmp_path / "m.ply", tm)
    chain = L.lod_chain(src, ratios=(1 / 2,), refine=(1,), normals=method)
    weight = {"angle": igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE,
              "area": igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA}[method]
    assert [lv.mesh.n_faces for lv in chain.levels] == [40, 80, 320]
    for lv in chain.levels:
        m = lv.mesh
        # derived levels welded (closed); the original is the file as the bake reads it
        soup = source == "soup file" and lv.kind == "original"
        assert m.n_vertices == (240 if soup else {40: 22, 80: 42, 320: 162}[m.n_faces])
        n = igl.per_vertex_normals(np.ascontiguousarray(m.vertices), np.ascontiguousarray(m.faces),
                                   weight)
        np.testing.assert_allclose(m.corner_normals, n[m.faces], atol=1e-9, err_msg=lv.name)


def test_rates_match_brute_force(sphere_stats):
    chain, st = sphere_stats
    for level, s in zip(chain.levels, st.levels):
        m = level.mesh
        crit = face_criteria(m.corner_normals.astype(np.float32).astype(np.float64))  # stored
        area = trimesh.Trimesh(m.vertices, m.faces, process=False).area_faces
        assert s.faces == m.n_faces and s.vertices == m.n_vertices
        for r in s.rates:
            dec = decide_normalize(crit, criterion=r.criterion, threshold=r.threshold,
                                   face_degenerate=m.face_degenerate)
            skip = ~dec.normalize
            assert r.skip_count == int(skip.sum())
            assert r.skip_rate == skip.sum() / m.n_faces
            assert r.skip_area_rate == pytest.approx(area[skip].sum() / area.sum(), rel=1e-12)
            false = [k for k in range(m.n_faces) if skip[k] and not crit.bound[k] <= r.threshold]
            assert r.false_skip_count == len(false)
            assert r.false_skip_rate == len(false) / m.n_faces


def test_the_false_skip_rate_is_over_all_faces_not_the_skipping_ones(sphere_stats):
    """false_skip_rate = false skips / faces of the level (the share of the mesh shaded with an
    error above the budget), not / skipping faces: checked on a rate where the two differ."""
    _, st = sphere_stats
    cases = [(lv, r) for lv in st.levels for r in lv.rates
             if 0 < r.false_skip_count and r.skip_count < lv.faces]
    assert cases, "no rate with false skips and faces that normalize: the test tests nothing"
    for lv, r in cases:
        assert r.false_skip_rate == r.false_skip_count / lv.faces
        assert r.false_skip_rate < r.false_skip_count / r.skip_count


def test_eta_and_bound_never_false_skip_linear_does(sphere_stats):
    _, st = sphere_stats
    lin_false = 0
    for lv in st.levels:
        for r in lv.rates:
            if r.criterion in ("eta", "bound"):
                assert r.false_skip_count == 0       # eta >= bound (the sum is conservative)
            if r.criterion == "eta-linear":
                lin_false += r.false_skip_count
        # eta is conservative: bound / eta is below 1 on every face
        d = lv.distributions["bound_over_eta"]
        assert d.n == lv.faces and d.quantiles["p99"] <= 1.0 and d.above == 0
    assert lin_false > 0                              # PAPER.md weakness 1, exposed


def test_boundary_value_equal_to_threshold_skips(sphere_stats):
    chain, _ = sphere_stats
    m = chain.levels[-1].mesh
    eta = L.stored_criteria(m).eta                       # of the normals as stored (float32)
    t = float(np.sort(eta)[len(eta) // 3])               # a value that a face has exactly
    lv, _ = L.level_statistics(chain.levels[-1], thresholds=(t,), criteria=("eta",))
    assert lv.rates[0].skip_count == int(np.count_nonzero(eta <= t))
    assert np.count_nonzero(eta == t) >= 1


def test_max_corner_angle_against_arccos():
    rx = lambda a: np.array([0, -np.sin(a), np.cos(a)])   # +z tilted about x
    ry = lambda a: np.array([np.sin(a), 0, np.cos(a)])    # +z tilted about y
    cn = np.array([[[0, 0, 1.0], rx(0.2), ry(-0.1)], [[0, 0, 1.0]] * 3,
                   [[0, 0, 1.0], [0, 0, 2.0], [1.0, 0, 0]]])
    got = L.face_max_corner_angle_deg(cn)
    pairs = lambda n: [np.arccos(np.clip(np.dot(n[i], n[j]) / np.linalg.norm(n[i]) /
                                         np.linalg.norm(n[j]), -1, 1)) for i, j in ((0, 1), (0, 2), (1, 2))]
    np.testing.assert_allclose(got, [np.degrees(max(pairs(n))) for n in cn], atol=1e-9)
    assert got[1] == 0.0 and got[2] == pytest.approx(90.0)
    bad = L.face_max_corner_angle_deg(np.array([[[0, 0, 0.0], [0, 0, 1], [0, 0, 1]]]))
    assert np.isnan(bad[0])


def test_degenerate_face_never_skips():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0.0]])
    f = np.array([[0, 1, 2], [0, 1, 3]])                 # second face: collinear, zero area
    st = L.lod_statistics(Mesh(v, f, np.tile([0, 0, 1.0], (2, 3, 1))), ratios=(), refine=(),
                          thresholds=(0.01,), criteria=("eta", "bound"))
    lv = st.levels[0]
    assert lv.degenerate_faces == 1
    assert [r.skip_count for r in lv.rates] == [1, 1]


@pytest.mark.parametrize("kw, msg", [
    (dict(ratios=(1.5,)), "ratios must be in (0, 1), got 1.5"),
    (dict(ratios=(0.0,)), "ratios must be in (0, 1), got 0.0"),
    (dict(refine=(0,)), "refine steps must be >= 1, got 0"),
    (dict(thresholds=(-0.1,)), "thresholds must be a finite number in [0, 1], got -0.1"),
    (dict(thresholds=(float("nan"),)), "thresholds must be a finite number in [0, 1], got nan"),
    (dict(thresholds=(1.5,)), "thresholds must be a finite number in [0, 1], got 1.5"),
    (dict(thresholds=(True,)), "thresholds must be a number in [0, 1], got bool True"),
    (dict(thresholds=("0.1",)), "thresholds must be a number in [0, 1], got str '0.1'"),
    (dict(criteria=("eta", "nope")), "unknown criterion 'nope'; choose from eta, eta-quadratic, "
                                     "eta-linear, bound"),
    (dict(normals="smooth"), "normals must be one of auto, file, area, angle, uniform; got "
                             "'smooth'"),
    (dict(crease_angle_deg=0), "crease angle must be a number of degrees in (0, 180] (none "
                               "turns the split off); got 0"),
])
def test_bad_options(kw, msg):
    with pytest.raises(BadParameterError) as err:
        L.lod_statistics(_mesh(_grid(2)), **kw)
    assert str(err.value) == msg


def _write_ply(path, tm):
    path.write_bytes(trimesh.exchange.ply.export_ply(tm, encoding="binary"))
    return path


def test_files_with_failures_are_records(tmp_path):
    _write_ply(tmp_path / "a.ply", trimesh.creation.icosphere(1))
    (tmp_path / "sub").mkdir()
    _write_ply(tmp_path / "sub" / "b.ply", _grid(3))
    (tmp_path / "bad.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\n"
                                       b"element vertex 10\nproperty float x\nend_header\n\x01")
    (tmp_path / "notes.txt").write_text("not a mesh")
    recs = L.lod_statistics_files([tmp_path, tmp_path / "missing.obj"], ratios=(),
                                  refine=(), thresholds=(0.005,))
    by = {r.path: r for r in recs}
    assert set(by) == {str(tmp_path / p) for p in ("a.ply", "sub/b.ply", "bad.ply", "missing.obj")}
    assert by[str(tmp_path / "a.ply")].levels[0].faces == 80
    assert by[str(tmp_path / "sub/b.ply")].levels[0].faces == 18
    for name in ("bad.ply", "missing.obj"):
        r = by[str(tmp_path / name)]
        assert r.levels == () and r.error.startswith(str(tmp_path / name) + ": ")


def test_cli_lod_json_is_the_api_record(tmp_path):
    from meshtool.cli import main
    p = _write_ply(tmp_path / "s.ply", _bumpy_sphere(1))
    out = tmp_path / "out" / "lod.json"
    rc = main(["lod", str(p), "--ratios", "1/2", "--refine", "1", "--thresholds", "0.005,0.02",
               "--json", str(out)])
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["schema"] == "meshtool-lod/1"
    api = L.lod_statistics_files([p], ratios=(0.5,), refine=(1,), thresholds=(0.005, 0.02))[0]
    got, want = doc["meshes"][0], api.to_dict()
    got.pop("seconds"), want.pop("seconds")
    for g, w in zip(got["levels"], want["levels"]):
        g.pop("seconds"), w.pop("seconds")
    assert got == want
    assert [lv["name"] for lv in got["levels"]] == ["1/2", "original", "loop x1"]


def test_cli_lod_exit_codes(tmp_path):
    from meshtool.cli import main
    p = _write_ply(tmp_path / "s.ply", _grid(2))
    (tmp_path / "bad.obj").write_text("v 0 0 0\nf 1 2 3\n")
    out = tmp_path / "lod.json"
    assert main(["lod", str(p), str(tmp_path / "bad.obj"), "--ratios", "", "--refine", "",
                 "--json", str(out)]) == 1
    doc = json.loads(out.read_text())
    assert [m["error"] is None for m in doc["meshes"]] == [True, False]
    assert main(["lod", str(p), "--ratios", "abc", "--json", str(out)]) == 2
    assert main(["lod", str(p), "--ratios", "2", "--json", str(out)]) == 2


def test_public_api_and_doctests():
    assert meshtool.lod_chain is L.lod_chain and meshtool.lod_statistics is L.lod_statistics
    res = doctest.testmod(L, optionflags=doctest.ELLIPSIS)
    assert res.attempted >= 1 and res.failed == 0


def _weld_brute(v, f):
    """Reference weld: a dict from the position tuple to its first vertex, in vertex order."""
    first, verts, remap = {}, [], {}
    for i in sorted(set(np.asarray(f).ravel().tolist())):
        key = tuple((np.asarray(v[i], dtype=np.float64) + 0.0).tolist())
        if key not in first:
            first[key] = len(verts)
            verts.append(key)
        remap[i] = first[key]
    return np.array(verts), np.vectorize(remap.get)(f)


def test_weld_merges_exact_duplicates_only():
    s = trimesh.creation.icosphere(1)
    v = np.asarray(s.vertices)
    f = np.asarray(s.faces)
    soup_v = v[f].reshape(-1, 3)                           # 3 vertices per face, like STL
    soup_v = np.vstack([soup_v, [[9.0, 9.0, 9.0]]])        # an unused vertex
    soup_v[5, 0] = np.nextafter(soup_v[5, 0], 2.0)         # one position off by one ulp
    soup_f = np.arange(len(f) * 3).reshape(-1, 3)
    for weld in (L._weld, L._weld_exact):
        wv, wf = weld(soup_v, soup_f)
        rv, rf = _weld_brute(soup_v, soup_f)
        np.testing.assert_array_equal(wv, rv)
        np.testing.assert_array_equal(wf, rf)
        assert len(wv) == len(v) + 1                       # the ulp-moved corner stays apart
        np.testing.assert_array_equal(wv[wf], soup_v[soup_f])   # same geometry, face order
    zv = np.array([[0.0, 0, 0], [-0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    wv, wf = L._weld(zv, np.array([[0, 2, 3], [1, 3, 2]]))
    assert len(wv) == 3 and wf.tolist() == [[0, 1, 2], [0, 2, 1]]
    # nothing to merge: unchanged (unused vertices kept)
    wv, wf = L._weld(soup_v[:4], np.array([[0, 1, 2]]))
    assert wv.shape == (4, 3) and wf.tolist() == [[0, 1, 2]]


def test_non_manifold_mesh_is_split_before_loop():
    # three triangles on one edge (a "fin"): pymeshlab's Loop refuses it as it is
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0.2], [0.5, 0, 1.0]])
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    chain = L.lod_chain(Mesh(v, f, np.zeros((3, 3, 3))), ratios=(), refine=(1,))
    assert [(lv.name, lv.mesh.n_faces) for lv in chain.levels] == [("original", 3), ("loop x1", 12)]
    assert chain.notes == ("level loop x1: non-manifold edges and vertices were split before "
                           "subdividing",)
