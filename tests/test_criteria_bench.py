"""Smoke test of the kernels benchmark: it runs, and its accuracy figures hold (never timings)."""

from __future__ import annotations

import json

import numpy as np
import pytest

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
    assert bk.main(["--sizes", "3000", "--repeats", "2", "--meshlab-faces", "2000",
                    "--json", str(path)]) == 0
    printed = capsys.readouterr().out
    assert "| float32 | ceiling |" in printed and "| float64 | all_five_gather |" in printed
    assert "| meshlab_eq1 |" in printed
    rec = json.loads(path.read_text())
    assert rec["benchmark"] == "kernels" and len(rec["results"]) == 2
    for res in rec["results"]:
        want = {k for k, (_, _, cdt) in bk.KERNELS.items() if cdt is None or res["dtype"] == "float32"}
        assert want <= set(res["kernels"])
        assert res["kernels"]["ceiling"]["pct_of_ceiling"] == 100.0
        assert res["kernels"]["gather_ceiling"]["pct_of_ceiling"] == 100.0
        assert all(k["faces_per_s"] > 0 for k in res["kernels"].values())
    acc = next(iter(rec["accuracy"].values()))
    assert {f"face_{n}_float32_max_ulps_vs_reference" for n in bk.FIVE} <= set(acc)
    for k, v in acc.items():
        if k.endswith("ulps_vs_reference"):
            assert v <= 2, k
        elif k.endswith("rel_error"):
            assert v < 1e-5, k
        elif k.endswith("abs_error"):
            assert v < 1e-7, k
    ml = rec["meshlab"]
    # MeshLab read the very normals we wrote, and its eq. (1) is eta_naive of those numbers
    # (both in double: equal to rounding)
    assert ml["same_normals"] is True and ml["faces"] > 1500
    assert ml["meshlab_vs_eta_naive_max_abs_diff"] < 1e-12
    assert set(ml["speedup_vs_meshlab"]) == {"all_five_gather", "all_five_gather_float64"}


def test_meshlab_expression_is_eq1_as_printed():
    """The expression MeshLab evaluates is the paper's eq. (1) per edge, 1 - sqrt((1 + d) / 2),
    over the three vertex pairs of the face (muparser syntax, evaluated here by Python)."""
    expr = bk.meshlab_eq1()
    n = {"nx0": 0.0, "ny0": 0.0, "nz0": 1.0, "nx1": 0.0, "ny1": np.sin(0.2), "nz1": np.cos(0.2),
         "nx2": 0.0, "ny2": 0.0, "nz2": 1.0}
    got = eval(expr, {"sqrt": np.sqrt}, n)
    assert got == pytest.approx(2 * (1 - np.sqrt((1 + np.cos(0.2)) / 2)), rel=1e-12)
