"""Smoke test of the shading benchmark: its accuracy figures (never its timings)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from meshtool.bench import shading as bench


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    assert bench.main(["--quick", "--out", str(out), "--thresholds", "0.001,0.005,0.02"]) == 0
    return out, json.loads((out / "shading.json").read_text())


def _independent_shortfall(level, light):
    """max 1 - |N'| over the fragments whose exact diffuse term is visible (float64)."""
    from meshtool.render.core import rasterize_mesh

    m = bench.sphere_mesh(level)
    fid, bary, _, _, _ = rasterize_mesh(m, size=(64, 64), dtype=np.float32)
    cov = fid >= 0
    n = np.einsum("pk,pkx->px", bary[cov].astype(np.float64),
                  m.corner_normals.astype(np.float32).astype(np.float64)[fid[cov]])
    length = np.linalg.norm(n, axis=1)
    vis = (n @ light) / length >= 0.5 / 255
    return float((1 - length[vis]).max()), int(cov.sum())


def test_outputs_written(quick):
    out, res = quick
    assert (out / "shading.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "shading.md").read_text()
    assert "| exact |" in md and "adaptive@0.005" in md
    assert [s["name"] for s in res["sets"]] == ["icosphere-2", "icosphere-3", "all"]


def test_accuracy_figures(quick):
    _, res = quick
    light = np.asarray(res["light"])
    for s in res["sets"]:
        m = s["methods"]
        for label, e in m.items():
            t = e["ns_per_fragment"]
            assert np.isfinite(t["median"]) and t["median"] > 0 and t["min"] <= t["median"]
        assert m["exact"]["diffuse"]["max"] == 0 and m["exact"]["specular"]["128"]["max"] == 0
        assert m["rsqrt"]["diffuse"]["max"] < 1e-5
        d = {k: m[k]["diffuse"]["max"] for k in ("taylor", "newton", "none")}
        assert d["taylor"] < d["newton"] < d["none"]
        assert m["none"]["diffuse"]["max"] <= s["length_shortfall"]["max"] + 1e-6
        # specular error of skipping: 1 - (1 - e)^n, growing with n
        for key in ("8", "32", "128"):
            e_n = m["none"]["specular"][key]["max"]
            assert e_n <= 1 - (1 - s["length_shortfall"]["max"]) ** int(key) + 1e-5
        sp = [m["none"]["specular"][k]["max"] for k in ("8", "32", "128")]
        assert d["none"] < sp[0] < sp[1] < sp[2]
        skips = []
        for t in res["thresholds"]:
            a = m[f"adaptive@{t:g}"]
            assert a["diffuse"]["max"] <= t + 1e-6       # eta >= bound >= measured error
            skips.append(a["skip_rate_fragments"])
        assert skips == sorted(skips)
        if s["name"] != "all":
            level = int(s["name"].split("-")[1])
            expect, n_frag = _independent_shortfall(level, light)
            assert s["n_fragments"] == n_frag
            assert m["none"]["diffuse"]["max"] == pytest.approx(expect, rel=1e-4, abs=1e-6)
    # icosphere-3 at 0.02 skips every face (its eta is ~0.007), icosphere-2 (~0.028) none
    by = {s["name"]: s for s in res["sets"]}
    assert by["icosphere-3"]["methods"]["adaptive@0.02"]["skip_rate_faces"] == 1.0
    assert by["icosphere-2"]["methods"]["adaptive@0.02"]["skip_rate_faces"] == 0.0


def test_pareto_front():
    pts = [(1.0, 0.5), (2.0, 0.1), (1.5, 0.6), (3.0, 0.1), (4.0, 0.0)]
    assert bench.pareto(pts) == [0, 1, 4]


def test_cli_dispatch(tmp_path, capsys):
    from meshtool.cli import main

    assert main(["bench", "shading", "--quick", "--spheres", "2", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "shading.json").is_file()
    assert main(["bench", "nosuch"]) == 2
    assert "unknown benchmark 'nosuch'" in capsys.readouterr().err
    assert main(["bench"]) == 0
    assert "shading" in capsys.readouterr().out
