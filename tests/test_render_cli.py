"""``meshtool render``: files written, metrics JSON, baked flags, exit codes and messages."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from meshtool.cli import main
from meshtool.render.images import read_png, write_png
from textured import textured_glb as _textured_glb


def _sphere_ply(path, level=2, flags=None):
    """A welded icosphere PLY with vertex normals (and optionally a normalize face property)."""
    import trimesh
    from plyfile import PlyData, PlyElement

    s = trimesh.creation.icosphere(subdivisions=level)
    v = np.asarray(s.vertices)
    vn = v / np.linalg.norm(v, axis=1, keepdims=True)
    f = np.asarray(s.faces)
    vert = np.empty(len(v), dtype=[(k, "f4") for k in ("x", "y", "z", "nx", "ny", "nz")])
    for i, k in enumerate("xyz"):
        vert[k] = v[:, i]
        vert["n" + k] = vn[:, i]
    fields = [("vertex_indices", "i4", (3,))]
    if flags is not None:
        fields.append(("normalize", "f4"))
    face = np.empty(len(f), dtype=fields)
    face["vertex_indices"] = f
    if flags is not None:
        face["normalize"] = flags.astype(np.float32)
    PlyData([PlyElement.describe(vert, "vertex"), PlyElement.describe(face, "face")]).write(str(path))
    return len(f)


def test_png_writer_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    write_png(tmp_path / "a.png", img)
    np.testing.assert_array_equal(read_png(tmp_path / "a.png"), img)
    import matplotlib.image as mpimg
    back = mpimg.imread(tmp_path / "a.png")          # an independent reader
    np.testing.assert_array_equal(np.rint(back[..., :3] * 255).astype(np.uint8), img)


def test_render_writes_png(tmp_path, capsys):
    p = tmp_path / "s.ply"
    _sphere_ply(p)
    out = tmp_path / "o.png"
    assert main(["render", str(p), "-o", str(out), "--size", "32x24", "--method", "none"]) == 0
    img = read_png(out)
    assert img.shape == (24, 32, 3) and img.max() > 100
    text = capsys.readouterr().out
    assert "wrote" in text and "every one within its face's bound" in text


def test_render_compare_json(tmp_path):
    p = tmp_path / "s.ply"
    _sphere_ply(p)
    out = tmp_path / "cmp.png"
    assert main(["render", str(p), "-o", str(out), "--size", "40x40", "--method", "none",
                 "--compare"]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    rep = json.loads(out.with_suffix(".json").read_text())
    m = rep["metrics"]
    for k in ("max_rel_error", "mean_rel_error", "frac_half_level", "psnr_db"):
        assert k in m
    assert 0 < m["mean_rel_error"] <= m["max_rel_error"] < 0.03
    assert rep["bound_check"]["n_violations"] == 0 and rep["reference"] == "exact"
    assert rep["flags"].startswith("computed")


def test_render_baked_flags(tmp_path):
    import trimesh
    n = len(trimesh.creation.icosphere(subdivisions=2).faces)
    flags = np.zeros(n, bool)
    flags[: n // 2] = True
    p = tmp_path / "baked.ply"
    _sphere_ply(p, flags=flags)
    out = tmp_path / "a.png"
    assert main(["render", str(p), "-o", str(out), "--size", "40x40", "--method", "adaptive",
                 "--compare"]) == 0
    rep = json.loads(out.with_suffix(".json").read_text())
    assert rep["flags"] == "file"
    assert rep["metrics"]["skip_rate"] == 0.5
    assert rep["metrics"]["max_rel_error"] > 0       # half the faces skip


def test_render_flags_file_missing(tmp_path, capsys):
    p = tmp_path / "s.ply"
    _sphere_ply(p)
    assert main(["render", str(p), "-o", str(tmp_path / "x.png"), "--flags", "file"]) == 1
    assert f"{p}: no 'normalize' face property" in capsys.readouterr().err


@pytest.mark.parametrize("size", ["32", "0x5", "axb"])
def test_render_bad_size(tmp_path, size, capsys):
    p = tmp_path / "s.ply"
    _sphere_ply(p, level=1)
    assert main(["render", str(p), "-o", str(tmp_path / "x.png"), "--size", size]) == 2
    assert "size" in capsys.readouterr().err.lower()


def test_render_missing_file(tmp_path, capsys):
    missing = tmp_path / "nope.ply"
    assert main(["render", str(missing), "-o", str(tmp_path / "x.png")]) == 1
    err = capsys.readouterr().err
    assert str(missing) in err


def test_render_bad_scene(tmp_path, capsys):
    p = tmp_path / "s.ply"
    _sphere_ply(p, level=1)
    sc = tmp_path / "scene.yaml"
    sc.write_text("x")
    assert main(["render", str(p), "-o", str(tmp_path / "x.png"), "--scene", str(sc)]) == 1
    assert f"{sc}:" in capsys.readouterr().err


def test_render_with_scene_file(tmp_path):
    p = tmp_path / "s.ply"
    _sphere_ply(p)
    sc = tmp_path / "scene.toml"
    sc.write_text('''
version = "meshtool-scene/1"
ambient = 0.05
[[lights]]
type = "point"
position = [2.0, 2.0, 3.0]
[[cameras]]
position = [0.0, 0.0, 4.0]
target = [0.0, 0.0, 0.0]
[default_material]
kd = 0.6
ks = 0.4
shininess = 16
''')
    out = tmp_path / "a.png"
    assert main(["render", str(p), "-o", str(out), "--scene", str(sc), "--size", "32x32",
                 "--method", "none", "--compare"]) == 0
    rep = json.loads(out.with_suffix(".json").read_text())
    assert rep["terms"] == {"ambient": True, "diffuse": True, "specular": True,
                            "point_lights": 1, "directional_lights": 0}
    assert "specular guard" in rep["flags"]
    assert rep["bound_check"]["n_violations"] == 0


def test_render_reports_pixels_breaking_the_bound(tmp_path, capsys, monkeypatch):
    """If the bound were wrong (here: halved), the command names the pixels and exits 1."""
    import dataclasses

    import meshtool.criteria as crit

    real = crit.face_criteria

    def halved(cn=None, **kw):
        c = real(cn, **kw)
        return dataclasses.replace(c, bound=c.bound * 0.5)

    monkeypatch.setattr(crit, "face_criteria", halved)
    p = tmp_path / "s.ply"
    _sphere_ply(p, level=1)
    assert main(["render", str(p), "-o", str(tmp_path / "x.png"), "--size", "32x32",
                 "--method", "none"]) == 1
    err = capsys.readouterr().err
    assert "bound check FAILED" in err and "pixel (row " in err and "> bound" in err


@pytest.mark.parametrize("layout,ext", [("split", "gltf"), ("portable", "glb")])
def test_render_baked_gltf(tmp_path, shared_meshes, layout, ext):
    """Flags of a baked glTF: per primitive (split) or from _NORMALIZE (portable)."""
    from meshtool.render.flags import load_for_render

    src = shared_meshes / "gltf" / "Suzanne-glTF" / "Suzanne.gltf"
    if not src.is_file():
        pytest.skip("Suzanne glTF not in the shared set")
    fmt = "same" if ext == "gltf" else "glb"
    assert main(["bake", str(src), "-o", str(tmp_path / "baked"), "-q", "--gltf-layout", layout,
                 "--format", fmt]) == 0
    summary = json.loads((tmp_path / "baked" / "summary.json").read_text())
    baked = Path(summary["files"][0]["output"])       # Suzanne.gltf, or Suzanne.gltf.glb
    assert baked.name == ("Suzanne.gltf" if ext == "gltf" else "Suzanne.gltf.glb")
    mesh, flags = load_for_render(baked)
    assert flags is not None and flags.shape == (mesh.n_faces,)
    rec = summary["files"][0]
    assert int(flags.sum()) == rec["faces_normalize"] and 0 < (~flags).sum() < len(flags)
    out = tmp_path / "r.png"
    assert main(["render", str(baked), "-o", str(out), "--size", "48x48", "--compare"]) == 0
    rep = json.loads(out.with_suffix(".json").read_text())
    assert rep["flags"] == "file"
    assert rep["metrics"]["skip_rate"] == pytest.approx(rec["skip_rate"])
    _, none = load_for_render(src)
    assert none is None                               # an unbaked glTF has no flags


def test_backend_gl_without_moderngl_is_a_clear_error(tmp_path, capsys, monkeypatch):
    """No moderngl (or no EGL context, below): exit 1, one line naming what to install, no
    traceback. Runs everywhere: the failure is simulated."""
    import sys

    ply = tmp_path / "s.ply"
    _sphere_ply(ply, level=1, flags=np.ones(80, bool))
    monkeypatch.setitem(sys.modules, "moderngl", None)          # import moderngl fails
    rc = main(["render", str(ply), "-o", str(tmp_path / "o.png"), "--backend", "gl"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "Error: the GL backend needs moderngl: pip install 'moderngl>=5.8'" in err
    assert "Traceback" not in err and not (tmp_path / "o.png").exists()


def test_backend_gl_without_egl_is_a_clear_error(tmp_path, capsys, monkeypatch):
    import meshtool.render.gl as gl
    from meshtool.errors import ResourceError

    class FakeModernGL:
        @staticmethod
        def create_standalone_context(**kw):
            raise Exception("requested device index 0, but found 0 devices")

    import sys
    monkeypatch.setitem(sys.modules, "moderngl", FakeModernGL)
    with pytest.raises(ResourceError, match="cannot create an OpenGL 4.3 EGL context"):
        gl.create_context()
    assert gl.gl_available() is None
    ply = tmp_path / "s.ply"
    _sphere_ply(ply, level=1, flags=np.ones(80, bool))
    rc = main(["render", str(ply), "-o", str(tmp_path / "o.png"), "--backend", "gl"])
    err = capsys.readouterr().err
    assert rc == 1
    assert ("cannot create an OpenGL 4.3 EGL context (Exception: requested device index 0, but "
            "found 0 devices); on Debian/Ubuntu without a GPU install Mesa's EGL: apt-get "
            "install libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1") in err
    assert "Traceback" not in err


# ------------------------------------------------------------------ glTF colour from textures
def _render_compare(path, out, capsys, *extra):
    rc = main(["render", str(path), "-o", str(out), "--compare", "--size", "64x64", *extra])
    cap = capsys.readouterr()
    return rc, cap, json.loads(out.with_suffix(".json").read_text())


def _printed_bound_line(cap):
    (line,) = [ln for ln in (cap.out + cap.err).splitlines() if ln.startswith("bound check")]
    return line


def test_textured_metal_says_what_it_shades_and_checks(tmp_path, capsys):
    # glTF's default factors (metallic 1, roughness 1) with the colour in a texture: shaded
    # with the factors, a metal with no diffuse term, so the bound check has nothing to check,
    # and the line says so with the numbers of OUT.json (it printed '0 lit pixels' while the
    # JSON said n_lit 6089)
    from meshtool.render.metrics import bound_check_line
    glb = _textured_glb(tmp_path / "metal.glb")
    rc, cap, rep = _render_compare(glb, tmp_path / "o.png", capsys)
    assert rc == 0
    warn = [ln for ln in cap.err.splitlines() if ln.startswith("warning:")]
    assert warn == [f"warning: {glb}: {rep['warnings'][0]}"] and len(rep["warnings"]) == 1
    assert ("1 glTF material takes its colour from textures, which the renderer does not "
            "sample: shaded with its factors: 'Painted' (baseColorTexture; base colour 1, 1, 1, "
            "metallic 1, roughness 1)") == rep["warnings"][0]
    bc = rep["bound_check"]
    assert _printed_bound_line(cap) == bound_check_line(bc)
    assert bc["n_lit_pixels"] == rep["metrics"]["n_lit"] > 100
    assert bc["n_checked_pixels"] == 0
    assert f"none of the {rep['metrics']['n_lit']} lit pixels has a diffuse term" in cap.out


def test_textured_dielectric_is_shaded_with_its_factors(tmp_path, capsys):
    from meshtool.render.metrics import bound_check_line
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    textured = _textured_glb(tmp_path / "a" / "t.glb", metallic=0.0, base=[0.5, 0.4, 0.3, 1.0])
    plain = _textured_glb(tmp_path / "b" / "t.glb", metallic=0.0, base=[0.5, 0.4, 0.3, 1.0],
                          texture=False)
    rc, cap, rep = _render_compare(textured, tmp_path / "t.png", capsys)
    assert rc == 0 and "'Painted' (baseColorTexture; base colour 0.5, 0.4, 0.3, metallic 0," \
        in rep["warnings"][0]
    bc = rep["bound_check"]
    assert _printed_bound_line(cap) == bound_check_line(bc)
    assert 0 < bc["n_checked_pixels"] <= bc["n_lit_pixels"] == rep["metrics"]["n_lit"]
    assert (f"bound check: {bc['n_checked_pixels']} of {bc['n_lit_pixels']} lit pixels have a "
            "diffuse term, every one within its face's bound") in cap.out
    # the same factors without the texture: the same image, and no warning
    rc, cap, rep_plain = _render_compare(plain, tmp_path / "p.png", capsys)
    assert rc == 0 and rep_plain["warnings"] == [] and "warning" not in cap.err
    import matplotlib.image as mimg
    np.testing.assert_array_equal(mimg.imread(tmp_path / "t.png"), mimg.imread(tmp_path / "p.png"))
    assert rep_plain["bound_check"] == bc


def test_no_texture_warning_where_a_scene_material_applies(tmp_path):
    from meshtool.render.core import material_warnings
    from meshtool.render.flags import load_mesh
    from meshtool.scene import Material, Scene
    m = load_mesh(_textured_glb(tmp_path / "t.glb"))
    assert len(material_warnings(m)) == 1
    assert material_warnings(m, Scene(materials={"Painted": Material(kd=0.7)})) == ()
    assert material_warnings(m, Scene(gltf_materials="default")) == ()


def test_bound_check_line_doctests():
    import doctest

    from meshtool.render import metrics
    res = doctest.testmod(metrics, optionflags=doctest.ELLIPSIS)
    assert res.attempted == 2 and res.failed == 0


def test_lantern_says_its_texture_is_not_sampled(shared_meshes, tmp_path, capsys):
    from meshtool.render.metrics import bound_check_line
    lantern = shared_meshes / "gltf" / "Lantern-glTF-Quantized" / "Lantern.gltf"
    rc, cap, rep = _render_compare(lantern, tmp_path / "l.png", capsys)
    assert rc == 0
    assert "'LanternPost_Mat' (baseColorTexture and metallicRoughnessTexture" in rep["warnings"][0]
    assert f"warning: {lantern}: {rep['warnings'][0]}" in cap.err
    assert _printed_bound_line(cap) == bound_check_line(rep["bound_check"])
    assert rep["bound_check"]["n_lit_pixels"] == rep["metrics"]["n_lit"] > 0
