"""Broken and odd files (issue 7): each gives a clear result, a Mesh or a MeshtoolError that
names the file, never another exception and never a hang. Files are generated in tmp_path."""

from __future__ import annotations

import json

import numpy as np
import pytest

from meshtool.errors import BadFileError, MeshtoolError, UnsupportedFormatError

import hardcases as hc

V, F, N = hc.base_mesh()
EXTS = (".ply", ".obj", ".stl", ".off", ".glb", ".gltf")


@pytest.fixture(scope="module")
def read():
    """meshtool.io.read_mesh (a fixture so that cases name what they call)."""
    from meshtool.io import read_mesh
    return read_mesh


@pytest.fixture(scope="module")
def gltf(read):
    """The same reader, for the glTF / GLB cases."""
    return read


def _same_geometry(raw, vertices=V, faces=F, atol=1e-6):
    assert np.asarray(raw.faces).shape == np.asarray(faces).shape
    assert np.array_equal(np.asarray(raw.faces), np.asarray(faces))
    assert np.allclose(raw.vertices, vertices, atol=atol, rtol=0)


def _error(read, path, kind=MeshtoolError):
    got, value = hc.outcome(read, path)
    assert got == "error", f"{path.name} loaded ({len(value.faces)} faces) instead of failing"
    assert isinstance(value, kind), repr(value)
    return value


# ----------------------------------------------------------------------------- empty, random

@pytest.mark.parametrize("ext", EXTS)
def test_empty_file(read, tmp_path, ext):
    _error(read, hc.write(tmp_path, "empty" + ext, b""), BadFileError)


@pytest.mark.parametrize("ext", EXTS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_bytes_with_a_valid_extension(read, tmp_path, ext, seed):
    data = np.random.default_rng(seed).integers(0, 256, 3000, dtype=np.uint8).tobytes()
    _error(read, hc.write(tmp_path, "random" + ext, data))


def test_missing_file_and_folder(read, tmp_path):
    _error(read, tmp_path / "nope.ply", BadFileError)
    (tmp_path / "dir.ply").mkdir()
    _error(read, tmp_path / "dir.ply", BadFileError)


def test_unknown_extension(read, tmp_path):
    _error(read, hc.write(tmp_path, "mesh.xyz", hc.ply_binary(V, F)), UnsupportedFormatError)


# ----------------------------------------------------------------------------- truncation

@pytest.mark.parametrize("normals", [False, True])
@pytest.mark.parametrize("section", ["header_mid", "header_end", "vertex_mid", "vertex_end",
                                     "face_mid", "face_last_byte"])
def test_binary_ply_truncated_at_every_section(read, tmp_path, normals, section):
    data = hc.ply_binary(V, F, N if normals else None)
    cut = hc.sections_ply_binary(data, len(V), len(F), normals)[section]
    _error(read, hc.write(tmp_path, f"cut_{section}.ply", data[:cut]), BadFileError)


@pytest.mark.parametrize("where", ["header", "vertex", "face"])
def test_ascii_ply_truncated(read, tmp_path, where):
    data = hc.ply_ascii(V, F, N)
    h = data.index(b"end_header\n") + 11
    text_lines = data[h:].split(b"\n")
    cut = {"header": h // 2,
           "vertex": h + len(b"\n".join(text_lines[: len(V) // 2])) + 3,
           "face": h + len(b"\n".join(text_lines[: len(V) + len(F) // 2])) + 1}[where]
    _error(read, hc.write(tmp_path, f"cut_{where}.ply", data[:cut]), BadFileError)


@pytest.mark.parametrize("section", ["header_mid", "count_mid", "count_end", "triangles_mid",
                                     "last_byte"])
def test_binary_stl_truncated(read, tmp_path, section):
    data = hc.stl_binary(V, F)
    cut = hc.sections_stl_binary(data)[section]
    _error(read, hc.write(tmp_path, f"cut_{section}.stl", data[:cut]), BadFileError)


@pytest.mark.parametrize("section", ["header_mid", "header_end", "json_chunk_header_mid",
                                     "json_mid", "json_end", "bin_chunk_header_mid", "bin_start",
                                     "bin_mid", "last_byte"])
def test_glb_truncated_at_every_chunk(gltf, tmp_path, section):
    data = hc.glb_bytes(V, F, N)
    cut = hc.sections_glb(data)[section]
    _error(gltf, hc.write(tmp_path, f"cut_{section}.glb", data[:cut]), BadFileError)


@pytest.mark.parametrize("where", ["counts", "vertex", "face"])
def test_off_truncated(read, tmp_path, where):
    data = hc.off_ascii(V, F)
    lines = data.split(b"\n")
    keep = {"counts": 1, "vertex": 2 + len(V) // 2, "face": 2 + len(V) + len(F) // 2}[where]
    _error(read, hc.write(tmp_path, f"cut_{where}.off", b"\n".join(lines[:keep]) + b"\n"),
           BadFileError)


def test_ascii_stl_truncated_inside_a_facet(read, tmp_path):
    data = hc.stl_ascii(V, F)
    cut = data.index(b"vertex", len(data) // 2) + 10
    _error(read, hc.write(tmp_path, "cut.stl", data[:cut]), BadFileError)


def test_obj_truncated_mid_record_is_a_clear_result(read, tmp_path):
    """A cut OBJ may be a valid shorter OBJ; either a correct prefix or an error."""
    data = hc.obj_text(V, F)
    for frac in (0.3, 0.5, 0.9):
        p = hc.write(tmp_path, f"cut{frac}.obj", data[: int(len(data) * frac)])
        got, value = hc.outcome(read, p)
        if got == "ok":
            nf = len(value.faces)
            assert nf <= len(F)
            assert np.array_equal(value.faces, F[:nf])


# ----------------------------------------------------------------------------- lying headers

@pytest.mark.parametrize("writer", [hc.ply_binary, hc.ply_ascii])
@pytest.mark.parametrize("lie", [dict(header_vertices=len(V) + 5), dict(header_faces=len(F) + 5),
                                 dict(header_vertices=10**12), dict(header_faces=2**31 - 1)])
def test_ply_header_claims_more_than_the_file_holds(read, tmp_path, writer, lie):
    p = hc.write(tmp_path, "lie.ply", writer(V, F, N, **lie))
    _error(read, p, BadFileError)


@pytest.mark.parametrize("writer", [hc.ply_binary, hc.ply_ascii])
@pytest.mark.parametrize("lie", [dict(header_vertices=len(V) - 3), dict(header_faces=len(F) - 3)])
def test_ply_header_claims_less_than_the_file_holds(read, tmp_path, writer, lie):
    """Extra data after the declared elements: an error, or exactly the declared elements."""
    p = hc.write(tmp_path, "lie.ply", writer(V, F, N, **lie))
    got, value = hc.outcome(read, p)
    if got == "ok":
        assert len(value.faces) == lie.get("header_faces", len(F))
        assert len(value.vertices) == lie.get("header_vertices", len(V))
        assert value.faces.max() < len(value.vertices)


def test_off_header_lies(read, tmp_path):
    _error(read, hc.write(tmp_path, "more.off", hc.off_ascii(V, F, header_faces=len(F) + 2)),
           BadFileError)
    _error(read, hc.write(tmp_path, "huge.off", hc.off_ascii(V, F, header_vertices=10**12)),
           BadFileError)


@pytest.mark.parametrize("bad", [b"3 0 1 -\n", b"3 0 1 x\n", b"3 0 1 2.5\n"])
def test_off_face_record_with_a_stray_token(read, tmp_path, bad):
    """Found by the long fuzz run: '3 0 1 -' parsed to one corner short and surfaced as
    "cannot read OFF file (ValueError: cannot reshape array ...)"."""
    lines = hc.off_ascii(V, F).split(b"\n")
    lines[2 + len(V)] = bad.strip()
    err = _error(read, hc.write(tmp_path, "stray.off", b"\n".join(lines)), BadFileError)
    assert "OFF face records must be integers" in str(err), str(err)


def test_obj_number_with_an_underscore_names_the_record(read, tmp_path):
    """Found by the long fuzz run: '-0.45_7' is a number to Python's float() but not to the
    C parser, which surfaced as "cannot read OBJ file (ValueError: string or file could not
    be read to its end ...)"."""
    data = hc.obj_text(V, F, N).replace(b"\nvn ", b"\nvn 1_0 ", 1)
    err = _error(read, hc.write(tmp_path, "under.obj", data), BadFileError)
    assert "not a number: '1_0'" in str(err), str(err)


def test_binary_stl_count_lies(read, tmp_path):
    for count in (len(F) + 1, 2**32 - 1):
        p = hc.write(tmp_path, f"lie{count}.stl", hc.stl_binary(V, F, count=count))
        _error(read, p, BadFileError)


@pytest.mark.parametrize("line", [b"property", b"property list", b"property list uchar",
                                  b"property float", b"element", b"element face"])
def test_ply_header_lines_cut_short_name_the_line(read, tmp_path, line):
    """Found by the long fuzz run: a bare ``property`` line was an IndexError behind the
    catch-all ("cannot read PLY file (IndexError: ...)"); now the reason names the line."""
    data = hc.ply_binary(V, F, N).replace(b"property float nz", line, 1)
    err = _error(read, hc.write(tmp_path, "short.ply", data), BadFileError)
    assert "PLY header line 10" in str(err) and "Error:" not in str(err), str(err)


# ----------------------------------------------------------------------------- OBJ indices

def test_obj_negative_relative_indices_load_like_absolute(read, tmp_path):
    ref = read(hc.write(tmp_path, "abs.obj", hc.obj_text(V, F, N)))
    rel = read(hc.write(tmp_path, "rel.obj", hc.obj_text(V, F, N, relative=True)))
    _same_geometry(ref)
    assert np.array_equal(rel.faces, ref.faces)
    assert np.array_equal(rel.vertices, ref.vertices)
    assert np.allclose(rel.normals, ref.normals)


def test_obj_relative_indices_interleaved_with_vertices(read, tmp_path):
    """-1 means the last vertex defined *so far*, not the last of the file."""
    text = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 1 1 0\nf -3 -1 -2\n"
    raw = read(hc.write(tmp_path, "inter.obj", text))
    assert raw.faces.tolist() == [[0, 1, 2], [1, 3, 2]]


@pytest.mark.parametrize("shift, why", [(1, "one past the last vertex"), (-1, "index 0"),
                                        (-100, "relative index before the first vertex")])
def test_obj_indices_out_of_range(read, tmp_path, shift, why):
    if shift == -100:
        data = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n"
    else:
        data = hc.obj_text(V, F, index_shift=shift)
    err = _error(read, hc.write(tmp_path, "oob.obj", data))
    assert "index" in str(err).lower() or "range" in str(err).lower(), why


# ----------------------------------------------------------------------------- glTF

def test_gltf_missing_bin(gltf, tmp_path):
    p = hc.gltf_files(tmp_path, "nobin", V, F, N, write_bin=False)
    err = _error(gltf, p, BadFileError)
    assert "nobin.bin" in str(err)


def test_gltf_missing_image_still_loads_the_geometry(gltf, tmp_path):
    p = hc.gltf_files(tmp_path, "noimg", V, F, N, image_uri="missing_texture.png")
    got, raw = hc.outcome(gltf, p)
    assert got == "ok", raw
    _same_geometry(raw)


def test_glb_with_missing_external_image_loads(gltf, tmp_path):
    p = hc.write(tmp_path, "img.glb", hc.glb_bytes(V, F, N, image_uri="nothere.png"))
    got, raw = hc.outcome(gltf, p)
    assert got == "ok", raw
    _same_geometry(raw)


@pytest.mark.parametrize("delta", [64, -40, -4])
def test_glb_wrong_buffer_length(gltf, tmp_path, delta):
    """byteLength larger than the BIN chunk, or smaller than the bufferViews need."""
    _error(gltf, hc.write(tmp_path, "len.glb", hc.glb_bytes(V, F, N, byte_length_delta=delta)),
           BadFileError)


@pytest.mark.parametrize("delta", [64, -40])
def test_glb_bin_chunk_length_lies(gltf, tmp_path, delta):
    _error(gltf, hc.write(tmp_path, "chunk.glb", hc.glb_bytes(V, F, N, bin_chunk_delta=delta)),
           BadFileError)


def test_gltf_bin_shorter_than_declared(gltf, tmp_path):
    p = hc.gltf_files(tmp_path, "short", V, F, N)
    b = p.with_suffix(".bin")
    b.write_bytes(b.read_bytes()[:-50])
    _error(gltf, p, BadFileError)


@pytest.mark.parametrize("container", ["glb", "gltf"])
def test_draco_required_is_unsupported(gltf, tmp_path, container):
    req = ["KHR_draco_mesh_compression"]
    if container == "glb":
        p = hc.write(tmp_path, "draco.glb", hc.glb_bytes(V, F, N, extensions_required=req))
    else:
        p = hc.gltf_files(tmp_path, "draco", V, F, N, extensions_required=req)
    err = _error(gltf, p, UnsupportedFormatError)
    assert "KHR_draco_mesh_compression" in str(err)


def test_gltf_accessor_out_of_bounds(gltf, tmp_path):
    p = hc.gltf_files(tmp_path, "oob", V, F, N)
    doc = json.loads(p.read_text())
    doc["accessors"][0]["count"] = 10**6
    p.write_text(json.dumps(doc))
    _error(gltf, p, BadFileError)


def test_gltf_index_beyond_vertices(gltf, tmp_path):
    f = F.copy()
    f[3, 1] = len(V) + 7
    p = hc.write(tmp_path, "idx.glb", hc.glb_bytes(V, f, N))
    _error(gltf, p)


def test_gltf_json_garbage(gltf, tmp_path):
    _error(gltf, hc.write(tmp_path, "bad.gltf", b"{\"asset\": {\"version\": \"2.0\"}, \"meshes\": ["),
           BadFileError)
    _error(gltf, hc.write(tmp_path, "types.gltf", json.dumps(
        {"asset": {"version": "2.0"}, "meshes": [{"primitives": "x"}], "nodes": 5}).encode()))


def test_gltf_node_cycle_does_not_hang(gltf, tmp_path):
    p = hc.gltf_files(tmp_path, "cycle", V, F, N)
    doc = json.loads(p.read_text())
    doc["nodes"] = [{"mesh": 0, "children": [1]}, {"children": [0]}]
    p.write_text(json.dumps(doc))
    hc.outcome(gltf, p, seconds=20)


def test_gltf_node_dag_is_an_error_not_an_explosion(gltf, tmp_path):
    """Node k has node k+1 as a child twice: 2^40 instances if walked naively."""
    p = hc.gltf_files(tmp_path, "dag", V, F, N)
    doc = json.loads(p.read_text())
    doc["nodes"] = [{"children": [k + 1, k + 1]} for k in range(40)] + [{"mesh": 0}]
    doc["scenes"] = [{"nodes": [0]}]
    p.write_text(json.dumps(doc))
    err = _error(gltf, p, BadFileError)
    assert "twice" in str(err)


# ----------------------------------------------------------------------------- text encodings

def test_obj_with_non_utf8_bytes_loads(read, tmp_path):
    ref = read(hc.write(tmp_path, "plain.obj", hc.obj_text(V, F, N)))
    raw = read(hc.write(tmp_path, "latin.obj", hc.obj_text(V, F, N, comment=b"\xe6\xf8\xe5\xff")))
    assert np.array_equal(raw.faces, ref.faces)
    assert np.array_equal(raw.vertices, ref.vertices)


def test_ascii_ply_with_non_utf8_comment_loads(read, tmp_path):
    raw = read(hc.write(tmp_path, "latin.ply", hc.ply_ascii(V, F, N, comment=b"caf\xe9 \xff")))
    _same_geometry(raw, atol=1e-12)


def test_gltf_with_non_utf8_json_is_a_clear_result(gltf, tmp_path):
    p = hc.gltf_files(tmp_path, "enc", V, F, N)
    data = p.read_bytes().replace(b'"name": "patch"', b'"name": "p\xe6tch"')
    p.write_bytes(data)
    got, value = hc.outcome(gltf, p)
    if got == "ok":
        _same_geometry(value)
