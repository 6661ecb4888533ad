"""meshtool verify: readers, the verdict, the checksum, the CLI (exit codes, lines, JSON, --fix).

Analytic cases are small PLYs written with plyfile (an independent writer); real files are the
bake's own outputs of data/default.ply and of the shared glTF set.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from plyfile import PlyData, PlyElement

import meshtool
from meshtool.cli import main
from meshtool.errors import BadFileError, BadParameterError
from meshtool.io.checksum import face_geometry_checksum, parts_checksum
from meshtool.kernels.criteria import face_bound
from meshtool.verify import verify, verify_files
from meshtool.verify.parts import fan_triangles

REPO = Path(__file__).resolve().parent.parent
DEFAULT_PLY = REPO / "data" / "default.ply"
GLTF_ASSETS = ["SheenChair-glTF/SheenChair.gltf", "BoxInterleaved-glTF/BoxInterleaved.gltf",
               "SimpleSparseAccessor-glTF/SimpleSparseAccessor.gltf",
               "Lantern-glTF-Quantized/Lantern.gltf", "MeshPrimitiveModes-glTF/MeshPrimitiveModes.gltf",
               "OrientationTest-glTF-Binary/OrientationTest.glb", "Fox-glTF-Binary/Fox.glb",
               "SimpleMeshes-glTF/SimpleMeshes.gltf"]


def write_ply(path, normals, faces, normalize=None, comments=(), positions=None):
    """A PLY with vertex normals and (optionally) a float face property ``normalize``."""
    normals = np.asarray(normals, dtype=np.float32)
    pos = np.zeros_like(normals) if positions is None else np.asarray(positions, np.float32)
    pos = pos + np.arange(len(normals))[:, None] * np.float32(0.25)   # distinct positions
    v = np.empty(len(normals), dtype=[(k, "f4") for k in ("x", "y", "z", "nx", "ny", "nz")])
    for i, k in enumerate("xyz"):
        v[k] = pos[:, i]
    for i, k in enumerate(("nx", "ny", "nz")):
        v[k] = normals[:, i]
    fields = [("vertex_indices", "i4", (len(faces[0]),))]
    if normalize is not None:
        fields.append(("normalize", "f4"))
    f = np.empty(len(faces), dtype=fields)
    f["vertex_indices"] = faces
    if normalize is not None:
        f["normalize"] = normalize
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(f, "face")],
            comments=list(comments)).write(str(path))
    return path


def spread(phi):
    """Unit normals (0,0,1) and one at angle phi from it, around the y axis."""
    return [[0, 0, 1], [np.sin(phi), 0, np.cos(phi)], [0, 0, 1]]


# ----------------------------------------------------------------- the verdict, analytic

def test_a_spread_skip_face_is_unsafe_with_its_exact_bound(tmp_path):
    # face 0: three equal normals (bound 0); face 1: normals 0.3 rad apart on one edge: the
    # shortest interpolated normal is the edge midpoint, bound = 1 - cos(0.15)
    n = np.array([[0, 0, 1]] * 3 + spread(0.3), dtype=np.float64)
    p = write_ply(tmp_path / "a.ply", n, [[0, 1, 2], [3, 4, 5]], normalize=[0, 0])
    r = verify(p)
    assert (r.faces, r.flagged, r.faces_skip, r.unsafe, r.missing) == (2, 2, 2, 1, 0)
    want = face_bound(np.asarray(n, dtype=np.float32).astype(np.float64)[[3, 4, 5]][None])[0]
    assert r.worst_bound == pytest.approx(1 - np.cos(0.15), abs=1e-6)
    assert r.worst_bound == pytest.approx(want, rel=1e-12)
    assert (r.threshold, r.threshold_source, r.criterion) == (0.005, "default", "bound")
    assert not r.safe and r.geometry_changed is None and not r.has_record
    # flagged normalize, it is safe; a threshold above its bound makes it safe too
    assert verify(write_ply(tmp_path / "b.ply", n, [[0, 1, 2], [3, 4, 5]],
                            normalize=[0, 1])).safe
    assert verify(p, threshold=0.0113).safe
    assert verify(p, threshold=0.0112).unsafe == 1          # 1 - cos(0.15) = 0.011229


def test_the_criterion_option_checks_eta(tmp_path):
    # eta is the sum of three edge errors: above the bound on a spread face
    n = np.array(spread(0.2) + [[0, 0, 1]] * 3)
    p = write_ply(tmp_path / "a.ply", n, [[0, 1, 2], [3, 4, 5]], normalize=[0, 0])
    assert verify(p, threshold=0.006).safe                  # bound 1 - cos(0.1) = 0.004996
    r = verify(p, threshold=0.006, criterion="eta")         # eta = 2 * 0.004996
    assert r.unsafe == 1 and r.worst_bound == pytest.approx(2 * 0.004996, abs=1e-5)
    with pytest.raises(BadParameterError, match="unknown criterion"):
        verify(p, criterion="nope")


def test_normals_are_read_as_stored_not_made_unit(tmp_path):
    # flat normals of length 0.99: a renderer that skips normalization is 1 % dark
    n = np.full((3, 3), [0, 0, 0.99])
    r = verify(write_ply(tmp_path / "a.ply", n, [[0, 1, 2]], normalize=[0]))
    assert r.unsafe == 1 and r.worst_bound == pytest.approx(0.01, abs=1e-7)


def test_missing_flags_and_polygons(tmp_path):
    n = np.array([[0, 0, 1]] * 4)
    # a quad (two fan triangles) flagged skip; a NaN flag is no flag
    p = write_ply(tmp_path / "q.ply", n, [[0, 1, 2, 3], [3, 2, 1, 0]], normalize=[0, np.nan])
    r = verify(p)
    assert (r.faces, r.flagged, r.missing, r.unsafe, r.worst_bound) == (2, 1, 1, 0, 0.0)
    assert not r.safe


def test_fan_triangles():
    tri, face = fan_triangles([3, 5, 2, 4])
    assert face.tolist() == [0, 1, 1, 1, 3, 3]
    assert tri.tolist() == [[0, 1, 2], [3, 4, 5], [3, 5, 6], [3, 6, 7], [10, 11, 12],
                            [10, 12, 13]]


@pytest.mark.parametrize("case, message", [
    ("no_flags", "no normalize flags in its 1 faces"),
    ("no_normals", "no vertex normals"),
    ("not_ply", "cannot read PLY"),
    ("extension", "not a baked file meshtool verifies"),
    ("missing", "no such file"),
])
def test_bad_input_is_one_clear_error(tmp_path, case, message):
    p = tmp_path / "x.ply"
    if case == "no_flags":
        write_ply(p, np.full((3, 3), [0, 0, 1.0]), [[0, 1, 2]])
    elif case == "no_normals":
        v = np.zeros(3, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
        f = np.array([([0, 1, 2], 0.0)], dtype=[("vertex_indices", "i4", (3,)),
                                                ("normalize", "f4")])
        PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(f, "face")]).write(str(p))
    elif case == "not_ply":
        p.write_bytes(b"solid nothing\n")
    elif case == "extension":
        p = tmp_path / "x.obj"
        p.write_text("v 0 0 0\n")
    with pytest.raises(BadFileError) as exc:
        verify(p)
    assert str(exc.value).startswith(str(p) + ": ") and message in str(exc.value)
    assert "\n" not in str(exc.value)


# ----------------------------------------------------------------- the checksum

def test_checksum_ignores_order_and_indexing_and_sees_every_bit():
    rng = np.random.default_rng(7)
    pos = rng.normal(size=(30, 3)).astype(np.float32)
    nrm = rng.normal(size=(30, 3)).astype(np.float32)
    faces = rng.integers(0, 30, size=(40, 3))
    c = face_geometry_checksum(faces, pos, nrm)
    perm = rng.permutation(40)
    assert face_geometry_checksum(faces[perm], pos, nrm) == c            # face order
    vperm = rng.permutation(30)                                          # vertex order
    inv = np.argsort(vperm)
    assert face_geometry_checksum(inv[faces], pos[vperm], nrm[vperm]) == c
    assert face_geometry_checksum(np.arange(120).reshape(40, 3), pos[faces].reshape(-1, 3),
                                  None, nrm[faces]) == c                 # unwelded, per corner
    assert parts_checksum([(faces[:10], pos, nrm, None), (faces[10:], pos, nrm, None)]) == c
    for arr in (pos, nrm):                                               # one bit anywhere
        bits = arr.view(np.uint32)
        k = int(faces[5, 1])
        bits[k, 2] ^= 1
        assert face_geometry_checksum(faces, pos, nrm) != c
        bits[k, 2] ^= 1
    assert face_geometry_checksum(faces[:, [0, 2, 1]], pos, nrm) != c    # winding
    assert face_geometry_checksum(faces[:-1], pos, nrm) != c             # a face removed
    dup = np.concatenate([faces, faces[:1]])
    assert face_geometry_checksum(dup, pos, nrm) != c                    # a face added


@pytest.mark.parametrize("face_dtype", [np.int32, np.int64])
@pytest.mark.parametrize("per_corner", [False, True])
def test_checksum_kernel_is_the_numpy_definition(face_dtype, per_corner):
    """The compiled pass (every mesh of COLD_FACES faces or more, or once cached) gives the
    numpy definition's integers bit for bit, NaN payloads and signed zeros included."""
    from meshtool.io.checksum import _compiled_sums, _numpy_sums

    rng = np.random.default_rng(11)
    pos = rng.normal(size=(200, 3)).astype(np.float32)
    nrm = rng.normal(size=(200, 3)).astype(np.float32)
    nrm.view(np.uint32)[3, 1] = 0x7FC01234          # NaNs with different payloads, one -NaN
    nrm.view(np.uint32)[4, 0] = 0xFFC00001
    pos[5, 2] = -0.0
    pos[6, 0] = np.inf
    faces = rng.integers(0, 200, size=(1000, 3)).astype(face_dtype)
    vn, cn = (None, nrm[faces]) if per_corner else (nrm, None)
    got = _compiled_sums(faces, pos, vn, cn)
    assert got == _numpy_sums(faces, pos, vn, cn)[1:]
    # canonical NaN: another payload at the same place gives the same sums
    nrm.view(np.uint32)[3, 1] = 0x7FC00000
    vn, cn = (None, nrm[faces]) if per_corner else (nrm, None)
    assert _compiled_sums(faces, pos, vn, cn) == got


def test_checksum_of_float64_positions_rounds_them_as_astype_float32():
    """The compiled pass reads float64 positions and rounds each to float32 itself (no (V, 3)
    float32 copy): the checksum of their astype(float32), ties to even, beyond float32's range
    to inf, NaN, signed zeros and subnormals included, through the public function too."""
    from meshtool.io.checksum import _compiled_sums, _numpy_sums

    rng = np.random.default_rng(12)
    pos = rng.normal(size=(300, 3)) * np.exp(rng.uniform(-30, 30, size=(300, 1)))
    pos[0] = (1 + 2.0 ** -24, 1 + 3 * 2.0 ** -24, -(1 + 2.0 ** -24))   # ties
    pos[1] = (3.5e38, -1e300, 1e-46)                                     # overflow, underflow
    pos[2] = (np.nan, -0.0, 1.2e-40)                                     # a float32 subnormal
    nrm = rng.normal(size=(300, 3)).astype(np.float32)
    faces = rng.integers(0, 300, size=(2000, 3))
    with np.errstate(over="ignore"):
        pos32 = pos.astype(np.float32)
    want = _numpy_sums(faces, pos32, nrm, None)[1:]
    assert _compiled_sums(faces, pos, nrm, None) == want
    assert _compiled_sums(faces, pos32, nrm, None) == want
    assert face_geometry_checksum(faces, pos, nrm) == face_geometry_checksum(faces, pos32, nrm)


def test_a_baked_ply_verifies_and_sees_a_changed_normal(tmp_path):
    res = meshtool.bake_files([DEFAULT_PLY], tmp_path / "out", jobs=1)[0]
    r = verify(res.output)
    assert r.safe and r.has_record and r.geometry_changed is False
    assert (r.faces, r.faces_skip) == (res.faces, res.faces - res.faces_normalize)
    assert r.threshold_source == "record" and r.layouts == ("ply",)
    ply = PlyData.read(res.output)
    ply["vertex"]["nx"][0] = np.nextafter(ply["vertex"]["nx"][0], np.float32(2))
    ply.write(str(tmp_path / "edited.ply"))
    assert verify(tmp_path / "edited.ply").geometry_changed is True


# ----------------------------------------------------------------- glTF layouts, shared set

@pytest.mark.parametrize("layout", ["split", "portable", "features"])
@pytest.mark.parametrize("asset", GLTF_ASSETS)
def test_baked_gltf_verifies_with_its_own_decoding(tmp_path, shared_meshes, asset, layout):
    """The bake's checksum equals verify's own decoding (byteStride, sparse, quantized
    positions, strips and fans, instances): the decoders agree on every value."""
    res = meshtool.bake_files([shared_meshes / "gltf" / asset], tmp_path, gltf_layout=layout,
                              jobs=1, summary=False)[0]
    assert res.ok, res.error
    r = verify(res.output)
    assert r.safe, r
    assert r.geometry_changed is False
    assert r.layouts == (layout,)
    assert (r.faces, r.faces_normalize) == (res.faces, res.faces_normalize)


@pytest.mark.parametrize("layout", ["split", "portable", "features"])
@pytest.mark.parametrize("crease", [None, 30.0])
def test_a_ply_baked_to_glb_verifies_in_every_layout(tmp_path, layout, crease):
    """A non-glTF input (the glTF build path): the checksum of the faces as written, smooth
    and crease-split, in each layout."""
    src = Path(__file__).resolve().parent.parent / "data" / "default.ply"
    res = meshtool.bake_files([src], tmp_path, format="glb", gltf_layout=layout, jobs=1,
                              crease_angle_deg=crease, summary=False)[0]
    assert res.ok, res.error
    r = verify(res.output)
    assert r.safe and r.geometry_changed is False, r
    assert (r.faces, r.faces_normalize) == (res.faces, res.faces_normalize)


def _edit_gltf(path, edit):
    doc = json.loads(Path(path).read_text())
    edit(doc)
    Path(path).write_text(json.dumps(doc))


def test_feature_id_layout_and_foreign_feature_ids(tmp_path, shared_meshes):
    res = meshtool.bake_files([shared_meshes / "gltf" / GLTF_ASSETS[0]], tmp_path,
                              gltf_layout="portable", jobs=1, summary=False)[0]
    want = verify(res.output)

    def to_features(doc):           # the portable flag as a feature ID (0 skip, 1 normalize)
        for mesh in doc["meshes"]:
            for prim in mesh["primitives"]:
                prim["attributes"]["_FEATURE_ID_0"] = prim["attributes"].pop("_NORMALIZE")
    _edit_gltf(res.output, to_features)
    r = verify(res.output)
    assert r.layouts == ("features",)
    assert (r.faces_skip, r.unsafe, r.missing) == (want.faces_skip, 0, 0)
    _edit_gltf(res.output, lambda d: _label_features(d, "meshtool normalize"))
    assert verify(res.output).faces_skip == want.faces_skip
    _edit_gltf(res.output, lambda d: _label_features(d, "building ids"))   # someone else's IDs
    with pytest.raises(BadFileError, match="no normalize flags"):
        verify(res.output)


def _label_features(doc, label):
    for mesh in doc["meshes"]:
        for prim in mesh["primitives"]:
            prim["extensions"] = {"EXT_mesh_features": {"featureIds": [
                {"featureCount": 2, "attribute": 0, "label": label}]}}


def test_split_flags_from_materials_and_a_non_similarity_transform(tmp_path, shared_meshes):
    res = meshtool.bake_files([shared_meshes / "gltf" / GLTF_ASSETS[0]], tmp_path, jobs=1,
                              summary=False)[0]
    want = verify(res.output)

    def drop_extras(doc):           # what gltf-transform join does: primitive extras gone
        for mesh in doc["meshes"]:
            for prim in mesh["primitives"]:
                prim.pop("extras", None)
    _edit_gltf(res.output, drop_extras)
    r = verify(res.output)          # the normalize group's clone still says normalize
    assert r.layouts == ("material", "none")
    assert r.missing == want.faces_skip and r.faces_normalize == want.faces_normalize

    res = meshtool.bake_files([shared_meshes / "gltf" / GLTF_ASSETS[0]], tmp_path / "b",
                              jobs=1, summary=False)[0]
    _edit_gltf(res.output, lambda d: d["nodes"][0].update(scale=[1, 2, 1]))
    r = verify(res.output)
    mesh0_skip = sum(p["extras"]["meshtool"]["faces"] for p in
                     json.loads(Path(res.output).read_text())["meshes"][0]["primitives"]
                     if not p["extras"]["meshtool"]["normalize"])
    assert r.unsafe_transform == mesh0_skip > 0 and r.unsafe >= mesh0_skip


def test_usd_flags_verify(tmp_path):
    pytest.importorskip("pxr")
    from meshtool.io.usd_write import write_usd
    from meshtool.usd_export import stage_input_from_bake
    mesh = meshtool.load(DEFAULT_PLY)
    result = meshtool.bake(mesh)
    write_usd(tmp_path / "d.usda", stage_input_from_bake(mesh, result))
    r = verify(tmp_path / "d.usda")
    assert r.safe and r.layouts == ("usd primvar",) and r.geometry_changed is False
    assert r.faces_skip == result.stats.faces_skip
    text = (tmp_path / "d.usda").read_text()       # the primvar gone: the subsets say it
    start = text.index("int[] primvars:meshtool:normalize")
    end = text.index(")", text.index("interpolation", start)) + 1
    (tmp_path / "e.usda").write_text(text[:start] + text[end:])
    r2 = verify(tmp_path / "e.usda")
    assert r2.layouts == ("usd subsets",) and r2.faces_skip == r.faces_skip and r2.safe


# ----------------------------------------------------------------- API, batch, CLI

def test_api_names_and_callable_package(tmp_path):
    p = write_ply(tmp_path / "a.ply", np.full((3, 3), [0, 0, 1.0]), [[0, 1, 2]], normalize=[0])
    assert meshtool.verify(p).safe
    import meshtool.verify as pkg         # the package is callable as the function was
    assert pkg(p).safe and meshtool.verify(p).safe
    assert isinstance(meshtool.verify(p), meshtool.VerifyRecord)


def _run(args):
    return main(["verify", *(str(a) for a in args)])


def test_cli_exit_codes_lines_and_json(tmp_path, capsys):
    (tmp_path / "in").mkdir()
    ok = write_ply(tmp_path / "in" / "ok.ply", np.full((3, 3), [0, 0, 1.0]), [[0, 1, 2]],
                   normalize=[0])
    bad = write_ply(tmp_path / "in" / "bad.ply", np.array(spread(0.3)), [[0, 1, 2]],
                    normalize=[0])
    (tmp_path / "in" / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00junk")
    assert _run([ok]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{ok}: safe: 1 faces, 1 flagged (1 skip), 0 unsafe, 0 missing")
    js = tmp_path / "v.json"
    assert _run([tmp_path / "in", "--json", js, "-j", "1"]) == 1
    cap = capsys.readouterr()
    assert f"{bad}: UNSAFE: 1 faces" in cap.out
    errors = [ln for ln in cap.err.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith(f"error: {tmp_path / 'in' / 'broken.glb'}: ")
    doc = json.loads(js.read_text())
    by = {Path(f["path"]).name: f for f in doc["files"]}
    assert by["ok.ply"]["safe"] and by["bad.ply"]["unsafe"] == 1 and by["broken.glb"]["error"]
    assert _run([ok, "--threshold", "2"]) == 2
    assert _run([ok, "--fix"]) == 2
    assert _run([ok, "-o", tmp_path / "o"]) == 2
    assert _run([tmp_path / "empty-dir-that-is-missing"]) == 1


def test_cli_fix_rebakes_what_is_not_safe(tmp_path, capsys):
    res = meshtool.bake_files([DEFAULT_PLY], tmp_path / "baked", jobs=1)[0]
    ply = PlyData.read(res.output)       # a tool shortened the normals: 2 % dark on skip faces
    for k in ("nx", "ny", "nz"):
        ply["vertex"][k] *= np.float32(0.98)
    ply.write(str(tmp_path / "dark.ply"))
    assert _run([tmp_path / "dark.ply"]) == 1
    assert _run([tmp_path / "dark.ply", "--fix", "-o", tmp_path / "fixed", "-j", "1"]) == 0
    out = capsys.readouterr().out
    assert "fixed: 1 of 1 file(s) re-baked" in out
    r = verify(tmp_path / "fixed" / "dark.ply")
    assert r.safe and r.geometry_changed is False and r.faces == res.faces


def test_python_m_subprocess(tmp_path):
    p = write_ply(tmp_path / "a.ply", np.array(spread(0.3)), [[0, 1, 2]], normalize=[0])
    cp = subprocess.run([sys.executable, "-m", "meshtool", "verify", str(p)],
                        capture_output=True, text=True, cwd=REPO,
                        env={**__import__("os").environ, "PYTHONPATH": str(REPO)})
    assert cp.returncode == 1 and "UNSAFE" in cp.stdout and "Traceback" not in cp.stderr


def test_verify_files_on_a_folder_with_usd_extensions(tmp_path):
    d = tmp_path / "lib"
    d.mkdir()
    write_ply(d / "a.ply", np.full((3, 3), [0, 0, 1.0]), [[0, 1, 2]], normalize=[0])
    (d / "b.usda").write_text("#usda 1.0\n")
    recs = verify_files([d], jobs=1)
    assert [Path(r.path).name for r in recs] == ["a.ply", "b.usda"]
    assert recs[0].safe and recs[1].error is not None
    shutil.rmtree(d)


def test_checksum_is_the_same_for_any_thread_count_and_checks_indices(monkeypatch):
    """Split over threads (integer partial sums), the checksum does not depend on how many;
    an index outside the vertices is an IndexError, not a read out of bounds."""
    from meshtool.kernels import jit
    rng = np.random.default_rng(5)
    n = jit.SERIAL_ITEMS + 1001
    pos = rng.normal(size=(500, 3)).astype(np.float32)
    nrm = rng.normal(size=(500, 3)).astype(np.float32)
    faces = rng.integers(0, 500, size=(n, 3))
    with jit.num_threads(1):
        one = face_geometry_checksum(faces, pos, nrm)
        one_corner = face_geometry_checksum(faces, pos, None, nrm[faces])
    with jit.num_threads(jit.max_threads()):
        assert face_geometry_checksum(faces, pos, nrm) == one
        assert face_geometry_checksum(faces, pos, None, nrm[faces]) == one_corner == one
    monkeypatch.setattr(jit, "get_num_threads", lambda: 3)     # 3 ranges, whatever the CPU
    assert face_geometry_checksum(faces, pos, nrm) == one
    faces[-1, 2] = 500
    with pytest.raises(IndexError):
        face_geometry_checksum(faces, pos, nrm)
