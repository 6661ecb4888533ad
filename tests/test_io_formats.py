"""PLY / OBJ / OFF / STL readers: face order, triangulation in place, authored data.

Every file here is written in tmp_path by an independent writer (plyfile, struct, plain text)
from a small polygon list, and the reader's output is checked against that list:

    polygons (file order)           triangles expected
    0: 0 1 2        triangle        1
    1: 0 2 3 4      quad            2 (convex)
    2: 6 7 8 5      concave quad    2, split at the reflex corner 7 (diagonal 6-8 would flip)
    3: 9..16        concave octagon 6 ("U" shape: a fan from corner 9 leaves the polygon)
    4: 0 1 2        triangle again  1 (a duplicate face stays)
"""

from __future__ import annotations

import struct

import numpy as np
import pytest

from meshtool.errors import BadFileError
from meshtool.io import read_mesh

V = np.array([
    [0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [-0.5, 0.5, 0],          # 0-4
    [2, 0, 0], [3, 0, 0], [2.2, 0.2, 0], [2, 1, 0],                      # 5-8 (7 reflex)
    [4, 0, 0], [7, 0, 0], [7, 3, 0], [6, 3, 0],                          # 9-16 "U"
    [6, 1, 0], [5, 1, 0], [5, 3, 0], [4, 3, 0],
], dtype=np.float64)
# quad 6 7 8 5: diagonal 6-8 (corners 0-2) would flip a triangle; 7-5 is the inside one.
# "U" 9..16: a fan from corner 9 leaves the polygon (triangle 9 12 13 is clockwise).
POLYS = [[0, 1, 2], [0, 2, 3, 4], [6, 7, 8, 5], list(range(9, 17)), [0, 1, 2]]
N_TRI = sum(len(p) - 2 for p in POLYS)


def _area2(p):
    """Twice the signed area (z component of the Newell normal) of a polygon in the z=0 plane."""
    x, y = p[:, 0], p[:, 1]
    return float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def check_polygons(raw, positions, polys, file_vertex=None):
    """Triangles of each polygon are consecutive, in polygon order, use only its corners, keep its
    winding (positive area) and tile it exactly (areas add up)."""
    assert raw.faces.shape == (sum(len(p) - 2 for p in polys), 3)
    fv = raw.faces if file_vertex is None else file_vertex[raw.faces]
    np.testing.assert_array_equal(raw.vertices[raw.faces], positions[fv])
    expect_poly = np.repeat(np.arange(len(polys)), [len(p) - 2 for p in polys])
    np.testing.assert_array_equal(raw.face_polygon, expect_poly)
    start = 0
    for poly in polys:
        tri = fv[start:start + len(poly) - 2]
        start += len(poly) - 2
        assert set(tri.ravel()) <= set(poly)
        areas = [_area2(positions[t]) for t in tri]
        assert min(areas) > 0, areas                 # same winding as the polygon, none flipped
        assert sum(areas) == pytest.approx(_area2(positions[poly]), rel=1e-12)


# ----------------------------------------------------------------------------- OBJ
def _obj_text(negative=False):
    lines = ["# test", "mtllib none.mtl"]
    lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in V]
    lines += [f"vt {i / 10:.1f} {i / 20:.2f}" for i in range(20)]
    lines += [f"vn 0 0 {1 + i}" for i in range(30)]
    mats = ["usemtl a", "g g1", "usemtl b", "o thing", "usemtl a"]
    corner = 0
    for k, poly in enumerate(POLYS):
        lines.append(mats[k])
        toks = []
        for j, vi in enumerate(poly):
            if k == 0:       # v only
                toks.append(str(vi + 1))
            elif k == 1:     # v//vn
                toks.append(f"{vi + 1}//{corner + 1}")
            elif k == 2 and negative:
                toks.append(f"{vi - len(V)}/{j - 20}/{corner - 30}")
            else:            # v/vt/vn
                toks.append(f"{vi + 1}/{j + 1}/{corner + 1}")
            corner += 1
        lines.append("f " + " ".join(toks))
    lines.append("l 1 2")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("negative", [False, True])
def test_obj_face_order_triangulation_and_corner_normals(tmp_path, negative):
    path = tmp_path / "t.obj"
    path.write_text(_obj_text(negative))
    raw = read_mesh(path)
    assert raw.format == "obj"
    check_polygons(raw, V, POLYS, raw.vertex_file_index)
    # authored normal of each triangle corner = the vn its polygon corner names in the file
    corner_vn = {}
    corner = 0
    for k, poly in enumerate(POLYS):
        for vi in poly:
            corner_vn[(k, vi)] = np.nan if k == 0 else 1.0 + corner
            corner += 1
    got = raw.normals[raw.faces][:, :, 2]
    fv = raw.vertex_file_index[raw.faces]
    want = np.array([[corner_vn[(int(raw.face_polygon[f]), int(fv[f, j]))] for j in range(3)]
                     for f in range(len(fv))])
    np.testing.assert_array_equal(got, want)
    assert np.all(raw.normals[raw.faces][..., :2][~np.isnan(got)] == 0)
    assert any("line (l)" in w for w in raw.warnings)
    assert raw.vertex_attributes["texcoord"].shape == (len(raw.vertices), 2)


def test_obj_vertex_without_vt_vn_keeps_file_vertices(tmp_path):
    path = tmp_path / "plain.obj"
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in V)
                    + "".join("f " + " ".join(str(i + 1) for i in p) + "\n" for p in POLYS))
    raw = read_mesh(path)
    np.testing.assert_array_equal(raw.vertices, V)        # vertex i is the file's vertex i
    assert raw.normals is None and raw.vertex_file_index is None
    check_polygons(raw, V, POLYS)


def test_obj_latin1_byte_loads_with_warning(tmp_path):
    path = tmp_path / "latin.obj"
    path.write_bytes(b"# caf\xe6\nv 0 0 0\nv 1 0 0\nv 0 1 0\ng gr\xe6\nf 1 2 3\n")
    raw = read_mesh(path)
    assert raw.faces.tolist() == [[0, 1, 2]]
    assert any("not valid UTF-8" in w and "0xE6" in w for w in raw.warnings)


@pytest.mark.parametrize("face, what", [
    ("f 1 2 4", "index 4"),           # == n_vertices + 1: first index out of range
    ("f 1 2 -4", "index -4"),         # relative, one before the first vertex
    ("f 0 1 2", "index 0"),           # OBJ indices start at 1
    ("f 1 2 3/1", "texture coordinate"),
    ("f 1//2 2//1 3//1", "normal (vn)"),
])
def test_obj_bad_indices(tmp_path, face, what):
    path = tmp_path / "bad.obj"
    path.write_text(f"v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\n{face}\n")
    with pytest.raises(BadFileError) as exc:
        read_mesh(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: ") and what in msg and "line 5" in msg


def test_obj_last_and_first_index_are_valid(tmp_path):
    path = tmp_path / "edge.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf -3 -2 -1\n")
    assert read_mesh(path).faces.tolist() == [[0, 1, 2], [0, 1, 2]]


# ----------------------------------------------------------------------------- PLY
def _write_ply(path, text, byte_order="<"):
    plyfile = pytest.importorskip("plyfile")
    vert = np.empty(len(V), dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("nx", "f4"),
                                   ("ny", "f4"), ("nz", "f4"), ("red", "u1"), ("quality", "f4")])
    vert["x"], vert["y"], vert["z"] = V.T
    vert["nx"], vert["ny"] = 0, 0
    vert["nz"] = np.arange(len(V)) + 0.5
    vert["red"] = np.arange(len(V)) * 10
    vert["quality"] = -np.arange(len(V))
    face = np.empty(len(POLYS), dtype=[("vertex_indices", "O"), ("flag", "u1")])
    face["vertex_indices"] = [np.array(p, dtype=np.int32) for p in POLYS]
    face["flag"] = 7
    data = plyfile.PlyData([plyfile.PlyElement.describe(vert, "vertex"),
                            plyfile.PlyElement.describe(face, "face")],
                           text=text, byte_order=byte_order)
    data.write(str(path))


@pytest.mark.parametrize("text, order", [(True, "="), (False, "<"), (False, ">")])
def test_ply_mixed_polygons_in_order(tmp_path, text, order):
    path = tmp_path / "m.ply"
    _write_ply(path, text, order)
    raw = read_mesh(path)
    check_polygons(raw, V, POLYS)
    np.testing.assert_array_equal(raw.vertices, V)
    np.testing.assert_array_equal(raw.normals[:, 2], np.arange(len(V)) + 0.5)
    np.testing.assert_array_equal(raw.vertex_attributes["red"], np.arange(len(V)) * 10)
    assert raw.vertex_attributes["red"].dtype == np.uint8
    np.testing.assert_array_equal(raw.vertex_attributes["quality"], -np.arange(len(V)))


def test_ply_all_triangles_binary_fast_path(tmp_path):
    """All-triangle binary PLY (the structured-dtype path) equals what plyfile reads."""
    plyfile = pytest.importorskip("plyfile")
    rng = np.random.default_rng(1)
    v = rng.random((50, 3))
    f = rng.integers(0, 50, size=(80, 3))
    vert = np.array([tuple(r) for r in v], dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    face = np.empty(80, dtype=[("vertex_indices", "i4", (3,))])
    face["vertex_indices"] = f
    plyfile.PlyData([plyfile.PlyElement.describe(vert, "vertex"),
                     plyfile.PlyElement.describe(face, "face")]).write(str(tmp_path / "t.ply"))
    raw = read_mesh(tmp_path / "t.ply")
    np.testing.assert_array_equal(raw.faces, f)
    np.testing.assert_array_equal(raw.vertices, v.astype(np.float32).astype(np.float64))
    assert raw.normals is None


def _binary_tri_ply(nv, nf, n_written):
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {nv}\nproperty float x\n"
            f"property float y\nproperty float z\nelement face {nf}\n"
            "property list uchar int vertex_indices\nend_header\n").encode()
    body = np.zeros(nv * 3, "<f4").tobytes()
    body += b"".join(struct.pack("<Biii", 3, 0, 1, 2) for _ in range(n_written))
    return head + body


def test_ply_header_lying_about_counts(tmp_path):
    path = tmp_path / "lie.ply"
    path.write_bytes(_binary_tri_ply(3, 10, 4))          # header says 10 faces, 4 in the file
    with pytest.raises(BadFileError, match=r"lie\.ply: PLY data truncated: header declares 10 "):
        read_mesh(path)
    path.write_bytes(_binary_tri_ply(3, 2, 3))           # one face more than declared
    raw = read_mesh(path)
    assert len(raw.faces) == 2 and any("13 bytes after" in w for w in raw.warnings)


def test_ply_ascii_truncated_and_bad_index(tmp_path):
    head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n" \
           "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
    path = tmp_path / "a.ply"
    path.write_text(head + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    with pytest.raises(BadFileError, match="truncated: header declares 2 'face'"):
        read_mesh(path)
    path.write_text(head + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 3\n")
    with pytest.raises(BadFileError, match=r"1 PLY face vertex indices outside \[0, 3\) "
                                           r"\(first: PLY face 1 uses 3\)"):
        read_mesh(path)
    path.write_text(head + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 -1\n")
    with pytest.raises(BadFileError, match="uses -1"):
        read_mesh(path)


# ----------------------------------------------------------------------------- OFF
def test_off_ascii_comments_colours_polygons(tmp_path):
    lines = ["OFF", "# comment", f"{len(V)} {len(POLYS)} 0"]
    lines += [f"{x:.17g} {y:.17g} {z:.17g}  # vertex" for x, y, z in V]
    lines += [f"{len(p)} " + " ".join(map(str, p)) + " 0.5 0.25 1 0.75" for p in POLYS]
    path = tmp_path / "c.off"
    path.write_text("\n".join(lines) + "\n")
    raw = read_mesh(path)
    np.testing.assert_array_equal(raw.vertices, V)
    check_polygons(raw, V, POLYS)
    assert raw.normals is None


@pytest.mark.parametrize("layout", ["pmp", "geomview"])
def test_off_binary_layouts(tmp_path, layout):
    endian = "<" if layout == "pmp" else ">"
    out = b"OFF BINARY\n" + struct.pack(endian + "3i", len(V), len(POLYS), 0)
    out += np.asarray(V, dtype=endian + "f4").tobytes()
    for p in POLYS:
        out += struct.pack(f"{endian}{1 + len(p)}i", len(p), *p)
        if layout == "geomview":
            out += struct.pack(endian + "i", 0)
    path = tmp_path / "b.off"
    path.write_bytes(out)
    raw = read_mesh(path)
    np.testing.assert_array_equal(raw.vertices, V.astype(np.float32))
    check_polygons(raw, V.astype(np.float32).astype(np.float64), POLYS)


def test_off_truncated(tmp_path):
    path = tmp_path / "t.off"
    path.write_text("OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n")
    with pytest.raises(BadFileError, match="header declares 4 vertices and 2 faces"):
        read_mesh(path)


# ----------------------------------------------------------------------------- STL
def _binary_stl(tris, header=b"solid looks like ascii"):
    rec = np.zeros(len(tris), dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"] = [0, 0, 7]          # facet normals are not vertex normals
    rec["v"] = tris
    return header.ljust(80, b" ") + struct.pack("<I", len(tris)) + rec.tobytes()


def test_stl_binary_with_solid_header_welded_in_order(tmp_path):
    tris = V[[[0, 1, 2], [0, 2, 3], [1, 2, 5], [0, 1, 2]]]
    path = tmp_path / "s.stl"
    path.write_bytes(_binary_stl(tris))
    raw = read_mesh(path)
    assert raw.normals is None and raw.format == "stl"
    np.testing.assert_array_equal(raw.vertices[raw.faces], tris)     # same faces, same corners
    assert len(raw.vertices) == 5                                     # welded by exact position
    np.testing.assert_array_equal(raw.faces, [[0, 1, 2], [0, 2, 3], [1, 2, 4], [0, 1, 2]])


def test_stl_ascii_two_solids(tmp_path):
    def solid(name, tri):
        body = "".join(f"      vertex {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in tri)
        return (f"solid {name}\n  facet normal 0 0 1\n    outer loop\n{body}    endloop\n"
                f"  endfacet\nendsolid {name}\n")
    path = tmp_path / "a.stl"
    path.write_text(solid("one", V[[0, 1, 2]]) + solid("two", V[[5, 6, 8]]))
    raw = read_mesh(path)
    np.testing.assert_array_equal(raw.vertices[raw.faces], V[[[0, 1, 2], [5, 6, 8]]])


def test_stl_truncated_binary(tmp_path):
    path = tmp_path / "t.stl"
    path.write_bytes(_binary_stl(V[[[0, 1, 2], [0, 2, 3]]], header=b"binary")[:-20])
    with pytest.raises(BadFileError, match=r"t\.stl: not a valid STL file: as binary STL it is "
                                           r"164 bytes, but its header's 2 facets need 184"):
        read_mesh(path)


def test_polygon_with_many_corners_is_a_fan(tmp_path):
    """A 1000-gon (more than MAX_EAR_CLIP corners): fan from corner 0, still in place and convex
    here, so the fan tiles it; large polygons never make the reader quadratic."""
    from meshtool.io.polygons import MAX_EAR_CLIP
    n = 1000
    assert n > MAX_EAR_CLIP
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pos = np.column_stack([np.cos(t), np.sin(t), np.zeros(n)])
    path = tmp_path / "big.obj"
    path.write_text("".join(f"v {x:.17g} {y:.17g} 0\n" for x, y, _ in pos) + "f 1 2 3\n"
                    + "f " + " ".join(str(i + 1) for i in range(n)) + "\n")
    raw = read_mesh(path)
    check_polygons(raw, pos, [[0, 1, 2], list(range(n))])
    np.testing.assert_array_equal(raw.faces[1:, 0], 0)


def test_obj_one_dimensional_texcoords_and_vertex_colours(tmp_path):
    path = tmp_path / "vt1.obj"
    path.write_text("v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nvt 0.25\nvt 0.5\nvt 0.75\n"
                    "f 1/1 2/2 3/3\n")
    raw = read_mesh(path)
    np.testing.assert_array_equal(raw.vertex_attributes["texcoord"],
                                  [[0.25, 0], [0.5, 0], [0.75, 0]])
    np.testing.assert_array_equal(raw.vertex_attributes["color"], np.eye(3))
    np.testing.assert_array_equal(raw.vertices, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])


@pytest.mark.parametrize("endian", ["<", ">"])
def test_ply_binary_varying_lists_fast_path_equals_row_walk(endian):
    """Mixed list lengths with scalars before and after the list: the gathered fast path and
    the plain row-by-row reader give the same arrays."""
    from meshtool.io import ply_read
    rng = np.random.default_rng(3)
    el = ply_read._Element("face", 200, [ply_read._Prop("a", "i2"),
                                         ply_read._Prop("vertex_indices", "u4", "u1"),
                                         ply_read._Prop("b", "f8"), ply_read._Prop("c", "u1")])
    rows = []
    for _ in range(el.count):
        k = int(rng.integers(3, 7))
        rows.append(struct.pack(f"{endian}hB{k}IdB", int(rng.integers(-999, 999)), k,
                                *rng.integers(0, 10**9, k).tolist(), float(rng.random()),
                                int(rng.integers(0, 255))))
    data = b"junk" + b"".join(rows) + b"tail"
    fast, end_fast = ply_read._binary_one_list(data, 4, el, endian, "x.ply")
    slow, end_slow = ply_read._binary_walk(data, 4, el, endian, "x.ply")
    assert end_fast == end_slow == len(data) - 4
    for name in ("a", "b", "c"):
        np.testing.assert_array_equal(fast[name], slow[name])
        assert fast[name].dtype == slow[name].dtype
    for got, want in zip(fast["vertex_indices"], slow["vertex_indices"]):
        np.testing.assert_array_equal(got, want)
    with pytest.raises(BadFileError, match="truncated"):
        ply_read._binary_one_list(data[:-20], 4, el, endian, "x.ply")


def test_binary_ply_mixed_lists_trimesh_cannot(tmp_path):
    """A binary PLY with a triangle and then a quad: meshtool reads the triangle, then the
    quad's two triangles in its place; trimesh's binary PLY reader refuses the file (one of
    the reasons for meshtool's own reader, docs/io.md)."""
    trimesh = pytest.importorskip("trimesh")
    header = (b"ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\n"
              b"property float y\nproperty float z\nelement face 2\n"
              b"property list uchar int vertex_indices\nend_header\n")
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], "<f4")
    body = v.tobytes() + struct.pack("<B3i", 3, 0, 1, 4) + struct.pack("<B4i", 4, 0, 1, 2, 3)
    path = tmp_path / "mixed.ply"
    path.write_bytes(header + body)
    raw = read_mesh(path)
    assert raw.faces.tolist() == [[0, 1, 4], [0, 1, 2], [0, 2, 3]]
    assert raw.face_polygon.tolist() == [0, 1, 1]
    with pytest.raises(ValueError, match="unexpected length"):
        trimesh.load(path, process=False, force="mesh")
