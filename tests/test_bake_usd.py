"""``meshtool bake --format usd|usda|usdc`` and ``bake_files(format="usd")``: the batch writes
the OpenUSD stage of the bake (meshtool.usd_export), names it by the output naming rule, and
resumes it like any other output."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from usd_checks import require_usd

REPO = Path(__file__).resolve().parent.parent
DEFAULT = REPO / "data" / "default.ply"


@pytest.fixture(scope="module")
def pxr():
    return require_usd()


def _usd_flags(path, pxr):
    """(normalize primvar per face, skip subset indices) of the one mesh, with usd-core."""
    Usd, UsdGeom = pxr[0], pxr[1]
    stage = Usd.Stage.Open(str(path))
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 1
    pv = UsdGeom.PrimvarsAPI(meshes[0]).GetPrimvar("meshtool:normalize")
    assert pv.GetInterpolation() == "uniform"
    flags = np.asarray(pv.Get(), dtype=int)
    subsets = {s.GetPrim().GetName(): np.asarray(s.GetIndicesAttr().Get(), dtype=int)
               for s in UsdGeom.Subset.GetGeomSubsets(UsdGeom.Imageable(meshes[0]))
               if s.GetFamilyNameAttr().Get() == "meshtool:normalize"}
    return flags, subsets


@pytest.mark.parametrize("fmt", ["usd", "usda", "usdc"])
def test_bake_files_writes_the_bakes_flags_as_usd(tmp_path, pxr, fmt):
    import meshtool
    (r,) = meshtool.bake_files([DEFAULT], tmp_path / "out", format=fmt, jobs=1)
    assert r.status == "baked", r.error
    out = tmp_path / "out" / f"default.ply.{fmt}"
    assert Path(r.output) == out and out.is_file()
    flags, subsets = _usd_flags(out, pxr)
    want = meshtool.bake(meshtool.load(DEFAULT)).normalize.astype(int)
    np.testing.assert_array_equal(flags, want)            # the same flags as every command
    np.testing.assert_array_equal(subsets["skip"], np.flatnonzero(want == 0))
    np.testing.assert_array_equal(subsets["normalize"], np.flatnonzero(want))
    assert r.faces_normalize == int(want.sum())


def test_usd_output_resumes_and_rebakes_a_damaged_one(tmp_path, pxr):
    import meshtool
    out = tmp_path / "out"
    (a,) = meshtool.bake_files([DEFAULT], out, format="usda", jobs=1)
    (b,) = meshtool.bake_files([DEFAULT], out, format="usda", jobs=1)
    assert (a.status, b.status) == ("baked", "up to date")
    dst = out / "default.ply.usda"
    dst.write_bytes(dst.read_bytes()[:-200])               # truncated
    (c,) = meshtool.bake_files([DEFAULT], out, format="usda", jobs=1)
    assert c.status == "baked"
    summary = json.loads((out / "summary.json").read_text())
    assert "truncated" in summary["files"][0]["reason"] or "damaged" in \
        summary["files"][0]["reason"]


def test_cli_format_usda(tmp_path, pxr):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    p = subprocess.run([sys.executable, "-m", "meshtool", "bake", str(DEFAULT), "-o",
                        str(tmp_path / "o"), "--format", "usda", "-q"], env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    text = (tmp_path / "o" / "default.ply.usda").read_text()
    assert text.startswith("#usda") and "meshtool:normalize" in text


def test_save_refuses_a_usd_format_that_contradicts_the_extension(tmp_path):
    import meshtool
    from meshtool.errors import BadParameterError
    result = meshtool.bake(meshtool.load(DEFAULT))
    with pytest.raises(BadParameterError, match="contradicts"):
        meshtool.save(result, tmp_path / "x.ply", format="usda")
