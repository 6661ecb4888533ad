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
from meshtool.io import read_mesh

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


@pytest.fixture(scope="module")
def manifest(shared_meshes):
    return _manifest_faces(shared_meshes)


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(SHARED_MESHES)))
def test_shared_file_loads_with_manifest_face_count(path, manifest):
    rel = str(path.relative_to(SHARED_MESHES)).replace("\\", "/")
    raw = read_mesh(path)
    expected = DIFFERENT[rel][0] if rel in DIFFERENT else manifest[_key(rel, manifest)]
    assert len(raw.faces) == expected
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


#: Triangle-only files that trimesh (process=False) reads in file order: same corners, same order.
SAME_ORDER_AS_TRIMESH = [
    "obj/assimp/WusonOBJ.obj", "obj/common-3d-test-models/spot.obj",
    "obj/geometry-central/hourglass_ico.obj", "obj/odedstein/spot_low_resolution.obj",
    "obj/odedstein/torus.obj", "obj/odedstein/wingnut.obj", "obj/trimesh/capsule/capsule.obj",
    "obj/trimesh/fandisk.obj", "obj/trimesh/groups.obj", "obj/trimesh/joined_tetrahedra.obj",
    "off/assimp/Wuson.off", "off/cgal/all_degen.off", "off/pmp/hemisphere.off",
    "ply/assimp/Wuson.ply", "ply/assimp/cube_binary.ply", "ply/geometry-central/lego.ply",
    "ply/geometry-central/spot.ply", "ply/trimesh/cycloidal.ply",
    "stl/assimp/3DSMaxExport.STL", "stl/assimp/triangle_with_two_solids.stl",
    "stl/pmp/icosahedron_ascii.stl", "stl/thingi10k/73342.stl", "stl/trimesh/torus.STL",
    "stl/trimesh/20mm-xyz-cube.stl",
]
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


@pytest.mark.parametrize("rel", SAME_ORDER_AS_TRIMESH)
def test_same_faces_in_same_order_as_trimesh(shared_meshes, rel):
    trimesh = pytest.importorskip("trimesh")
    raw = read_mesh(shared_meshes / rel)
    ref = trimesh.load(shared_meshes / rel, process=False, force="mesh")
    np.testing.assert_array_equal(raw.vertices[raw.faces],
                                  np.asarray(ref.vertices)[np.asarray(ref.faces)])


@pytest.mark.parametrize("rel", SAME_SET_AS_TRIMESH)
def test_same_triangles_as_trimesh_scene(shared_meshes, rel):
    trimesh = pytest.importorskip("trimesh")
    from scipy.spatial import cKDTree
    raw = read_mesh(shared_meshes / rel)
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
