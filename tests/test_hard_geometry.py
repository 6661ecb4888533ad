"""Hard geometry and hard normals (issue 7): every face gets a defined flag (undefined ->
normalize = 1), with a warning that counts what was wrong, or the load fails with a
MeshtoolError naming the file."""

from __future__ import annotations

import re

import numpy as np
import pytest

from meshtool.criteria import face_criteria
from meshtool.errors import BadMeshError
from meshtool.guard import decide_normalize

import hardcases as hc

V, F, N = hc.base_mesh()


@pytest.fixture(scope="module")
def load():
    from meshtool.loading import load
    return load


def flags(mesh, threshold=0.005, criterion="eta"):
    """Per-face normalize flags and criterion values, as the bake decides them."""
    crit = face_criteria(mesh.corner_normals)
    d = decide_normalize(crit, criterion=criterion, threshold=threshold,
                         face_degenerate=mesh.face_degenerate)
    assert d.normalize.dtype == bool and d.normalize.shape == (mesh.n_faces,)
    return d.normalize, crit


def counted_warning(mesh, *words):
    """The warning that mentions all words (case-insensitive) and a count; fails if none."""
    for w in mesh.warnings:
        if all(x.lower() in w.lower() for x in words) and re.search(r"\d", w):
            return w
    raise AssertionError(f"no counted warning about {words} in {mesh.warnings!r}")


def _ply(tmp_path, name, vertices, faces=F, normals=None):
    return hc.write(tmp_path, name, hc.ply_ascii(vertices, faces, normals, scalar="double"))


def _faces_touching(faces, vertex_ids):
    return np.isin(faces, list(vertex_ids)).any(axis=1)


# ----------------------------------------------------------------------------- coordinates

@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_coordinates(load, tmp_path, bad):
    v = V.copy()
    v[5, 1] = bad
    v[10, 2] = bad
    got, mesh = hc.outcome(load, _ply(tmp_path, "bad.ply", v))
    if got == "error":
        assert isinstance(mesh, BadMeshError)
        assert re.search(r"\d", mesh.message)
        return
    touch = _faces_touching(mesh.faces, {5, 10})
    assert mesh.face_degenerate[touch].all()
    normalize, crit = flags(mesh)
    assert normalize[touch].all()
    assert np.isfinite(mesh.corner_normals[~touch]).all()
    counted_warning(mesh, "finite")


@pytest.mark.parametrize("scale", [1e30, 1e-30, 1e150, 1e-150])
def test_extreme_coordinates_give_the_same_flags(load, tmp_path, scale):
    v, f, _ = hc.base_mesh(8, curvature=0.5)
    ref = load(_ply(tmp_path, "ref.ply", v, f))
    mesh = load(_ply(tmp_path, "far.ply", v * scale, f))
    assert not mesh.face_degenerate.any()
    assert np.allclose(mesh.corner_normals, ref.corner_normals, atol=1e-9)
    for t in (0.001, 0.005, 0.02):
        assert np.array_equal(flags(mesh, t)[0], flags(ref, t)[0])


def test_zero_area_and_repeated_index_faces(load, tmp_path):
    v = np.vstack([V, [[0.5, 0.5, 0.0]], V[:1] * 0.5 + V[1:2] * 0.5])
    f = np.vstack([F, [[0, 0, 1], [3, 3, 3], [0, 1, len(v) - 1], [2, 16, 16]]])
    mesh = load(_ply(tmp_path, "degen.ply", v, f))
    assert mesh.n_faces == len(f)                       # never dropped
    assert mesh.face_degenerate[-4:].all()
    assert not mesh.face_degenerate[: len(F)].any()
    normalize, _ = flags(mesh, threshold=10.0)          # even a huge threshold: normalize
    assert normalize[-4:].all()
    assert not normalize[: len(F)].any()
    assert np.isfinite(mesh.corner_normals[: len(F)]).all()


def test_repeated_faces_get_equal_flags(load, tmp_path):
    f = np.vstack([F, F[[2, 2, 7]]])
    mesh = load(_ply(tmp_path, "rep.ply", V, f))
    normalize, crit = flags(mesh)
    assert mesh.n_faces == len(f)
    assert np.array_equal(normalize[-3:], normalize[[2, 2, 7]])
    assert np.array_equal(crit.eta[-3:], crit.eta[[2, 2, 7]])


def test_isolated_vertices_change_nothing(load, tmp_path):
    ref = load(_ply(tmp_path, "ref.ply", V))
    v = np.vstack([V, [[5.0, 5.0, 5.0], [np.nan, 0, 0]]])
    mesh = load(_ply(tmp_path, "iso.ply", v))
    assert mesh.n_vertices == len(v) and mesh.n_faces == len(F)
    assert np.allclose(mesh.corner_normals, ref.corner_normals, atol=1e-12)
    assert np.array_equal(flags(mesh)[0], flags(ref)[0])


def test_single_triangle(load, tmp_path):
    mesh = load(_ply(tmp_path, "one.ply", V[:3], np.array([[0, 1, 2]])))
    normalize, crit = flags(mesh, threshold=0.0)
    assert mesh.n_faces == 1
    assert crit.eta[0] == 0.0 and crit.bound[0] == 0.0      # flat: all corners equal
    assert not normalize[0]                                 # 0 <= 0 may skip


def test_mesh_without_faces(load, tmp_path):
    got, value = hc.outcome(load, _ply(tmp_path, "nofaces.ply", V, np.zeros((0, 3), int)))
    if got == "error":
        assert "face" in value.message.lower()
    else:
        assert value.n_faces == 0 and value.corner_normals.shape == (0, 3, 3)


def test_non_manifold_edge_and_vertex(load, tmp_path):
    # three triangles on one edge (0, 1) and two fans touching at one vertex
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1],
                  [2, 0, 0], [3, 1, 0.2], [3, -1, 0.2], [0, 0, -1]], float)
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4], [1, 5, 6], [1, 7, 5], [0, 8, 3]])
    mesh = load(_ply(tmp_path, "nm.ply", v, f))
    normalize, crit = flags(mesh)
    assert mesh.n_faces == len(f)
    assert np.isfinite(crit.eta).all()
    assert np.isfinite(mesh.corner_normals).all()


def test_non_orientable_strip(load, tmp_path):
    # a Moebius strip of 12 quads (24 triangles)
    n = 12
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    verts = []
    for s in (-0.3, 0.3):
        verts.append(np.stack([(1 + s * np.cos(t / 2)) * np.cos(t),
                               (1 + s * np.cos(t / 2)) * np.sin(t), s * np.sin(t / 2)], 1))
    v = np.vstack(verts)
    faces = []
    for i in range(n):
        j = (i + 1) % n
        a, b, c, d = i, j, n + j, n + i
        if j == 0:                        # the twist: the last quad joins flipped
            b, c = n + j, j
        faces += [[a, b, c], [a, c, d]]
    mesh = load(_ply(tmp_path, "moebius.ply", v, np.array(faces)))
    normalize, crit = flags(mesh)
    assert mesh.n_faces == 2 * n
    assert np.isfinite(crit.eta).all() and crit.eta.dtype == mesh.corner_normals.dtype


# ----------------------------------------------------------------------------- normals

def test_zero_and_nan_authored_normals_are_computed_with_a_count(load, tmp_path):
    n = N.copy()
    n[3] = 0.0
    n[7] = np.nan
    n[8] = [np.nan, 0, 1]
    mesh = load(_ply(tmp_path, "badn.ply", V, F, n))
    w = counted_warning(mesh, "normal")
    assert "3" in w
    assert np.isfinite(mesh.corner_normals).all()
    assert np.allclose(np.linalg.norm(mesh.corner_normals, axis=2), 1, atol=1e-12)
    normalize, crit = flags(mesh)
    assert np.isfinite(crit.eta).all()
    # the untouched vertices keep their authored normals
    ok = ~_faces_touching(mesh.faces, {3, 7, 8})
    assert np.allclose(mesh.corner_normals[ok], N[F[ok]], atol=1e-12)


@pytest.mark.parametrize("scale", [3.0, 0.25, 1e-20, 1e20])
def test_non_unit_authored_normals_are_made_unit(load, tmp_path, scale):
    ref = load(_ply(tmp_path, "unit.ply", V, F, N))
    lengths = np.where(np.arange(len(N)) % 2 == 0, scale, 1.0)[:, None]
    mesh = load(_ply(tmp_path, "long.ply", V, F, N * lengths))
    assert np.allclose(mesh.corner_normals, ref.corner_normals, atol=1e-12)
    w = counted_warning(mesh, "unit")
    assert w.startswith(f"{(np.arange(len(N)) % 2 == 0).sum()} authored normals"), w
    assert not any("unit" in x for x in ref.warnings)
    for t in (0.001, 0.005):
        assert np.array_equal(flags(mesh, t)[0], flags(ref, t)[0])


def test_exactly_antiparallel_corner_normals_force_normalize(load, tmp_path):
    n = N.copy()
    a, b, _ = F[4]
    n[b] = -n[a]
    mesh = load(_ply(tmp_path, "anti.ply", V, F, n))
    normalize, crit = flags(mesh, threshold=0.9, criterion="bound")
    assert crit.bound[4] == 1.0
    assert np.isfinite(crit.eta[4]) and crit.eta[4] >= 1.0
    assert normalize[4]
    assert flags(mesh, threshold=0.9)[0][4]


def test_all_three_corner_normals_equal(load, tmp_path):
    n = np.tile([0.0, 0.6, 0.8], (len(V), 1))
    mesh = load(_ply(tmp_path, "equal.ply", V, F, n))
    normalize, crit = flags(mesh, threshold=0.0)
    assert (crit.eta == 0).all() and (crit.bound == 0).all()
    assert not normalize.any()


@pytest.mark.parametrize("qtype, tol", [("int8", 1.5 / 127), ("int16", 1.5 / 32767)])
def test_quantized_normals_are_decoded_and_made_unit(load, tmp_path, qtype, tol):
    p = hc.write(tmp_path, f"q_{qtype}.glb", hc.glb_bytes(V, F, N, normal_type=qtype))
    mesh = load(p)
    cn = mesh.corner_normals
    assert np.allclose(np.linalg.norm(cn, axis=2), 1, atol=1e-12)
    assert not any("unit" in w for w in mesh.warnings)     # quantization is not an error
    assert np.abs(cn - N[F]).max() < tol
    normalize, crit = flags(mesh)
    assert np.isfinite(crit.eta).all()
