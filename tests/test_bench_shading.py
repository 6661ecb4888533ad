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


def test_tiered_figures(quick):
    """tiered@t: within its proven error, which is within t; at least the skips of adaptive
    (whose eta >= bound) as class none; the batched model from the class shares."""
    out, res = quick
    assert res["tier_methods"] == ["none", "newton", "taylor", "exact"]
    for s in res["sets"]:
        m = s["methods"]
        for t in res["thresholds"]:
            e, a = m[f"tiered@{t:g}"], m[f"adaptive@{t:g}"]
            assert e["threshold"] == t and e["tier_methods"] == res["tier_methods"]
            assert e["diffuse"]["max"] <= e["proven_error_max"] + 1e-6
            assert e["proven_error_max"] <= t
            for key in ("tier_shares_faces", "tier_shares_fragments"):
                assert sum(e[key].values()) == pytest.approx(1.0)
            assert e["skip_rate_fragments"] == e["tier_shares_fragments"]["none"]
            assert e["tier_shares_faces"]["none"] >= a["skip_rate_faces"]
            model = sum(v * m[k]["ns_per_fragment_best"]
                        for k, v in e["tier_shares_fragments"].items())
            assert e["batched_model_ns"] == pytest.approx(model)
            assert e["batched_model_overhead_ns"] == pytest.approx(
                model - m["none"]["ns_per_fragment_best"])
            skip = a["skip_rate_fragments"]
            assert a["batched_model_ns"] == pytest.approx(
                skip * m["none"]["ns_per_fragment_best"]
                + (1 - skip) * m["exact"]["ns_per_fragment_best"])
    # icosphere-2 (bounds up to 0.018): every face skips at 0.02; at 0.005 and 0.001 none
    # does, and one Newton step (1.5 b^2 < 5e-4) fits every face; icosphere-3 (b < 0.0046)
    # skips at 0.005 and needs Newton at 0.001 (1.5 b^2 < 3.2e-5)
    by = {s["name"]: s["methods"] for s in res["sets"]}
    assert by["icosphere-2"]["tiered@0.02"]["tier_shares_faces"]["none"] == 1.0
    assert by["icosphere-2"]["tiered@0.005"]["tier_shares_faces"]["newton"] == 1.0
    assert by["icosphere-2"]["tiered@0.001"]["tier_shares_faces"]["newton"] == 1.0
    assert by["icosphere-3"]["tiered@0.005"]["tier_shares_faces"]["none"] == 1.0
    assert by["icosphere-3"]["tiered@0.001"]["tier_shares_faces"]["newton"] == 1.0
    md = (out / "shading.md").read_text()
    assert "binary adaptive against tiered" in md and "| icosphere-2 | 0.005 |" in md


def test_tier_options(tmp_path, capsys):
    assert bench.main(["--quick", "--spheres", "2", "--out", str(tmp_path), "--tiers", ""]) == 0
    res = json.loads((tmp_path / "shading.json").read_text())
    assert res["tier_methods"] == [] and not any(k.startswith("tiered") for k in
                                                 res["sets"][0]["methods"])
    assert bench.main(["--quick", "--spheres", "2", "--out", str(tmp_path),
                       "--tiers", "none,newton,exact", "--thresholds", "0.005"]) == 0
    res = json.loads((tmp_path / "shading.json").read_text())
    assert res["sets"][0]["methods"]["tiered@0.005"]["tier_methods"] == ["none", "newton", "exact"]
    with pytest.raises(SystemExit) as info:
        bench.main(["--quick", "--out", str(tmp_path), "--tiers", "none,newton"])
    assert info.value.code == 2
    assert "--tiers: the last method must be 'exact'" in capsys.readouterr().err
