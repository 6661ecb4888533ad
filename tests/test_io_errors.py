"""read_mesh on bad input: always a MeshtoolError whose message is "PATH: reason"."""

from __future__ import annotations

import numpy as np
import pytest

from meshtool.errors import BadFileError, MeshtoolError, UnsupportedFormatError
from meshtool.io import MESH_EXTENSIONS, read_mesh


@pytest.mark.parametrize("ext", MESH_EXTENSIONS)
def test_empty_file(tmp_path, ext):
    path = tmp_path / f"empty{ext}"
    path.write_bytes(b"")
    with pytest.raises(BadFileError) as exc:
        read_mesh(path)
    assert str(exc.value) == f"{path}: empty file (0 bytes)"


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("ext", MESH_EXTENSIONS)
def test_random_bytes(tmp_path, ext, seed):
    path = tmp_path / f"random{ext}"
    path.write_bytes(np.random.default_rng(seed).integers(0, 256, 3000, dtype=np.uint8).tobytes())
    with pytest.raises(BadFileError) as exc:
        read_mesh(path)
    assert str(exc.value).startswith(f"{path}: ")


@pytest.mark.parametrize("ext", MESH_EXTENSIONS)
def test_text_without_faces(tmp_path, ext):
    path = tmp_path / f"words{ext}"
    path.write_text("hello world\nthis is not a mesh\n")
    with pytest.raises(BadFileError) as exc:
        read_mesh(path)
    assert str(exc.value).startswith(f"{path}: ")


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(BadFileError, match=r"nope\.ply: file not found$"):
        read_mesh(tmp_path / "nope.ply")
    (tmp_path / "dir.obj").mkdir()
    with pytest.raises(BadFileError, match=r"dir\.obj: is a directory"):
        read_mesh(tmp_path / "dir.obj")


def test_unknown_extension(tmp_path):
    path = tmp_path / "mesh.fbx"
    path.write_bytes(b"x")
    with pytest.raises(UnsupportedFormatError, match=r"mesh\.fbx: unsupported file extension '\.fbx'"):
        read_mesh(path)


def test_vertices_only_is_an_error(tmp_path):
    path = tmp_path / "points.obj"
    path.write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(BadFileError, match=r"points\.obj: OBJ file has no faces"):
        read_mesh(path)
    path = tmp_path / "points.ply"
    path.write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                    "property float z\nend_header\n0 0 0\n")
    with pytest.raises(BadFileError, match=r"points\.ply: PLY file has no 'face' element"):
        read_mesh(path)


@pytest.mark.parametrize("cut", [10, 60, 150, 200, 260])
def test_truncated_ascii_and_binary_never_escape(tmp_path, cut):
    """Cut-off files: either load (a shorter valid prefix) or raise BadFileError; nothing else."""
    ply = ("ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\n"
           "property float y\nproperty float z\nelement face 2\n"
           "property list uchar int vertex_indices\nend_header\n").encode()
    ply += np.arange(12, dtype="<f4").tobytes() + bytes([3]) + np.array([0, 1, 2], "<i4").tobytes()
    ply += bytes([3]) + np.array([0, 2, 3], "<i4").tobytes()
    obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 3 4\n" * 5
    for name, data in (("t.ply", ply), ("t.obj", obj)):
        path = tmp_path / name
        path.write_bytes(data[:cut])
        try:
            read_mesh(path)
        except MeshtoolError as err:
            assert isinstance(err, BadFileError) and str(err).startswith(f"{path}: ")
