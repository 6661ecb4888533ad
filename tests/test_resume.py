"""Resume that checks outputs (docs/bake.md, "Reruns"): an output is kept only when it and every
companion file exist with the recorded sizes and their checksums match; anything else is
rebaked, and the result's ``reason`` says why."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from meshtool.batch import MANIFEST_NAME, bake_files, read_manifest


def _sphere(path, subdiv=2):
    import trimesh
    trimesh.creation.icosphere(subdiv).export(str(path))
    return path


def _one(src, out, **kw):
    (r,) = bake_files([src], out, jobs=1, **kw)
    assert r.ok, r.error
    return r


@pytest.fixture
def baked(tmp_path):
    (tmp_path / "in").mkdir()
    src = _sphere(tmp_path / "in" / "s.ply")
    out = tmp_path / "out"
    r = _one(src, out)
    assert r.status == "baked" and r.reason == "no output yet"
    again = _one(src, out)
    assert again.status == "up to date" and again.reason == "outputs verified (sizes, checksums)"
    return src, out, Path(r.output)


def test_the_manifest_records_every_written_file(baked):
    src, out, dst = baked
    entry = read_manifest(out)["s.ply"]
    assert entry["files"] == [{"name": "s.ply", "size": dst.stat().st_size}]
    assert entry["input"]["size"] == src.stat().st_size and len(entry["flags_sha256"]) == 64
    summary = json.loads((out / "summary.json").read_text())
    assert summary["files"][0]["files"] == entry["files"]


def test_a_truncated_output_is_rebaked(baked):
    src, out, dst = baked
    size = dst.stat().st_size
    with open(dst, "r+b") as fh:
        fh.truncate(size - 100)
    r = _one(src, out)
    assert r.status == "baked"
    assert r.reason == f"s.ply is {size - 100:,} bytes, {size:,} when written (truncated or replaced)"
    assert dst.stat().st_size == size


def test_flipped_flags_of_the_same_size_are_rebaked(baked):
    """A PLY whose flags were changed in place (same size): its flag checksum differs."""
    import numpy as np
    import plyfile
    src, out, dst = baked
    ply = plyfile.PlyData.read(str(dst))
    face = ply["face"].data.copy()
    face["normalize"] = 1 - face["normalize"]
    tmp = dst.with_name("x.ply")
    plyfile.PlyData([ply["vertex"], plyfile.PlyElement.describe(face, "face")],
                    text=False, comments=ply.comments).write(str(tmp))
    data = dst.read_bytes()
    head = data[: data.index(b"end_header\n") + 11]
    new = tmp.read_bytes()
    new = head + new[new.index(b"end_header\n") + 11:]
    assert len(new) == len(data) and new != data
    dst.write_bytes(new)
    r = _one(src, out)
    assert r.status == "baked" and r.reason == "s.ply: its flags differ from the ones written (checksum)"
    assert np.array_equal(plyfile.PlyData.read(str(dst))["face"]["normalize"],
                          1 - face["normalize"])


def test_an_input_replaced_by_another_with_an_older_mtime_is_rebaked(baked, tmp_path):
    """cp -p, rsync -t, untar: a different input whose modification time is older than the
    output's (the old rule "output newer than input" alone would keep it)."""
    src, out, dst = baked
    other = _sphere(tmp_path / "other.ply", subdiv=3)
    old = dst.stat().st_mtime_ns - 3_600 * 10 ** 9
    os.utime(other, ns=(old, old))
    shutil.copy2(other, src)                       # cp -p: content and the older time
    assert src.stat().st_mtime_ns < dst.stat().st_mtime_ns
    r = _one(src, out)
    assert r.status == "baked" and r.faces == 1280
    assert r.reason == "input changed (its size or modification time is not the recorded one)"


def test_changed_parameters_and_scene_are_rebaked(baked, tmp_path):
    src, out, _ = baked
    r = _one(src, out, threshold=0.01)
    assert r.status == "baked" and r.reason == "parameters changed (threshold 0.005 -> 0.01)"
    scene = {"lights": [{"type": "directional", "direction": [0, 0, -1]}]}
    r = _one(src, out, threshold=0.01, scene=scene)
    assert r.status == "baked" and r.reason.startswith("parameters changed (scene None -> ")
    assert _one(src, out, threshold=0.01, scene=scene).status == "up to date"
    scene["lights"][0]["direction"] = [0, 1, -1]       # another scene, same keys
    r = _one(src, out, threshold=0.01, scene=scene)
    assert r.status == "baked" and r.reason.startswith("parameters changed (scene ")


def test_without_the_manifest_outputs_are_rebaked(baked):
    src, out, _ = baked
    (out / MANIFEST_NAME).unlink()
    r = _one(src, out)
    assert r.status == "baked" and r.reason == "no record of the written files in the manifest"
    assert _one(src, out).status == "up to date"


def test_overwrite_rebakes_and_says_so(baked):
    src, out, _ = baked
    r = _one(src, out, overwrite=True)
    assert r.status == "baked" and r.reason == "overwrite"


@pytest.fixture
def baked_gltf(shared_meshes, tmp_path):
    src = shared_meshes / "gltf" / "BoxInterleaved-glTF" / "BoxInterleaved.gltf"
    out = tmp_path / "out"
    r = _one(src, out)
    names = [f["name"] for f in r.files]
    assert names[0] == "BoxInterleaved.gltf" and names[1].endswith(".meshtool.bin")
    assert all("sha256" in f for f in r.files)
    assert _one(src, out).status == "up to date"
    return src, out, r


def test_a_deleted_gltf_buffer_is_rebaked(baked_gltf):
    src, out, r = baked_gltf
    bin_name = r.files[1]["name"]
    (out / bin_name).unlink()
    again = _one(src, out)
    assert again.status == "baked"
    assert again.reason == f"companion file {bin_name} is missing"
    assert (out / bin_name).is_file() and _one(src, out).status == "up to date"


def test_a_changed_gltf_buffer_of_the_same_size_is_rebaked(baked_gltf):
    src, out, r = baked_gltf
    p = out / r.files[1]["name"]
    data = bytearray(p.read_bytes())
    data[0] ^= 0xFF
    p.write_bytes(bytes(data))
    again = _one(src, out)
    assert again.status == "baked"
    assert again.reason == f"{r.files[1]['name']}: checksum differs from the one recorded when written"


def test_a_referenced_image_missing_in_the_input_is_not_a_written_file(shared_meshes, tmp_path):
    """Lantern.gltf references Lantern_baseColor.png, which the shared set lacks: the bake
    warns, the output references it too, and the manifest lists only the files written."""
    src = shared_meshes / "gltf" / "Lantern-glTF-Quantized" / "Lantern.gltf"
    r = _one(src, tmp_path / "out")
    names = [f["name"] for f in r.files]
    assert "Lantern_baseColor.png" not in names and "Lantern_normal.png" in names
    assert any("Lantern_baseColor.png" in w for w in r.warnings)
    assert _one(src, tmp_path / "out").status == "up to date"
