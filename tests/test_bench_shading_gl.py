"""The GLSL versions of the methods (moderngl + EGL) agree with the CPU renderer.

Skipped where moderngl cannot open an EGL context. Accuracy only, never timings.
"""

from __future__ import annotations

import numpy as np
import pytest

from meshtool.bench.shading import sphere_mesh
from meshtool.bench.shading_gl import gl_available, gl_measure
from meshtool.render import render_views
from meshtool.scene import DEFAULT_SCENE, Material, Scene

RENDERER = gl_available()
pytestmark = pytest.mark.skipif(RENDERER is None, reason="no moderngl / EGL context")


@pytest.fixture(scope="module")
def sphere_runs():
    m = sphere_mesh(3)
    half = np.zeros(m.n_faces, bool)
    half[::2] = True
    from meshtool.render.tiers import FaceTiers
    tiers = FaceTiers(tier=(np.arange(m.n_faces) % 3).astype(np.int8),
                      methods=("none", "newton", "exact"))
    r = gl_measure(m, flags=half, size=(48, 48), draws=1, rounds=1, tiers=tiers)
    return m, half, r


def test_gl_exact_matches_cpu_renderer(sphere_runs):
    m, _, r = sphere_runs
    scene = Scene(lights=DEFAULT_SCENE.lights, ambient=0.0, default_material=Material(kd=1.0))
    rr = render_views(m, scene=scene, size=(48, 48), methods=("exact", "none"))
    for meth in ("exact", "none"):
        cpu = rr.intensity[meth]
        gl = r["methods"][meth]["image"]
        both = (cpu > 0) & (gl > 0)
        # same camera and pixel-centre sampling: coverage differs at most on edge pixels
        assert abs(int((cpu > 0).sum()) - int((gl > 0).sum())) <= 0.01 * (cpu > 0).sum()
        diff = np.abs(cpu - gl)[both]
        assert np.median(diff) < 1e-6 and diff.max() < 5e-4      # float32 interpolation


def test_gl_errors_are_the_methods(sphere_runs):
    from meshtool.criteria import face_criteria

    m, half, r = sphere_runs
    e = {k: v["diffuse"]["max"] for k, v in r["methods"].items()}
    assert e["exact"] == 0 and e["rsqrt"] < 1e-5
    assert e["taylor"] <= e["newton"] < e["none"]
    assert 0 < e["none"] <= face_criteria(m.corner_normals).bound.max() + 1e-5
    assert 0 < e["slerp"] < 0.05
    # adaptive: exact on flagged faces, none elsewhere, per pixel
    ad = r["methods"]["adaptive"]["image"]
    ex = r["methods"]["exact"]["image"]
    no = r["methods"]["none"]["image"]
    assert np.all((ad == ex) | (ad == no))
    assert np.count_nonzero(ad != ex) > 0 and np.count_nonzero(ad != no) > 0
    for v in r["methods"].values():
        assert v["ns_per_pixel"]["min"] > 0


def test_gl_draws_of_the_reference_renderer(sphere_runs):
    """The timed draws are the reference renderer's: split = two draws, per-face = one, the
    same image; none's error is the skipping error, the split's that of half the faces."""
    _, _, r = sphere_runs
    d = r["draws"]
    assert [d[v]["draw_calls"] for v in ("none", "exact", "split", "per-face")] == [1, 1, 2, 1]
    assert d["exact"]["diffuse"]["max"] == 0
    assert d["none"]["diffuse"]["max"] == pytest.approx(r["methods"]["none"]["diffuse"]["max"],
                                                        rel=1e-3)
    assert 0 < d["split"]["diffuse"]["max"] <= d["none"]["diffuse"]["max"]
    assert d["split"]["diffuse"] == d["per-face"]["diffuse"]
    # tier classes none / newton / exact on every third face: three draws or one
    assert [d[v]["draw_calls"] for v in ("tiered", "tiered-per-face")] == [3, 1]
    assert d["tiered"]["diffuse"] == d["tiered-per-face"]["diffuse"]
    assert 0 < d["tiered"]["diffuse"]["max"] <= d["none"]["diffuse"]["max"]
    for v in d.values():
        assert v["ns_per_pixel"]["min"] > 0


def test_gl_bench_tiered_draws(tmp_path):
    """bench shading --gl times the tiered draws too (accuracy only)."""
    import json

    from meshtool.bench import shading as bench

    assert bench.main(["--quick", "--spheres", "2", "--gl", "--out", str(tmp_path),
                       "--thresholds", "0.005"]) == 0
    gl = json.loads((tmp_path / "shading_gl.json").read_text())
    d = gl["sets"][0]["draws"]
    # icosphere-2 at 0.005: every face newton (bound ~0.018: none does not fit)
    assert d["tiered"]["draw_calls"] == 1 and d["tiered-per-face"]["draw_calls"] == 1
    assert 0 < d["tiered"]["diffuse"]["max"] <= 0.005
    assert d["tiered"]["diffuse"] == d["tiered-per-face"]["diffuse"]
