"""glTF / GLB reader: accessors (stride, sparse, normalized), modes, node transforms, errors.

Tiny assets are written in tmp_path as plain JSON + binary (independent of pygltflib); the
expected values are worked out by hand in the comments. ``read_mesh`` gives the canonical
mesh-space faces (every instanced mesh once); ``world_view`` expands the instances.
"""

from __future__ import annotations

import base64
import json
import struct

import numpy as np
import pytest

from asset_fixtures import GltfBuilder as Asset
from meshtool.asset import world_normals, world_view
from meshtool.errors import BadFileError, UnsupportedFormatError
from meshtool.gltf import primitive_triangles, read_accessor, read_document, world_matrices
from meshtool.io import read_mesh
from meshtool.normals import compute_normals

TRI = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)


def _triangle_asset(**node):
    a = Asset()
    pos = a.add(TRI, 5126, "VEC3")
    nrm = a.add(np.array([[0, 0, 1]] * 3, np.float32), 5126, "VEC3")
    a.mesh({"attributes": {"POSITION": pos, "NORMAL": nrm}})
    a.node(mesh=0, **node)
    return a


# ----------------------------------------------------------------------------- transforms
def test_node_trs_hierarchy_and_instances(tmp_path):
    """Parent: translation (10, 0, 0). Child A: rotation 90 deg about z, scale 2 -> (x, y, z)
    maps to (10 - 2y, 2x, 2z). Child B (same mesh again): translation (0, 0, 5)."""
    a = Asset()
    pos = a.add(TRI, 5126, "VEC3")
    a.mesh({"attributes": {"POSITION": pos}}, name="tri")
    s = np.sqrt(0.5)
    a.node(root=False, mesh=0, rotation=[0, 0, s, s], scale=[2, 2, 2])
    a.node(root=False, mesh=0, translation=[0, 0, 5])
    a.node(translation=[10, 0, 0], children=[0, 1])
    raw = read_mesh(a.write(tmp_path / "h.gltf"))
    # mesh space: the mesh once, as stored; its two instances listed
    np.testing.assert_array_equal(raw.vertices, TRI)
    assert raw.faces.tolist() == [[0, 1, 2]]
    assert [(i.node, i.mesh) for i in raw.instances] == [(0, 0), (1, 0)]
    fs = raw.face_source
    assert fs.face_node.tolist() == [0] and fs.face_mesh.tolist() == [0]
    assert fs.face_local.tolist() == [0] and fs.mesh_names == ("tri",)
    assert fs.node_similarity == {0: True, 1: True}
    w = world_view(raw)
    np.testing.assert_allclose(w.vertices[:3], [[10, 0, 0], [10, 2, 0], [8, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(w.vertices[3:], [[10, 0, 5], [11, 0, 5], [10, 1, 5]], atol=1e-12)
    assert w.faces.tolist() == [[0, 1, 2], [3, 4, 5]]
    assert w.face_canonical.tolist() == [0, 0] and w.face_instance.tolist() == [0, 1]
    world = world_matrices(read_document(tmp_path / "h.gltf").json)
    assert list(world) == [2, 0, 1]                       # depth first, children in order


def test_non_uniform_scale_normals_inverse_transpose(tmp_path):
    """scale (1, 2, 0.5): normal (0, 0, 1) -> inv(S).T n = (0, 0, 2), given the file's length
    1 back: (0, 0, 1); the face normal of the scaled triangle is along z, so the direction is
    right."""
    a = _triangle_asset(scale=[1, 2, 0.5])
    raw = read_mesh(a.write(tmp_path / "s.gltf"))
    w = world_view(raw)
    np.testing.assert_allclose(w.normals, [[0, 0, 1]] * 3)
    np.testing.assert_allclose(w.vertices, [[0, 0, 0], [1, 0, 0], [0, 2, 0]])
    np.testing.assert_array_equal(raw.vertices, TRI)              # mesh space: as stored
    assert raw.face_source.node_similarity == {0: False}
    assert any("not a rotation times a uniform scale" in w for w in raw.warnings)


@pytest.mark.parametrize("scale", [[1e-3] * 3, [0.5] * 3, [40, 40, 40], [1, 2, 0.5]])
def test_node_scale_does_not_make_file_normals_non_unit(tmp_path, scale):
    """Corner normals of lengths 1 (tilted), 0.5 and 0 in the file. Whatever the node's scale
    (uniform 1e-3 or 40; 0.5, which makes inv(S).T of the 0.5-long normal exactly unit;
    non-uniform), the warnings count the file's normals: 1 not unit, 1 zero. World normals
    point along inv(M3).T n with the file's length."""
    a = Asset()
    pos = a.add(TRI, 5126, "VEC3")
    file_n = np.array([[0.6, 0, 0.8], [0, 0, 0.5], [0, 0, 0]], np.float32)
    a.mesh({"attributes": {"POSITION": pos, "NORMAL": a.add(file_n, 5126, "VEC3")}})
    a.node(mesh=0, scale=scale)
    raw = read_mesh(a.write(tmp_path / "n.gltf"))
    f64 = file_n.astype(np.float64)
    w = f64 / np.array(scale)
    w[:2] *= (np.linalg.norm(f64[:2], axis=1) / np.linalg.norm(w[:2], axis=1))[:, None]
    np.testing.assert_allclose(world_view(raw).normals, w, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(raw.normals, f64)               # mesh space: as stored
    mesh = compute_normals(raw)
    assert mesh.normals_source == "file+angle"
    unit = [x for x in mesh.warnings if "not unit length" in x]
    zero = [x for x in mesh.warnings if "zero or NaN" in x]
    assert len(unit) == 1 and unit[0].startswith("1 "), mesh.warnings
    assert len(zero) == 1 and zero[0].startswith("1 "), mesh.warnings
    np.testing.assert_allclose(mesh.corner_normals[0, 2], [0, 0, 1])   # repaired (angle)


def test_world_normals_edge_cases():
    """Tiny and huge node scales (inv(M3) near overflow), NaN and zero normals, a singular
    matrix."""
    n = np.array([[0, 0, 2.0], [np.nan, 0, 1], [0, 0, 0], [3, 4, 0]])
    length = np.linalg.norm(n, axis=1)
    for s in (1e-300, 1e300, 1.0):
        got = world_normals(n, length, np.eye(3) / s)
        np.testing.assert_array_equal(got[[0, 2, 3]], n[[0, 2, 3]])
        assert np.isnan(got[1]).all()
    assert np.isnan(world_normals(n, length, None)).all()


def test_matrix_node_and_mirror(tmp_path):
    """matrix (column-major) = diag(-1, 1, 1) + translation (0, 0, 3): x is mirrored, the
    triangle's corners 1 and 2 are swapped so the world winding is counter-clockwise again."""
    m = np.diag([-1.0, 1, 1, 1])
    m[:3, 3] = [0, 0, 3]
    a = _triangle_asset(matrix=m.T.reshape(-1).tolist())
    asset = read_mesh(a.write(tmp_path / "m.gltf"))
    assert asset.faces.tolist() == [[0, 1, 2]] and asset.instances[0].mirrored
    raw = world_view(asset)
    np.testing.assert_allclose(raw.vertices, [[0, 0, 3], [-1, 0, 3], [0, 1, 3]])
    assert raw.faces.tolist() == [[0, 2, 1]]
    np.testing.assert_allclose(raw.normals, [[0, 0, 1]] * 3)     # inv(M).T keeps +z
    n = np.cross(*(raw.vertices[raw.faces[0, 1:]] - raw.vertices[raw.faces[0, 0]]))
    assert n[2] > 0
    assert asset.face_source.node_similarity == {0: True}        # orthogonal times scale 1


def test_orientation_test_world_positions(shared_meshes):
    import meshtool
    from meshtool.loading import world_mesh
    path = shared_meshes / "gltf" / "OrientationTest-glTF-Binary" / "OrientationTest.glb"
    raw = world_mesh(meshtool.load(path))
    doc = read_document(path)
    world = world_matrices(doc.json)
    fs = raw.face_source
    assert len(set(fs.face_node.tolist())) == 13
    for node in np.unique(fs.face_node):
        m = world[int(node)]
        prim = doc.json["meshes"][doc.json["nodes"][node]["mesh"]]["primitives"][0]
        local = read_accessor(doc, prim["attributes"]["POSITION"])
        tri = primitive_triangles(doc, prim)
        sel = np.flatnonzero(fs.face_node == node)
        expect = local[tri[fs.face_local[sel]]] @ m[:3, :3].T + m[:3, 3]
        got = raw.vertices[raw.faces[sel]]
        if np.linalg.det(m[:3, :3]) < 0:
            got = got[:, [0, 2, 1]]
        np.testing.assert_allclose(got, expect, atol=1e-9)
    assert not np.allclose(raw.vertices.min(axis=0), raw.vertices.max(axis=0))


# ----------------------------------------------------------------------------- modes
def test_strip_fan_and_non_indexed(tmp_path):
    """Strip 0..4, glTF p_i = (v_i, v_{i+1+i%2}, v_{i+2-i%2}): (0 1 2) (1 3 2) (2 3 4). Fan 0..4: p_i = (v_{i+1}, v_{i+2}, v_0): (1 2 0) (2 3 0) (3 4 0).
    Non-indexed list of 6 vertices: (0 1 2) (3 4 5). Points are skipped."""
    a = Asset()
    pos = a.add(np.arange(18, dtype=np.float32).reshape(6, 3), 5126, "VEC3")
    idx = a.add(np.arange(5, dtype=np.uint16), 5123, "SCALAR")
    a.mesh({"attributes": {"POSITION": pos}, "indices": idx, "mode": 5},
           {"attributes": {"POSITION": pos}, "indices": idx, "mode": 6},
           {"attributes": {"POSITION": pos}, "mode": 0},
           {"attributes": {"POSITION": pos}, "mode": 4, "material": 0})
    a.doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {"metallicFactor": 0.25}}, {}]
    a.node(mesh=0)
    raw = read_mesh(a.write(tmp_path / "modes.gltf"))
    fs = raw.face_source
    assert fs.face_primitive.tolist() == [0, 0, 0, 1, 1, 1, 3, 3]
    assert fs.face_local.tolist() == [0, 1, 2, 0, 1, 2, 0, 1]
    # the three triangle primitives have the same attribute accessors: one vertex block
    assert len(raw.vertices) == 6 and [p.vertex_start for p in raw.primitives] == [0, 0, 0]
    local = raw.faces
    assert local.tolist() == [[0, 1, 2], [1, 3, 2], [2, 3, 4], [1, 2, 0], [2, 3, 0], [3, 4, 0],
                              [0, 1, 2], [3, 4, 5]]
    assert fs.face_material.tolist() == [-1] * 6 + [0, 0]
    assert fs.materials == ({"name": "m", "metallic": 0.25, "roughness": 1.0,
                             "base_color": [1.0, 1.0, 1.0, 1.0]},
                            {"name": "", "metallic": 1.0, "roughness": 1.0,
                             "base_color": [1.0, 1.0, 1.0, 1.0]})
    assert any("1 POINTS" in w for w in raw.warnings)


def test_mesh_primitive_modes_counts_fans(shared_meshes):
    raw = read_mesh(shared_meshes / "gltf" / "MeshPrimitiveModes-glTF" / "MeshPrimitiveModes.gltf")
    names = [raw.face_source.mesh_names[m] for m in raw.face_source.face_mesh]
    counts = {n: names.count(n) for n in set(names)}
    # 18 list indices -> 6; strip of 6 -> 4; fan of 8 -> 6 (MANIFEST's trimesh count, 10, skips it)
    assert counts == {"mesh with TRIANGLES": 6, "mesh with GL_TRIANGLE_STRIP": 4,
                      "mesh with GL_TRIANGLE_FAN": 6}


def test_triangle_without_indices(shared_meshes):
    raw = read_mesh(shared_meshes / "gltf" / "TriangleWithoutIndices-glTF" /
                    "TriangleWithoutIndices.gltf")
    assert raw.faces.tolist() == [[0, 1, 2]] and raw.normals is None


# ----------------------------------------------------------------------------- accessors
def test_normalized_integer_formulas(tmp_path):
    """glTF 3.11: int8 max(c/127, -1), uint8 c/255, int16 max(c/32767, -1), uint16 c/65535."""
    a = Asset()
    vals = {
        5120: (np.array([-128, -127, 0, 64, 127], np.int8), 127.0, True),
        5121: (np.array([0, 1, 128, 254, 255], np.uint8), 255.0, False),
        5122: (np.array([-32768, -32767, 0, 1000, 32767], np.int16), 32767.0, True),
        5123: (np.array([0, 1, 32768, 65534, 65535], np.uint16), 65535.0, False),
    }
    idx = {ct: a.add(v, ct, "SCALAR", normalized=True) for ct, (v, _, _) in vals.items()}
    raw_i = a.add(np.array([3, 65535], np.uint16), 5123, "SCALAR")
    gltf = read_document(a.write(tmp_path / "n.gltf"))
    for ct, (v, d, signed) in vals.items():
        got = read_accessor(gltf, idx[ct]).reshape(-1)
        want = np.maximum(v / d, -1.0) if signed else v / d
        np.testing.assert_array_equal(got, want)
        assert got.dtype == np.float64 and got.max() == 1.0
    assert read_accessor(gltf, raw_i).reshape(-1).tolist() == [3, 65535]      # not normalized


@pytest.mark.parametrize("name", ["Lantern-glTF-Quantized/Lantern.gltf",
                                  "AnimatedMorphCube-glTF-Quantized/AnimatedMorphCube.gltf"])
def test_quantized_normals_decode_near_unit(shared_meshes, name):
    path = shared_meshes / "gltf" / name
    gltf = read_document(path)
    doc = json.loads(path.read_text())
    prim = doc["meshes"][0]["primitives"][0]
    acc = doc["accessors"][prim["attributes"]["NORMAL"]]
    assert acc["normalized"] and acc["componentType"] in (5120, 5122)
    n = read_accessor(gltf, prim["attributes"]["NORMAL"])
    # independent decode from the .bin bytes
    bv = doc["bufferViews"][acc["bufferView"]]
    blob = (path.parent / doc["buffers"][bv["buffer"]]["uri"]).read_bytes()
    code, d = {5120: ("<i1", 127.0), 5122: ("<i2", 32767.0)}[acc["componentType"]]
    stride = bv.get("byteStride", 3 * np.dtype(code).itemsize)
    start = bv.get("byteOffset", 0) + acc.get("byteOffset", 0)
    raw = np.array([np.frombuffer(blob, code, 3, start + k * stride) for k in range(acc["count"])])
    np.testing.assert_array_equal(n, np.maximum(raw / d, -1.0))
    length = np.linalg.norm(n, axis=1)
    # each component is off by at most 0.5/127, so |n| is within sqrt(3) * 0.5 / 127 of 1
    assert np.all(np.abs(length - 1) < np.sqrt(3) * 0.5 / d + 1e-12)
    # world-space normals point along inv(M3).T n and keep the file's length (Lantern's node
    # scales by 0.00157, AnimatedMorphCube's by 3.6e-4: inv(M3).T alone makes them 638 and
    # 2740 long), so no "not unit length" warning: these normals are fine
    out = read_mesh(path)
    np.testing.assert_array_equal(out.normals[:len(n)], n)     # mesh space: as decoded
    m3 = world_matrices(gltf.json)[int(out.face_source.face_node[0])][:3, :3]
    w = n @ np.linalg.inv(m3)
    assert not np.allclose(np.linalg.norm(w, axis=1), 1, atol=0.1)
    w *= (length / np.linalg.norm(w, axis=1))[:, None]
    wn = world_view(out).normals
    np.testing.assert_allclose(wn[:len(n)], w, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(wn[:len(n)], axis=1), length, rtol=1e-14)
    mesh = compute_normals(out)
    assert mesh.normals_source == "file"
    assert not [x for x in mesh.warnings if "unit length" in x], mesh.warnings


def test_sparse_accessor_differs_where_indices_say(shared_meshes):
    path = shared_meshes / "gltf" / "SimpleSparseAccessor-glTF" / "SimpleSparseAccessor.gltf"
    doc = json.loads(path.read_text())
    gltf = read_document(path)
    ai = doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
    acc = doc["accessors"][ai]
    blob = (path.parent / doc["buffers"][0]["uri"]).read_bytes()

    def view(bv_index, offset, code, n):
        bv = doc["bufferViews"][bv_index]
        return np.frombuffer(blob, code, n, bv.get("byteOffset", 0) + offset)

    dense = view(acc["bufferView"], acc.get("byteOffset", 0), "<f4", 3 * acc["count"]).reshape(-1, 3)
    sp = acc["sparse"]
    sidx = view(sp["indices"]["bufferView"], sp["indices"].get("byteOffset", 0),
                {5121: "<u1", 5123: "<u2", 5125: "<u4"}[sp["indices"]["componentType"]], sp["count"])
    svals = view(sp["values"]["bufferView"], sp["values"].get("byteOffset", 0), "<f4",
                 3 * sp["count"]).reshape(-1, 3)
    got = read_accessor(gltf, ai)
    changed = np.flatnonzero(np.any(got != dense, axis=1))
    assert changed.tolist() == sorted(sidx.tolist()) and len(changed) == 3
    np.testing.assert_array_equal(got[sidx], svals)
    np.testing.assert_array_equal(read_mesh(path).vertices, got)


def test_interleaved_equals_plain_box(shared_meshes):
    box = read_mesh(shared_meshes / "gltf" / "Box-glTF-Binary" / "Box.glb")
    inter = read_mesh(shared_meshes / "gltf" / "BoxInterleaved-glTF" / "BoxInterleaved.gltf")
    key = lambda r: sorted(map(tuple, np.round(np.hstack([r.vertices, r.normals]), 6)))  # noqa: E731
    assert key(box) == key(inter)


def test_glb_and_data_uri_and_stride(tmp_path):
    """Positions and normals interleaved (stride 24) in one view; GLB and data: URI agree."""
    a = Asset()
    inter = np.hstack([TRI, np.tile([0, 0, 1], (3, 1)).astype(np.float32)])
    bv = a.view(inter.tobytes(), stride=24)
    a.doc["accessors"] += [{"bufferView": bv, "componentType": 5126, "count": 3, "type": "VEC3"},
                           {"bufferView": bv, "byteOffset": 12, "componentType": 5126,
                            "count": 3, "type": "VEC3"}]
    a.mesh({"attributes": {"POSITION": 0, "NORMAL": 1}})
    a.node(mesh=0)
    for path in (a.write(tmp_path / "a.glb", glb=True), a.write(tmp_path / "b.gltf", uri=None)):
        raw = read_mesh(path)
        np.testing.assert_array_equal(raw.vertices, TRI)
        np.testing.assert_array_equal(raw.normals, [[0, 0, 1]] * 3)
        assert raw.format == path.suffix[1:]


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize("ext", ["KHR_draco_mesh_compression", "EXT_meshopt_compression"])
def test_required_undecodable_extension(tmp_path, ext):
    a = _triangle_asset()
    a.doc["extensionsUsed"] = a.doc["extensionsRequired"] = [ext]
    path = a.write(tmp_path / "c.gltf")
    with pytest.raises(UnsupportedFormatError) as exc:
        read_mesh(path)
    assert str(exc.value).startswith(f"{path}: ") and ext in str(exc.value)


def test_quantization_required_is_fine(tmp_path):
    a = _triangle_asset()
    a.doc["extensionsUsed"] = a.doc["extensionsRequired"] = ["KHR_mesh_quantization"]
    assert len(read_mesh(a.write(tmp_path / "q.gltf")).faces) == 1


def test_missing_and_short_bin(tmp_path):
    path = _triangle_asset().write(tmp_path / "m.gltf", uri="gone.bin")
    (tmp_path / "gone.bin").unlink()
    with pytest.raises(BadFileError, match=r"m\.gltf: buffer 0 file 'gone\.bin' not found"):
        read_mesh(path)
    path = _triangle_asset().write(tmp_path / "s.gltf", uri="short.bin")
    data = (tmp_path / "short.bin").read_bytes()
    (tmp_path / "short.bin").write_bytes(data[:-4])
    with pytest.raises(BadFileError, match=rf"buffer 0 file 'short\.bin' holds {len(data) - 4} "
                                           rf"bytes, its byteLength is {len(data)}"):
        read_mesh(path)


def test_accessor_past_buffer_view(tmp_path):
    a = _triangle_asset()
    a.doc["accessors"][0]["count"] = 6                   # 72 bytes from a 36-byte view
    with pytest.raises(BadFileError, match=r"accessor 0 needs bytes 0\.\.72 but bufferView 0 "
                                           r"ends at 36"):
        read_mesh(a.write(tmp_path / "p.gltf"))


def test_index_out_of_range(tmp_path):
    a = _triangle_asset()
    a.doc["meshes"][0]["primitives"][0]["indices"] = a.add(np.array([0, 1, 3], np.uint16),
                                                           5123, "SCALAR")
    with pytest.raises(BadFileError, match=r"1 indices of accessor 2 are outside the "
                                           r"primitive's 3 vertices"):
        read_mesh(a.write(tmp_path / "i.gltf"))


@pytest.mark.parametrize("cut", [5, 12, 16, 30, -30, -1])
def test_truncated_glb(tmp_path, cut):
    full = _triangle_asset().write(tmp_path / "full.glb", glb=True).read_bytes()
    path = tmp_path / "cut.glb"
    path.write_bytes(full[:cut])
    with pytest.raises(BadFileError) as exc:
        read_mesh(path)
    assert str(exc.value).startswith(f"{path}: GLB truncated")


def test_cycle_in_nodes(tmp_path):
    a = _triangle_asset(children=[1])
    a.node(root=False, children=[0])
    with pytest.raises(BadFileError, match="node 0 is reached twice"):
        read_mesh(a.write(tmp_path / "cyc.gltf"))


def test_no_triangles(tmp_path):
    a = Asset()
    a.mesh({"attributes": {"POSITION": a.add(TRI, 5126, "VEC3")}, "mode": 1})
    a.node(mesh=0)
    with pytest.raises(BadFileError, match="no triangle primitives.*LINES"):
        read_mesh(a.write(tmp_path / "lines.gltf"))


# ----------------------------------------------------------------------------- scenes
def test_default_scene_selection(tmp_path):
    """Two scenes: ``scene`` = 1 picks node 1 only; no ``scene`` -> scene 0; no scenes at all
    -> every root node (node 2 is node 0's child, so it is reached through node 0)."""
    a = _triangle_asset(translation=[1, 0, 0], children=[2])
    a.node(root=False, mesh=0, translation=[0, 5, 0])
    a.node(root=False, mesh=0, translation=[0, 0, 7])
    a.doc["scenes"] = [{"nodes": [0]}, {"nodes": [1]}]
    a.doc["scene"] = 1
    raw = read_mesh(a.write(tmp_path / "s1.gltf"))
    assert [i.node for i in raw.instances] == [1]
    np.testing.assert_allclose(world_view(raw).vertices[0], [0, 5, 0])
    del a.doc["scene"]
    assert [i.node for i in read_mesh(a.write(tmp_path / "s0.gltf")).instances] == [0, 2]
    del a.doc["scenes"]
    raw = read_mesh(a.write(tmp_path / "none.gltf"))
    assert [i.node for i in raw.instances] == [0, 2, 1]
    assert raw.face_source.face_node.tolist() == [0]             # the mesh once: first node
    np.testing.assert_allclose(world_view(raw).vertices[3], [1, 0, 7])   # the root's child


def test_sparse_without_buffer_view(tmp_path):
    """Accessor with no bufferView: zeros, then the sparse values at indices 1 and 2."""
    a = Asset()
    ib = a.view(np.array([1, 2], np.uint8).tobytes())
    vb = a.view(np.array([[1, 0, 0], [0, 1, 0]], np.float32).tobytes())
    a.doc["accessors"].append({"componentType": 5126, "count": 3, "type": "VEC3",
                               "sparse": {"count": 2,
                                          "indices": {"bufferView": ib, "componentType": 5121},
                                          "values": {"bufferView": vb}}})
    a.mesh({"attributes": {"POSITION": 0}})
    a.node(mesh=0)
    raw = read_mesh(a.write(tmp_path / "sp.gltf"))
    np.testing.assert_array_equal(raw.vertices, TRI)


def test_huge_accessor_without_buffer_view_is_refused(tmp_path):
    a = Asset()
    a.doc["accessors"].append({"componentType": 5126, "count": 10 ** 12, "type": "VEC3"})
    a.mesh({"attributes": {"POSITION": 0}})
    a.node(mesh=0)
    a.view(b"\0" * 4)
    with pytest.raises(BadFileError, match="refusing to allocate"):
        read_mesh(a.write(tmp_path / "huge.gltf"))


def test_morph_target_default_weights(tmp_path):
    """Mesh weights [0.5, 0] with target 0 moving every vertex by (0, 0, 2): z = 1 everywhere;
    the NORMAL target (0, 1, 0) adds (0, 0.5, 0) to the normals."""
    a = _triangle_asset()
    dz = a.add(np.array([[0, 0, 2]] * 3, np.float32), 5126, "VEC3")
    dn = a.add(np.array([[0, 1, 0]] * 3, np.float32), 5126, "VEC3")
    big = a.add(np.array([[9, 9, 9]] * 3, np.float32), 5126, "VEC3")
    a.doc["meshes"][0]["primitives"][0]["targets"] = [{"POSITION": dz, "NORMAL": dn},
                                                      {"POSITION": big}]
    a.doc["meshes"][0]["weights"] = [0.5, 0]
    asset = read_mesh(a.write(tmp_path / "morph.gltf"))
    np.testing.assert_array_equal(asset.vertices, TRI)        # mesh space: the base pose
    np.testing.assert_array_equal(world_view(asset, morph=False).vertices, TRI)
    raw = world_view(asset)                                   # a renderer's: the default pose
    np.testing.assert_array_equal(raw.vertices, TRI + [0, 0, 1])
    # direction of the morphed normal, length of the file's base NORMAL (1): a sum with
    # target displacements is not a normal whose length the file vouches for
    np.testing.assert_allclose(raw.normals, [[0, 0.5 / np.sqrt(1.25), 1 / np.sqrt(1.25)]] * 3,
                               rtol=1e-15)
    a.doc["nodes"][0]["weights"] = [0, 0]                 # node weights override the mesh's
    np.testing.assert_array_equal(world_view(read_mesh(a.write(tmp_path / "m2.gltf"))).vertices,
                                  TRI)


@pytest.mark.parametrize("name", ["Lantern-glTF-Quantized/Lantern.gltf",
                                  "AnimatedMorphCube-glTF-Quantized/AnimatedMorphCube.gltf",
                                  "VertexColorTest-glTF-Binary/VertexColorTest.glb",
                                  "assimp/BoxBadNormals.glb"])
def test_not_unit_warning_counts_the_files_normals(shared_meshes, name):
    """The "not unit length" count is that of the NORMAL accessors' own lengths (decoded, mesh
    space), whatever the node transforms: Lantern (node scale 0.00157, int8 normals within
    0.55 % of unit), AnimatedMorphCube (scale 3.6e-4, int16), VertexColorTest (non-uniform
    scale) have none; BoxBadNormals has 4 zero and 4 more non-unit ones (MANIFEST.md: "4
    zero-length authored normals; 8 non-unit authored normals", the 8 counting the zeros)."""
    path = shared_meshes / "gltf" / name
    gltf = read_document(path)
    lengths = []
    meshes = sorted({n["mesh"] for n in gltf.json["nodes"] if "mesh" in n})   # each mesh once
    for mi in meshes:                         # every node with a mesh is in the default scene
        for prim in gltf.json["meshes"][mi]["primitives"]:
            n = read_accessor(gltf, prim["attributes"]["NORMAL"])
            lengths.append(np.linalg.norm(n, axis=1))
    lengths = np.concatenate(lengths)
    zero = int(np.count_nonzero(lengths == 0))
    off = int(np.count_nonzero(np.abs(lengths - 1) > 1e-2)) - zero
    if name.startswith("assimp"):
        assert (zero, off) == (4, 4)
    else:
        assert (zero, off) == (0, 0)
    mesh = compute_normals(read_mesh(path))
    unit = [w for w in mesh.warnings if "not unit length" in w]
    zeros = [w for w in mesh.warnings if "zero or NaN" in w]
    assert [w.split()[0] for w in unit] == ([str(off)] if off else [])
    assert [w.split()[0] for w in zeros] == ([str(zero)] if zero else [])
    assert np.allclose(np.linalg.norm(mesh.corner_normals, axis=2), 1, atol=1e-12)
