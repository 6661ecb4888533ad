"""PLY output: same bytes as trimesh's export_ply, read back by plyfile, trimesh and pymeshlab."""

from __future__ import annotations

import numpy as np
import pytest

import meshtool
from meshtool.criteria import face_criteria
from meshtool.guard import skip_allowed
from meshtool.io.ply_write import ply_bytes, read_ply_record
from meshtool.mesh import Mesh
from meshtool.pipeline import bake, ply_vertex_properties


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@pytest.fixture(scope="module")
def baked():
    import trimesh
    s = trimesh.creation.icosphere(3)
    rng = np.random.default_rng(5)
    vn = _unit(s.vertices + rng.normal(scale=0.02, size=s.vertices.shape))
    n = len(s.vertices)
    colors = rng.integers(0, 256, size=(n, 4), dtype=np.uint8)
    uv = rng.random((n, 2)).astype(np.float32)
    m = Mesh(vertices=s.vertices, faces=s.faces, corner_normals=vn[s.faces], vertex_normals=vn,
             vertex_attributes={"color": colors, "texcoord": uv}, normals_source="file")
    return m, bake(m, threshold=0.01)


def _write(tmp_path, m, r, name="o.ply"):
    out = tmp_path / name
    meshtool.save(r, out)
    return out


def test_bytes_equal_trimesh_export_ply(baked):
    import trimesh
    m, r = baked
    props = {"eta": r.eta.astype(np.float32), "bound": r.bound.astype(np.float32),
             "normalize": r.normalize.astype(np.float32), "quality": r.eta.astype(np.float32)}
    ours = b"".join(bytes(c) for c in ply_bytes(m.vertices, m.faces, r.vertex_normals,
                                                 face_properties=props))
    t = trimesh.Trimesh(m.vertices, m.faces, vertex_normals=r.vertex_normals, process=False)
    t.face_attributes = props
    theirs = trimesh.exchange.ply.export_ply(t, encoding="binary", vertex_normal=True,
                                             include_attributes=True)
    theirs = theirs.replace(b"comment https://github.com/mikedh/trimesh\n", b"")
    assert ours == theirs


def test_written_in_blocks_equals_one_buffer(tmp_path, baked, monkeypatch):
    """write_ply packs WRITE_ROWS records at a time: the file is the same bytes as ply_bytes
    (vertex properties, float64 face properties cast to float32, a last partial block)."""
    from meshtool.io import ply_write
    m, r = baked
    vprops = ply_vertex_properties(m.vertex_attributes, m.n_vertices)
    props = {"eta": r.eta, "normalize": r.normalize.astype(np.float32)}
    rec = {"schema": "test"}
    one = b"".join(bytes(c) for c in ply_bytes(m.vertices, m.faces, r.vertex_normals,
                                                face_properties=props,
                                                vertex_properties=vprops, record=rec))
    monkeypatch.setattr(ply_write, "WRITE_ROWS", 97)
    assert m.n_faces % 97 and m.n_vertices % 97
    ply_write.write_ply(tmp_path / "b.ply", m.vertices, m.faces, r.vertex_normals,
                        face_properties=props, vertex_properties=vprops, record=rec)
    assert (tmp_path / "b.ply").read_bytes() == one
    assert one.endswith(np.float32(1.0 if r.normalize[-1] else 0.0).tobytes())


def test_plyfile_reads_schema_and_values(tmp_path, baked):
    import plyfile
    m, r = baked
    ply = plyfile.PlyData.read(str(_write(tmp_path, m, r)),
                               known_list_len={"face": {"vertex_indices": 3}})
    face = ply["face"]
    names = [p.name for p in face.properties]
    assert names == ["vertex_indices", "eta", "bound", "normalize", "quality"]
    assert {face[n].dtype for n in names[1:]} == {np.dtype("<f4")}      # one type (libigl)
    np.testing.assert_array_equal(face["eta"], r.eta.astype(np.float32))
    np.testing.assert_array_equal(face["quality"], r.eta.astype(np.float32))
    np.testing.assert_array_equal(face["bound"], r.bound.astype(np.float32))
    np.testing.assert_array_equal(face["normalize"], r.normalize.astype(np.float32))
    np.testing.assert_array_equal(np.stack(face["vertex_indices"]), m.faces)
    v = ply["vertex"]
    assert [p.name for p in v.properties] == ["x", "y", "z", "nx", "ny", "nz", "red", "green",
                                              "blue", "alpha", "s", "t"]
    assert v["red"].dtype == np.uint8 and v["s"].dtype == np.float32
    np.testing.assert_array_equal(v["alpha"], m.vertex_attributes["color"][:, 3])
    np.testing.assert_array_equal(np.c_[v["nx"], v["ny"], v["nz"]], r.vertex_normals)


def test_flags_equal_recomputation_from_stored_normals(tmp_path, baked):
    import plyfile
    m, r = baked
    ply = plyfile.PlyData.read(str(_write(tmp_path, m, r)))
    v, f = ply["vertex"], ply["face"]
    vn = np.c_[v["nx"], v["ny"], v["nz"]].astype(np.float64)
    faces = np.stack(f["vertex_indices"]).astype(np.int64)
    crit = face_criteria(vn[faces])
    expected = ~skip_allowed(crit.eta, 0.01)
    np.testing.assert_array_equal(f["normalize"] == 1.0, expected)
    assert 0 < expected.sum() < len(expected)                 # both groups are exercised


def test_trimesh_reads_back(tmp_path, baked):
    import trimesh
    m, r = baked
    t = trimesh.load(str(_write(tmp_path, m, r)), process=False)
    np.testing.assert_array_equal(t.faces, m.faces)
    np.testing.assert_allclose(t.vertices, m.vertices, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(np.asarray(t.vertex_normals, np.float32), r.vertex_normals)
    raw = t.metadata["_ply_raw"]["face"]["data"]
    np.testing.assert_array_equal(raw["normalize"], r.normalize.astype(np.float32))


def test_pymeshlab_keeps_quality_and_normals(tmp_path, baked):
    pymeshlab = pytest.importorskip("pymeshlab")
    m, r = baked
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(_write(tmp_path, m, r)))
    cm = ms.current_mesh()
    assert cm.face_number() == m.n_faces and cm.vertex_number() == m.n_vertices
    assert cm.has_face_scalar()                                   # PLY "quality" -> face scalar
    np.testing.assert_array_equal(cm.face_scalar_array().astype(np.float32),
                                  r.eta.astype(np.float32))
    np.testing.assert_allclose(cm.vertex_normal_matrix(), r.vertex_normals, rtol=0, atol=1e-7)


def test_record_round_trip_and_strict_json(tmp_path, baked):
    m, r = baked
    out = _write(tmp_path, m, r)
    rec = read_ply_record(out)
    assert rec["schema"] == "meshtool/1"
    assert rec["parameters"]["threshold"] == 0.01
    assert rec["stats"]["faces_normalize"] == int(r.normalize.sum())


def test_infinite_criteria_are_stored_as_inf_and_quality_finite(tmp_path):
    import plyfile
    n = _unit([[0, 0, 1]] * 3)
    n[2] = np.nan
    m = Mesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 2]],
             corner_normals=n[None], vertex_normals=n)
    r = bake(m)
    out = _write(tmp_path, m, r)
    f = plyfile.PlyData.read(str(out))["face"]
    assert np.isposinf(f["eta"][0]) and np.isposinf(f["bound"][0])
    assert f["quality"][0] == np.finfo(np.float32).max
    assert f["normalize"][0] == 1.0
    assert read_ply_record(out)["stats"]["eta_max"] is None       # strict JSON, no Infinity


def test_crease_split_written_per_corner(tmp_path):
    import plyfile
    # two triangles folded along the shared edge (1, 2) with per-face (flat) corner normals
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 1]], float)
    f = np.array([[0, 1, 2], [1, 3, 2]])
    fn = _unit(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]))
    cn = np.repeat(fn[:, None, :], 3, axis=1)
    m = Mesh(vertices=v, faces=f, corner_normals=cn, vertex_normals=None)
    r = bake(m)
    ply = plyfile.PlyData.read(str(_write(tmp_path, m, r)))
    pv, pf = ply["vertex"], ply["face"]
    assert pv.count == 6
    faces = np.stack(pf["vertex_indices"])
    vn = np.c_[pv["nx"], pv["ny"], pv["nz"]]
    np.testing.assert_array_equal(vn[faces], cn.astype(np.float32))
    np.testing.assert_array_equal(np.c_[pv["x"], pv["y"], pv["z"]][faces],
                                  v[f].astype(np.float32))
    assert list(pf["eta"]) == [0.0, 0.0]


def test_vertex_property_flattening():
    n = 3
    props = ply_vertex_properties({"color": np.zeros((n, 3), np.uint8), "uv": np.zeros((n, 2)),
                                   "weird": np.zeros((n, 2), np.float32), "x": np.zeros(n),
                                   "bad": np.zeros(n + 1)}, n)
    assert list(props) == ["red", "green", "blue", "s", "t", "weird_0", "weird_1"]
    assert props["red"].dtype == np.uint8 and props["s"].dtype == np.float32
    gl = ply_vertex_properties({"TEXCOORD_0": np.zeros((n, 2)), "TEXCOORD_1": np.zeros((n, 2))}, n)
    assert list(gl) == ["s", "t", "TEXCOORD_1_0", "TEXCOORD_1_1"]


def test_save_refuses_to_overwrite_its_input(tmp_path, baked):
    m, r = baked
    src = _write(tmp_path, m, r, "in.ply")
    m2 = m.replace(path=str(src))
    with pytest.raises(meshtool.MeshtoolError, match="refusing to overwrite the input"):
        meshtool.save(r, src, source=src)
    # the earlier form save(mesh, result, path): deprecated, the mesh's path is the input
    with pytest.warns(DeprecationWarning), \
            pytest.raises(meshtool.MeshtoolError, match="refusing to overwrite the input"):
        meshtool.save(m2, r, src)


def _small_shared():
    from conftest import shared_mesh_files
    return [p for p in shared_mesh_files()
            if p.suffix.lower() in (".ply", ".obj", ".off", ".stl") and p.stat().st_size < 400_000]


@pytest.mark.parametrize("src", _small_shared(), ids=lambda p: p.name)
def test_shared_meshes_flags_from_stored_normals(src, tmp_path):
    """Every small real mesh: baked through the batch API, read back, flags recomputed."""
    import plyfile
    from meshtool.kernels.geometry import face_degenerate
    from meshtool.batch import bake_files
    (res,) = bake_files([src], tmp_path, jobs=1, summary=False)
    if res.status == "failed":        # a file with a known problem: a clear one-line error
        assert res.error.startswith(str(src)) and "\n" not in res.error
        return
    ply = plyfile.PlyData.read(res.output)
    v, f = ply["vertex"], ply["face"]
    assert f.count == res.faces
    vn = np.c_[v["nx"], v["ny"], v["nz"]].astype(np.float64)
    pos = np.c_[v["x"], v["y"], v["z"]].astype(np.float64)
    faces = np.stack(f["vertex_indices"]).astype(np.int64)
    crit = face_criteria(vn[faces])
    np.testing.assert_array_equal(f["eta"], crit.eta.astype(np.float32))
    # skip allowed by the stored normals' eta <=> flag 0, except degenerate faces (always 1)
    may_skip = skip_allowed(crit.eta, 0.005)
    got = f["normalize"] == 1.0
    assert np.all(got[~may_skip])
    extra = got & may_skip
    assert np.all(face_degenerate(pos, faces)[extra]), np.flatnonzero(extra)[:10]
    assert int(got.sum()) == res.faces_normalize


def test_pending_record_value_is_written_after_the_body(tmp_path, baked, monkeypatch):
    """A Pending record value (the bake's geometry checksum, computed while the body is
    written) is waited for after the body and ends up in the header: the file is the same
    bytes as with the value given."""
    from concurrent.futures import Future

    from meshtool.io import ply_write
    m, r = baked
    elements = ply_write._simple_elements(m.vertices, m.faces, r.vertex_normals,
                                          {"eta": r.eta}, None)
    value = "x" * 37
    order = []

    class Late(Future):
        def result(self, timeout=None):
            order.append("result")
            return value

    real_blocks = ply_write._blocks

    def blocks(el, rows):
        order.append(f"body {el.name}")
        yield from real_blocks(el, rows)

    monkeypatch.setattr(ply_write, "_blocks", blocks)
    ply_write.write_elements(tmp_path / "p.ply", elements,
                             record={"a": 1, "checksum": ply_write.Pending("0" * 37, Late())})
    assert order == ["body vertex", "body face", "result"]         # waited for last
    monkeypatch.setattr(ply_write, "_blocks", real_blocks)
    ply_write.write_elements(tmp_path / "v.ply", elements, record={"a": 1, "checksum": value})
    assert (tmp_path / "p.ply").read_bytes() == (tmp_path / "v.ply").read_bytes()
    assert read_ply_record(tmp_path / "p.ply")["checksum"] == value
    done = Future()
    done.set_result(value)
    assert b"".join(bytes(c) for c in ply_write.encode_ply(
        elements, record={"a": 1, "checksum": ply_write.Pending("0" * 37, done)})) == \
        (tmp_path / "v.ply").read_bytes()


def test_pending_record_value_that_fails_or_changes_length_writes_nothing(tmp_path, baked):
    from concurrent.futures import Future

    from meshtool.io import ply_write
    m, r = baked
    elements = ply_write._simple_elements(m.vertices, m.faces, r.vertex_normals, {}, None)
    bad = Future()
    bad.set_exception(IndexError("face indices outside [0, 3)"))
    with pytest.raises(IndexError, match="outside"):
        ply_write.write_elements(tmp_path / "f.ply", elements,
                                 record={"checksum": ply_write.Pending("0" * 5, bad)})
    longer = Future()
    longer.set_result("123456")
    with pytest.raises(ValueError, match="placeholder"):
        ply_write.write_elements(tmp_path / "g.ply", elements,
                                 record={"checksum": ply_write.Pending("0" * 5, longer)})
    assert sorted(p.name for p in tmp_path.iterdir()) == []     # no output, no temp file


def test_bake_on_two_threads_writes_the_bytes_of_one(tmp_path):
    """The geometry checksum is computed during the write on two threads (overlapped), inline
    on one: the same file, and its record's checksum is the one of the stored geometry."""
    from meshtool.bench.bake import write_input_ply
    from meshtool.io.checksum import face_geometry_checksum
    from meshtool.kernels import jit
    import plyfile
    src = tmp_path / "in.ply"
    write_input_ply(src, 5000)
    outs = []
    for n in (1, 2):
        with jit.num_threads(n):
            m = meshtool.load(src)
            outs.append(tmp_path / f"o{n}.ply")
            meshtool.save(bake(m), outs[-1])
    assert outs[0].read_bytes() == outs[1].read_bytes()
    ply = plyfile.PlyData.read(str(outs[1]))
    v = ply["vertex"]
    pos = np.stack([v["x"], v["y"], v["z"]], axis=1)
    nrm = np.stack([v["nx"], v["ny"], v["nz"]], axis=1)
    faces = np.stack(ply["face"]["vertex_indices"])
    assert read_ply_record(outs[1])["checksum"] == face_geometry_checksum(faces, pos, nrm)


def test_blockwise_column_writes_the_bytes_of_its_array(tmp_path, monkeypatch):
    """A Blockwise column (the bake's quality: eta as float32, +inf as the float32 maximum)
    computed per block of records, also through a row selection, is the same file as the
    column computed whole."""
    from meshtool.bake.save import _quality
    from meshtool.io import ply_write
    from meshtool.io.ply_write import Blockwise, PlyElement, PlyProperty
    rng = np.random.default_rng(4)
    eta = rng.random(1000) * 10.0 ** rng.integers(-3, 40, size=1000)
    eta[[3, 17]] = np.inf
    eta[5] = 1e300
    rows = rng.integers(0, 1000, size=1500)
    whole = _quality(eta)
    assert whole[3] == whole[5] == np.finfo(np.float32).max
    monkeypatch.setattr(ply_write, "WRITE_ROWS", 97)
    files = []
    for k, col in enumerate((whole, Blockwise(eta, _quality))):
        el = PlyElement("face", 1500, (PlyProperty(("quality",), col, np.dtype("<f4")),),
                        rows=rows)
        files.append(tmp_path / f"{k}.ply")
        ply_write.write_elements(files[-1], [el])
    assert files[0].read_bytes() == files[1].read_bytes()
    assert np.array_equal(np.asarray(Blockwise(eta, _quality)), whole)


def test_release_caches_drops_only_what_is_computed_again(baked):
    """Mesh.release_caches: the face areas and the corner normals gathered from the vertex
    normals go, and come back with the same values; corner normals given are kept."""
    m, _ = baked
    area = m.face_areas().copy()
    corner = m.corner_normals.copy()                 # given at construction here
    m.release_caches()
    assert "_face_areas" not in m.__dict__ and "corner_normals" in m.__dict__
    assert np.array_equal(m.face_areas(), area) and np.array_equal(m.corner_normals, corner)
    lazy = Mesh(vertices=m.vertices, faces=m.faces, corner_normals=None,
                vertex_normals=m.vertex_normals)
    gathered = lazy.corner_normals
    lazy.release_caches()
    assert "corner_normals" not in lazy.__dict__ and "_face_areas" not in lazy.__dict__
    assert np.array_equal(lazy.corner_normals, gathered)
    assert np.array_equal(lazy.face_areas(), area)
