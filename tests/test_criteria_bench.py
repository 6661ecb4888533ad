"""Smoke test of the kernels benchmark: it runs, and its accuracy figures hold (never timings)."""

from __future__ import annotations

import json

import numpy as np

from meshtool.bench import kernels as bk


def test_bumpy_sphere_is_a_valid_mesh_with_small_angles():
    v, f = bk.bumpy_sphere(20_000)
    assert abs(len(f) - 20_000) < 500 and f.min() == 0 and f.max() == len(v) - 1
    cn = bk.corner_normals_for(20_000)
    np.testing.assert_allclose(np.linalg.norm(cn, axis=2), 1, atol=1e-12)
    from meshtool.kernels.criteria import face_eta
    eta = face_eta(cn)
    assert np.isfinite(eta).all() and 1e-6 < np.median(eta) < 0.05


def test_main_writes_json_with_accuracy_figures(tmp_path, capsys):
    path = tmp_path / "k.json"
    assert bk.main(["--sizes", "3000", "--repeats", "2", "--json", str(path)]) == 0
    printed = capsys.readouterr().out
    assert "| float32 | ceiling |" in printed and "| float64 | bound |" in printed
    rec = json.loads(path.read_text())
    assert rec["benchmark"] == "kernels" and len(rec["results"]) == 2
    for res in rec["results"]:
        assert set(bk.KERNELS) <= set(res["kernels"])
        assert res["kernels"]["ceiling"]["pct_of_ceiling"] == 100.0
        assert all(k["faces_per_s"] > 0 for k in res["kernels"].values())
    acc = next(iter(rec["accuracy"].values()))
    for k, v in acc.items():
        if k.endswith("ulps_vs_reference"):
            assert v <= 2, k
        elif k.endswith("rel_error"):
            assert v < 1e-5, k
        elif k.endswith("abs_error"):
            assert v < 1e-7, k
