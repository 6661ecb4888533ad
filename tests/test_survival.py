"""scripts/survival.py (the survival matrix of docs/integration.md) on a small subset: one small
glTF asset in the features and split rows, through the steps whose outcome the table states,
and the face matcher on hand-made cases."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import survival_module

REPO = Path(__file__).resolve().parent.parent


def _survival():
    return survival_module()


sv = _survival()


def test_matcher_counts_moved_missing_and_flipped_faces():
    #  reference: 4 faces at x = 0, 1, 2, 3 (y = x / 2, z = 1) with flags 1 0 1 0
    ref = sv.FaceFlags(np.array([[x, x / 2, 1.0] for x in range(4)]),
                       np.array([1, 0, 1, 0], np.int8), extent=3.0)
    same = sv.FaceFlags(ref.centroids + 1e-5, ref.flags.copy(), 3.0)
    assert sv.survival(ref, same)["fraction"] == 1.0
    flipped = sv.FaceFlags(ref.centroids, np.array([1, 1, 1, 0], np.int8), 3.0)
    assert sv.survival(ref, flipped)["survived"] == 3
    missing = sv.FaceFlags(ref.centroids, np.array([-1, 0, 1, -1], np.int8), 3.0)
    assert sv.survival(ref, missing)["survived"] == 2
    moved = sv.FaceFlags(ref.centroids[:2] + [0, 0.5, 0], ref.flags[:2], 3.0)  # simplified
    got = sv.survival(ref, moved)
    assert (got["faces"], got["matched"], got["survived"], got["fraction"]) == (2, 0, 0, 0.0)
    zup = sv.FaceFlags(ref.centroids @ sv._Z_UP_TO_Y_UP, ref.flags, 3.0)     # Blender's axes
    assert sv.survival(ref, zup)["fraction"] == 1.0


def _tools():
    missing = [str(p) for p in (sv.GLTFPACK, sv.JS / "node_modules" / ".bin" / "gltf-transform")
               if not p.exists()]
    if missing or shutil.which("node") is None:
        pytest.skip(f"npm tools missing ({', '.join(missing) or 'node'}): cd tests/js && npm ci")


def test_small_matrix_features_survive_where_split_does_not(tmp_path, shared_meshes):
    """Box.glb x {split, portable, features} x {gltfpack default, gltfpack -ke, gltf-transform
    weld, trimesh GLB, pymeshlab PLY}: features keeps every flag through the first four; split
    keeps them only with -ke (gltfpack's default merges the two groups away) and through weld,
    and trimesh drops its primitive extras; portable keeps them through weld only."""
    _tools()
    src = shared_meshes / "gltf" / "Box-glTF-Binary" / "Box.glb"
    if not src.is_file():
        pytest.skip("Box.glb not in the shared set")
    steps = ("gltfpack", "gltfpack -ke", "gt weld", "trimesh GLB", "pymeshlab PLY")
    m = sv.run_matrix([src], tmp_path, rows=("split", "portable", "features"), steps=steps,
                      log=lambda *_: None)
    got = {(c["row"], c["step"]): c for c in m["cells"]}
    assert all(c["status"] == "ok" for c in got.values()), \
        [c.get("error") for c in got.values()]
    frac = {k: c["fraction"] for k, c in got.items()}
    assert all(frac[("features", s)] == 1.0 for s in steps[:4]), frac
    assert frac[("split", "gltfpack -ke")] == 1.0 and frac[("split", "gt weld")] == 1.0
    assert frac[("split", "gltfpack")] == 0.0 and frac[("split", "trimesh GLB")] == 0.0
    assert frac[("features", "pymeshlab PLY")] == 0.0        # a PLY without a normalize
    # the portable flags after weld: indexed now, read through its triangles
    assert frac[("portable", "gt weld")] == 1.0 and frac[("portable", "gltfpack -ke")] == 0.0
    assert all(c["faces"] == 12 for c in got.values())
    text = sv.table(m)
    # with verify on the path, each cell also gives the unsafe count (- where no flag survives)
    assert "| features | 100% / 0 | 100% / 0 | 100% / 0 | 100% / 0 | 0% / - |" in \
        text.splitlines()[4], text


def test_steps_that_do_not_read_a_format_are_not_applicable(tmp_path):
    m = sv.run_matrix([REPO / "data" / "default.ply"], tmp_path, rows=("ply",),
                      steps=("gltfpack", "gt join"), log=lambda *_: None)
    assert [c["status"] for c in m["cells"]] == ["n/a", "n/a"]
    assert sv.table(m).splitlines()[2] == "| ply | n/a | n/a |"


def test_unknown_step_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        sv.main(["-o", "x", "--steps", "gltfpack,zip"])
    assert exc.value.code == 2 and "unknown steps ['zip']" in capsys.readouterr().err
