"""Resources stay inside the asset: glTF buffers and images, OBJ ``mtllib`` and ``map_*``, PLY
``TextureFile`` are read only from inside the input's folder (or ``--asset-root``). Every
format, the default (a clear error) and ``--skip-outside-resources`` (listed under
``dropped``), and for every output: none contains the outside file's bytes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from asset_fixtures import GltfBuilder, meshlab_ply, obj_with_mtl
from meshtool.bake import BakeParameters, bake_file
from meshtool.errors import BadFileError

SECRET = b"\x89PNG\r\n\x1a\n" + b"TOP-SECRET-7f3a9c" * 8
OUTPUTS = [("ply", "split"), ("glb", "split"), ("gltf", "split"), ("gltf", "portable")]


@pytest.fixture
def layout(tmp_path):
    """tmp/asset/ (the input's folder) and tmp/private/ holding the secret."""
    (tmp_path / "asset").mkdir()
    (tmp_path / "private").mkdir()
    (tmp_path / "private" / "secret.png").write_bytes(SECRET)
    return tmp_path


def _gltf_with_image(folder: Path, uri: str, *, buffer_uri="data.bin") -> Path:
    g = GltfBuilder()
    pos = g.add(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32), 5126, "VEC3",
                min=[0, 0, 0], max=[1, 1, 0])
    uv = g.add(np.array([[0, 0], [1, 0], [0, 1]], np.float32), 5126, "VEC2")
    g.mesh({"attributes": {"POSITION": pos, "TEXCOORD_0": uv}, "material": 0})
    g.node(mesh=0)
    g.doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": 0}, "metallicFactor": 0.0},
        "emissiveTexture": {"index": 0}}]
    g.doc["textures"] = [{"source": 0}]
    g.doc["images"] = [{"uri": uri}]
    path = folder / "m.gltf"
    g.write(path, uri=buffer_uri)
    return path


def _no_secret(folder: Path):
    for p in Path(folder).rglob("*"):
        if p.is_file():
            assert SECRET[8:24] not in p.read_bytes(), p


def _bake_all(src, out: Path, **kw):
    got = []
    for fmt, lay in OUTPUTS:
        dst = out / lay / f"{src.stem}.{fmt}"
        got.append(bake_file(src, dst, params=BakeParameters(), fmt=fmt, layout=lay, **kw))
    return got


def _cases(layout: Path):
    """(name, input path) of a file referring outside its folder, one per format and way."""
    a = layout / "asset"
    secret = layout / "private" / "secret.png"
    out = []
    d = a / "gltf_dotdot"
    d.mkdir()
    out.append(("gltf image ..", _gltf_with_image(d, "../../private/secret.png")))
    d = a / "gltf_abs"
    d.mkdir()
    out.append(("gltf image absolute", _gltf_with_image(d, str(secret))))
    d = a / "gltf_scheme"
    d.mkdir()
    out.append(("gltf image file: URI", _gltf_with_image(d, secret.as_uri())))
    d = a / "gltf_link"
    d.mkdir()
    os.symlink(secret, d / "link.png")
    out.append(("gltf image symlink", _gltf_with_image(d, "link.png")))
    d = a / "obj_map"
    out.append(("obj map_Kd", obj_with_mtl(d, map_kd="../../private/secret.png")))
    d = a / "obj_lib"
    path = obj_with_mtl(d, mtllib="../../private/lib.mtl")
    (layout / "private" / "lib.mtl").write_text("newmtl wood\nmap_Kd secret.png\n")
    out.append(("obj mtllib", path))
    d = a / "ply_tex"
    d.mkdir()
    ply = d / "p.ply"
    meshlab_ply(ply)
    ply.write_text(ply.read_text().replace("TextureFile tex.png",
                                           "TextureFile ../../private/secret.png"))
    out.append(("ply TextureFile", ply))
    return out


def test_every_outside_reference_fails_the_file_by_default(layout):
    for name, src in _cases(layout):
        with pytest.raises(BadFileError) as exc:
            bake_file(src, layout / "out" / "x.ply", params=BakeParameters())
        msg = str(exc.value)
        assert msg.startswith(f"{src}: ") and "refused" in msg, (name, msg)
        assert any(w in msg for w in ("leaves", "absolute", "scheme", "symlink")), (name, msg)
    assert not (layout / "out").exists()                  # nothing was written


def test_skip_outside_resources_lists_them_and_no_output_holds_the_secret(layout):
    for name, src in _cases(layout):
        out = layout / "out" / src.parent.name
        for fb in _bake_all(src, out, skip_outside_resources=True):
            assert any("skipped" in d for d in fb.dropped), (name, fb.dropped)
            assert fb.files and all(Path(f).is_file() for f in fb.files), (name, fb.files)
            assert all(Path(f).resolve().is_relative_to(out.resolve()) for f in fb.files)
        _no_secret(out)


def test_skipped_gltf_image_leaves_a_valid_document(layout):
    from test_gltf_write import validate
    src = _gltf_with_image(layout / "asset", "../private/secret.png")
    out = layout / "out"
    fbs = _bake_all(src, out, skip_outside_resources=True)
    assert fbs[1].dropped[0].startswith("image 0 '../private/secret.png': leaves the asset folder")
    assert "material 0 baseColorTexture" in " ".join(fbs[1].dropped)
    doc = json.loads((out / "split" / "m.gltf").read_text())
    assert "images" not in doc and "textures" not in doc
    assert "baseColorTexture" not in json.dumps(doc["materials"])
    reps = validate([out / "split" / "m.glb", out / "split" / "m.gltf"])
    assert all(r["numErrors"] == 0 for r in reps.values()), reps


def test_a_buffer_outside_is_refused_even_when_skipping(layout):
    g = layout / "asset" / "buf"
    g.mkdir()
    src = _gltf_with_image(g, "inside.png", buffer_uri="../../private/data.bin")
    (g / "inside.png").write_bytes(b"\x89PNG ok")
    with pytest.raises(BadFileError, match="buffer 0 refers to .*holds geometry and cannot be "
                                           "skipped"):
        bake_file(src, layout / "o.glb", params=BakeParameters(), skip_outside_resources=True)


def test_asset_root_widens_the_folder(layout):
    src = _gltf_with_image(layout / "asset", "../private/secret.png")
    with pytest.raises(BadFileError):
        bake_file(src, layout / "o1" / "m.glb", params=BakeParameters())
    fb = bake_file(src, layout / "o2" / "m.glb", params=BakeParameters(), asset_root=layout)
    assert not fb.dropped
    assert SECRET in (layout / "o2" / "m.glb").read_bytes()       # inside the root: embedded
    fb = bake_file(src, layout / "o3" / "m.gltf", params=BakeParameters(), asset_root=layout)
    copied = [Path(f) for f in fb.files if f.endswith(".png")]
    assert copied == [layout / "o3" / "private" / "secret.png"]   # stays in the output folder
    with pytest.raises(BadFileError, match="outside the asset root"):
        bake_file(src, layout / "o4" / "m.glb", params=BakeParameters(),
                  asset_root=layout / "private")


def test_cli_fails_the_file_or_lists_the_drop_in_summary(layout):
    src = _gltf_with_image(layout / "asset", "../private/secret.png")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
    run = [sys.executable, "-m", "meshtool", "bake", str(src), "-o", str(layout / "o"), "-j", "1"]
    r = subprocess.run(run, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 1 and "refused" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run(run + ["--skip-outside-resources", "--format", "glb"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "dropped" in r.stderr and "secret.png" in r.stderr
    summary = json.loads((layout / "o" / "summary.json").read_text())
    (entry,) = summary["files"]
    assert entry["status"] == "baked" and any("secret.png" in d for d in entry["dropped"])
    _no_secret(layout / "o")
