"""scripts/gpu_bench.sh, the GPU measurement ready to run: its steps on llvmpipe at a tiny size
(--quick), its summary, and its errors. Skipped where no EGL context can be created."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from meshtool.bench.shading_gl import gl_available

REPO = Path(__file__).resolve().parent.parent
SCRIPT = REPO / "scripts" / "gpu_bench.sh"


def _run(*args, env=None, timeout=60):
    return subprocess.run(["bash", str(SCRIPT), *args], capture_output=True, text=True,
                          timeout=timeout, env=dict(os.environ, **(env or {})))


@pytest.mark.slow
@pytest.mark.skipif(gl_available() is None,
                    reason="no moderngl / EGL context (scripts/setup.sh --test installs Mesa's EGL)")
def test_gpu_bench_quick_on_this_machine(tmp_path):
    out = tmp_path / "gpu"
    proc = _run(str(out), "--quick", env={"MESHTOOL_PYTHON": sys.executable}, timeout=1500)
    assert proc.returncode == 0, (proc.stdout[-3000:], proc.stderr[-3000:])
    res = json.loads((out / "gpu_bench.json").read_text())
    dev = res["device"]
    assert dev == json.loads((out / "device.json").read_text())
    assert f"GL device: {dev['renderer']} | {dev['vendor']} | {dev['version']}" in proc.stdout
    assert res["gl_renderer_of_benchmark"] == dev["renderer"]
    if not dev["gpu"]:
        assert "llvmpipe" in dev["renderer"] and "NOT A GPU" in proc.stderr
        assert res["measures"].startswith("no GPU")
    sets = {s["name"]: s for s in res["sets"]}
    assert list(sets) == ["icosphere-2", "icosphere-3", "default.ply"]
    for s in sets.values():
        ns, err = s["ns_per_pixel"], s["diffuse_max"]
        assert {"exact", "none", "adaptive_split", "adaptive_per_face", "shader_exact",
                "shader_none", "shader_adaptive"} <= set(ns)
        assert all(v > 0 for v in ns.values()) and s["covered_pixels"] > 0
        assert err["exact"] == 0 and err["adaptive_split"] == err["adaptive_per_face"]
        assert err["adaptive_split"] <= err["none"] + 1e-7
    # the summary's figures are the benchmark's, each under its name
    gl = json.loads((out / "bench" / "shading_gl.json").read_text())
    names = {"exact": "exact", "none": "none", "adaptive_split": "split",
             "adaptive_per_face": "per-face"}
    for raw in gl["sets"]:
        s = sets[raw["name"]]
        for key, draw in names.items():
            assert s["ns_per_pixel"][key] == raw["draws"][draw]["ns_per_pixel"]["min"]
            assert s["diffuse_max"][key] == raw["draws"][draw]["diffuse"]["max"]
        for method, rec in raw["methods"].items():
            assert s["ns_per_pixel"][f"shader_{method}"] == rec["ns_per_pixel"]["min"]
        assert s["skip_rate_faces"] == raw["adaptive_skip_rate_faces"]
    # the bundled mesh's flags skip part of its faces: its error lies between exact and none
    assert 0 < sets["default.ply"]["skip_rate_faces"] < 1
    # the GL renderer on the baked split GLB: the renders and their metrics against exact
    r = res["renders"]
    assert sorted(r) == ["adaptive-per-face", "adaptive-split", "exact", "none"]
    assert all(x["gl_renderer"] == dev["renderer"] for x in r.values())
    assert r["exact"]["metrics"]["max_rel_error"] == 0 < r["none"]["metrics"]["max_rel_error"]
    assert r["adaptive-split"]["metrics"] == r["adaptive-per-face"]["metrics"]
    assert r["adaptive-split"]["metrics"]["max_rel_error"] <= r["none"]["metrics"]["max_rel_error"]
    assert r["adaptive-split"]["draw_calls"] == 2 * r["adaptive-per-face"]["draw_calls"]
    assert all((out / "render" / f"{k}.png").is_file() for k in r)


def test_gpu_bench_usage_and_errors(tmp_path):
    help_ = _run("--help")
    assert help_.returncode == 0 and "bash scripts/gpu_bench.sh [OUT] [--quick]" in help_.stdout
    bad = _run("--nope")
    assert bad.returncode == 2 and "unknown option --nope" in bad.stderr
    # a given Python that cannot run meshtool is an error, not a silent install
    proc = _run(str(tmp_path / "o"), env={"MESHTOOL_PYTHON": "/bin/false"})
    assert proc.returncode == 1 and "/bin/false cannot import meshtool and moderngl" in proc.stderr
