"""Every file of the shared mesh set loads with the face count of its MANIFEST.md row.

MANIFEST counts come from ``trimesh.load(path, force='mesh')``; where meshtool reads more or
fewer faces for a reason, ``DIFFERENT`` below gives the exact number and why.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED_MESHES, shared_mesh_files
import meshtool
from meshtool.asset import world_view
from meshtool.io import read_mesh
from meshtool.normals import compute_normals

#: path (relative to the mesh folder) -> (faces meshtool reads, why it differs from MANIFEST)
DIFFERENT = {
    # 6 (TRIANGLES, 18 indices) + 4 (TRIANGLE_STRIP, 6) + 6 (TRIANGLE_FAN, 8): the MANIFEST's
    # trimesh load (10) silently skips the fan primitive.
    "gltf/MeshPrimitiveModes-glTF/MeshPrimitiveModes.gltf": (16, "fan primitive counted"),
}


def _manifest_faces(root: Path) -> dict:
    """{relative path or folder/: face count} from the MANIFEST table (parentheses removed)."""
    out = {}
    for line in (root / "MANIFEST.md").read_text(encoding="utf-8").splitlines():
        if not re.match(r"\| \d+ \| `", line):
            continue
        cells = [c.strip() for c in line.split("|")]
        path = re.match(r"`([^`]+)`", cells[2]).group(1)
        out[path] = int(cells[7].strip("()").replace(",", ""))
    return out


def _key(rel: str, table: dict) -> str:
    if rel in table:
        return rel
    folder = rel.rsplit("/", 1)[0] + "/"
    assert folder in table, f"{rel} has no MANIFEST row"
    return folder


FILES = shared_mesh_files()
#: parametrize list: the files, or one skipped case that says why there are none
_ABSENT = [pytest.param(None, id="absent", marks=pytest.mark.skip(
    reason=f"shared mesh set not found at {SHARED_MESHES}"))]


@pytest.fixture(scope="module")
def manifest(shared_meshes):
    return _manifest_faces(shared_meshes)


@pytest.mark.parametrize("path", FILES or _ABSENT, ids=lambda p: str(p.relative_to(SHARED_MESHES)))
def test_shared_file_loads_with_manifest_face_count(path, manifest):
    """What ``meshtool.load`` does (reader, then normals) and ``face_criteria`` on every file of the set: the
    MANIFEST's face count, unit corner normals where defined, no NaN in any criterion. (No
    file of the set fails; a failure would have to be a MeshtoolError "PATH: reason",
    tests/test_io_errors.py and tests/test_fuzz_readers.py hold the readers to that.)"""
    rel = str(path.relative_to(SHARED_MESHES)).replace("\\", "/")
    raw = read_mesh(path)
    mesh = compute_normals(raw)                # = meshtool.load(path), without a second read
    expected = DIFFERENT[rel][0] if rel in DIFFERENT else manifest[_key(rel, manifest)]
    # MANIFEST counts glTF scenes in world space (instances repeat); meshtool's canonical
    # faces are mesh space (every instanced mesh once), the world view expands them
    assert world_view(raw).n_faces == expected
    expected = len(raw.faces) if raw.instances else expected
    assert len(raw.faces) == mesh.n_faces == expected
    assert mesh.corner_normals.shape == (expected, 3, 3)
    cn = mesh.corner_normals
    ok = np.isfinite(cn).all(axis=(1, 2))
    np.testing.assert_allclose(np.linalg.norm(cn[ok], axis=2), 1, atol=1e-12)
    crit = meshtool.face_criteria(cn.astype(np.float32))
    for name in ("eta", "eta_naive", "eta_linear", "eta_quadratic", "bound"):
        assert not np.isnan(crit.get(name)).any(), name
    assert np.isinf(crit.bound[~ok]).all()
    assert raw.faces.min() >= 0 and raw.faces.max() < len(raw.vertices)
    assert raw.path == str(path)
    assert raw.format == path.suffix.lower()[1:]
    if raw.normals is not None:
        assert raw.normals.shape == raw.vertices.shape
    if raw.format in ("gltf", "glb"):
        fs = raw.face_source
        assert len(fs.face_node) == len(fs.face_local) == len(raw.faces)
        assert set(fs.node_similarity) >= set(fs.face_node.tolist())
        assert len(fs.mesh_names) > int(fs.face_mesh.max())


def test_binary_off_beetle_counts_from_header(shared_meshes):
    path = shared_meshes / "off" / "pmp" / "beetle.off"
    data = path.read_bytes()
    assert data.startswith(b"OFF BINARY\n")
    nv, nf, _ = np.frombuffer(data, "<i4", 3, len(b"OFF BINARY\n"))
    raw = read_mesh(path)
    assert (len(raw.vertices), len(raw.faces)) == (nv, nf) == (5105, 9664)
    # every vertex is used and the coordinates are the float32 values after the counts
    assert len(np.unique(raw.faces)) == nv
    np.testing.assert_array_equal(
        raw.vertices, np.frombuffer(data, "<f4", 3 * nv, len(b"OFF BINARY\n") + 12).reshape(-1, 3))


def test_same_model_in_four_formats_has_same_faces(shared_meshes):
    """Wuson in OBJ, PLY, STL and OFF: the same 3,732 triangles in the same order (the exporters
    start faces at different corners, so corners are matched within each face)."""
    meshes = [read_mesh(shared_meshes / p) for p in
              ("obj/assimp/WusonOBJ.obj", "ply/assimp/Wuson.ply", "stl/assimp/Wuson.stl",
               "off/assimp/Wuson.off")]
    corners = [m.vertices[m.faces] for m in meshes]
    for c in corners[1:]:
        dist = np.linalg.norm(c[:, :, None, :] - corners[0][:, None, :, :], axis=-1)  # (F, 3, 3)
        assert dist.min(axis=2).max() < 1e-5
        assert dist.min(axis=1).max() < 1e-5


def test_regr01_non_utf8_obj_loads(shared_meshes):
    raw = read_mesh(shared_meshes / "obj" / "assimp" / "regr01" / "regr01.obj")
    assert len(raw.faces) == 2710
    assert any("0xE6" in w for w in raw.warnings)


NON_GLTF = [p for p in FILES if p.suffix.lower() not in (".gltf", ".glb")]

#: Where trimesh 5.2 (``load(path, process=False, force="mesh")``) does not give meshtool's
#: triangles in meshtool's order, and how (docs/io.md). Every other non-glTF file: "same".
TRIMESH_DIFFERS = {
    # triangulate_quads: the file's triangles first, then the first triangle of every quad,
    # then the second triangle of every quad
    "obj/geometry-central/moebius.obj": "quads late", "obj/trimesh/quadknot.obj": "quads late",
    "off/cgal/non_manifold_face_graph.off": "quads late", "off/pmp/fandisk_quads.off": "quads late",
    "off/trimesh/comments.off": "quads late", "ply/assimp/cube.ply": "quads late",
    "ply/trimesh/suzanne.ply": "quads late",
    # usemtl: faces grouped by material, the material seen last in the file first
    "obj/assimp/regr01/regr01.obj": "by material",
    # OBJ with polygons of 5 or more corners: order kept, other diagonals (fans)
    "obj/assimp/concave_polygon/concave_polygon.obj": "same polygons",
    "obj/odedstein/spot_control_mesh.obj": "same polygons",
    "obj/odedstein/sword-quad-dominant.obj": "same polygons",
    "off/pmp/beetle.off": "fails",                      # binary OFF
}
#: The same for pymeshlab 2025.7 (``MeshSet().load_new_mesh(path)``).
PYMESHLAB_DIFFERS = {
    "obj/assimp/concave_polygon/concave_polygon.obj": "same polygons",
    "obj/odedstein/spot_control_mesh.obj": "same polygons",
    "obj/odedstein/sword-quad-dominant.obj": "same polygons",
    "off/pmp/fandisk_quads.off": "same polygons", "ply/trimesh/suzanne.ply": "same polygons",
    "off/pmp/beetle.off": "fails", "off/trimesh/comments.off": "fails",
    "ply/assimp/Wuson.ply": "fails",                    # the stray header line
    "stl/assimp/triangle_with_two_solids.stl": "first solid",
    "stl/thingi10k/73342.stl": "no zero-area", "stl/thingi10k/90225.stl": "no zero-area",
}


def _rel(path):
    return str(path.relative_to(SHARED_MESHES)).replace("\\", "/")


def _vector_areas(corners):
    return np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])


def _assert_same_polygons(raw, other, order):
    """``other[k]`` is a triangle of the polygon of meshtool's face ``order[k]``: every polygon
    gets as many triangles and the same vector area (independent of the diagonals)."""
    ours = raw.vertices[raw.faces]
    assert other.shape == ours.shape
    poly = raw.face_polygon if raw.face_polygon is not None else np.arange(len(ours))
    n = int(poly.max()) + 1
    np.testing.assert_array_equal(np.bincount(poly[order], minlength=n), np.bincount(poly, minlength=n))
    a = np.zeros((n, 3))
    b = np.zeros((n, 3))
    np.add.at(a, poly, _vector_areas(ours))
    np.add.at(b, poly[order], _vector_areas(other))
    scale = max(1.0, float(np.abs(ours).max()))
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-6 * scale ** 2)


def _quads_late_order(raw):
    """trimesh's order: one-triangle polygons, then first, then second triangles of quads."""
    poly = raw.face_polygon
    size = np.bincount(poly)[poly]
    first = np.r_[True, poly[1:] != poly[:-1]]
    assert set(size.tolist()) <= {1, 2}
    return np.r_[np.flatnonzero(size == 1), np.flatnonzero((size == 2) & first),
                 np.flatnonzero((size == 2) & ~first)]


def _by_material_order(path):
    material, face_material = None, []
    for line in path.read_bytes().decode("latin-1").splitlines():
        if line.startswith("usemtl"):
            material = line.split()[1]
        elif line.startswith("f "):
            face_material.append(material)
    face_material = np.array(face_material)
    seen = list(dict.fromkeys(face_material.tolist()))
    return np.concatenate([np.flatnonzero(face_material == m) for m in seen[::-1]])


def _check_other_reader(path, expected, load_other):
    """Compare another reader's triangles with meshtool's as ``expected`` says."""
    raw = read_mesh(path)
    ours = raw.vertices[raw.faces]
    if expected == "fails":
        with pytest.raises(Exception):
            load_other(path)
        return
    other = load_other(path)
    scale = max(1.0, float(np.abs(ours).max()))
    if expected == "same":
        np.testing.assert_allclose(other, ours, rtol=0, atol=1e-6 * scale)
    elif expected == "same polygons":
        assert np.abs(other - ours).max() > 1e-6 * scale      # some other diagonal
        _assert_same_polygons(raw, other, np.arange(len(ours)))
    elif expected in ("quads late", "by material"):
        order = _quads_late_order(raw) if expected == "quads late" else _by_material_order(path)
        assert (order != np.arange(len(order))).any()
        _assert_same_polygons(raw, other, order)
    elif expected == "no zero-area":
        keep = np.linalg.norm(_vector_areas(ours), axis=1) > 0
        assert not keep.all()
        np.testing.assert_allclose(other, ours[keep], rtol=0, atol=1e-6 * scale)
    elif expected == "first solid":
        assert len(other) < len(ours)
        np.testing.assert_allclose(other, ours[:len(other)], rtol=0, atol=1e-6 * scale)
    else:
        raise AssertionError(expected)


def _trimesh_corners(path):
    import trimesh
    ref = trimesh.load(path, process=False, force="mesh")
    return np.asarray(ref.vertices)[np.asarray(ref.faces)]


def _pymeshlab_corners(path):
    import pymeshlab
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(path))
    m = ms.current_mesh()
    return m.vertex_matrix()[m.face_matrix()]


@pytest.mark.parametrize("path", NON_GLTF or _ABSENT, ids=_rel)
def test_face_order_against_trimesh(path):
    """meshtool reads what trimesh reads, in the same order, except where TRIMESH_DIFFERS says
    how trimesh reorders (the evidence for not using its PLY / OBJ / OFF readers)."""
    pytest.importorskip("trimesh")
    _check_other_reader(path, TRIMESH_DIFFERS.get(_rel(path), "same"), _trimesh_corners)


@pytest.mark.parametrize("path", NON_GLTF or _ABSENT, ids=_rel)
def test_face_order_against_pymeshlab(path):
    pytest.importorskip("pymeshlab")
    _check_other_reader(path, PYMESHLAB_DIFFERS.get(_rel(path), "same"), _pymeshlab_corners)


def test_difference_tables_name_shared_files(shared_meshes):
    names = {_rel(p) for p in NON_GLTF}
    assert set(TRIMESH_DIFFERS) <= names and set(PYMESHLAB_DIFFERS) <= names


#: glTF scenes: trimesh flattens nodes in another order, so the triangle sets are compared.
#: (Not here: MeshPrimitiveModes, where trimesh skips the fan, and SimpleSparseAccessor,
#: where trimesh ignores the sparse substitution; both are checked against the bytes in
#: test_io_gltf.py.)
SAME_SET_AS_TRIMESH = [
    "gltf/trimesh/pins.glb", "gltf/trimesh/simple_pole.glb",
    "gltf/OrientationTest-glTF-Binary/OrientationTest.glb", "gltf/SimpleMeshes-glTF/SimpleMeshes.gltf",
    "gltf/VertexColorTest-glTF-Binary/VertexColorTest.glb", "gltf/SheenChair-glTF/SheenChair.gltf",
    "gltf/AnimatedMorphCube-glTF-Quantized/AnimatedMorphCube.gltf", "gltf/Fox-glTF-Binary/Fox.glb",
]


@pytest.mark.parametrize("rel", SAME_SET_AS_TRIMESH)
def test_same_triangles_as_trimesh_scene(shared_meshes, rel):
    trimesh = pytest.importorskip("trimesh")
    from scipy.spatial import cKDTree
    raw = world_view(read_mesh(shared_meshes / rel))     # trimesh flattens to world space
    ref = trimesh.load(shared_meshes / rel, process=False, force="mesh")
    a = np.sort(raw.vertices[raw.faces].reshape(-1, 9), axis=1)
    b = np.sort((np.asarray(ref.vertices)[np.asarray(ref.faces)]).reshape(-1, 9), axis=1)
    assert a.shape == b.shape
    tol = 1e-6 * max(1.0, np.abs(a).max())
    # trimesh multiplies in float32 where meshtool uses float64: agree to float32 precision,
    # each of meshtool's triangles is one of trimesh's and the other way round
    assert cKDTree(b).query(a)[0].max() <= tol
    assert cKDTree(a).query(b)[0].max() <= tol


def test_concave_66_gon_is_tiled_by_its_triangles(shared_meshes):
    """obj/assimp/concave_polygon: one 66-corner concave polygon (two corners repeated) becomes
    64 triangles that all face the polygon's way and add up to its (Newell) area."""
    path = shared_meshes / "obj" / "assimp" / "concave_polygon" / "concave_polygon.obj"
    raw = read_mesh(path)
    text = path.read_text(encoding="latin-1").splitlines()
    pos = np.array([[float(x) for x in ln.split()[1:4]] for ln in text if ln.startswith("v ")])
    poly = [int(t.split("/")[0]) - 1 for ln in text if ln.startswith("f ") for t in ln.split()[1:]]
    assert len(poly) == 66 and raw.faces.shape == (64, 3)
    p = pos[poly]
    newell = np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)
    unit = newell / np.linalg.norm(newell)
    tri = pos[raw.vertex_file_index[raw.faces]]
    area = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]) @ unit / 2
    assert area.min() > 0
    assert area.sum() == pytest.approx(np.linalg.norm(newell) / 2, rel=1e-12)
    np.testing.assert_array_equal(raw.face_polygon, 0)
