"""The survival matrix of docs/integration.md (meshtool.downstream, and scripts/survival.py over
it) on a small subset: one small glTF asset in the features and split rows, through the steps
whose outcome the table states; the face matcher on hand-made cases; tools that are absent as
"n/a (tool missing)" cells; one task per input on the batch engine."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import meshtool
from conftest import survival_module
from meshtool import downstream as sv

DEFAULT_PLY = Path(__file__).resolve().parents[1] / "data" / "default.ply"

REPO = Path(__file__).resolve().parent.parent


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
    zup = sv.FaceFlags(ref.centroids @ sv.Z_UP_TO_Y_UP, ref.flags, 3.0)     # Blender's axes
    assert sv.survival(ref, zup)["fraction"] == 1.0


def _tools():
    missing = [w for w in (sv.missing_tool("gltfpack"), sv.missing_tool("gltf-transform")) if w]
    if missing:
        pytest.skip(f"npm tools missing ({'; '.join(missing)})")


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
        survival_module().main(["-o", "x", "--steps", "gltfpack,zip"])
    assert exc.value.code == 2 and "unknown steps ['zip']" in capsys.readouterr().err


def test_absent_tools_are_cells_not_errors(tmp_path, monkeypatch):
    """No node_modules, no Blender Python: their cells are "n/a (tool missing)" with the reason;
    the steps whose tool is here still run (trimesh)."""
    monkeypatch.setenv("MESHTOOL_NODE_MODULES", str(tmp_path / "none"))
    monkeypatch.setenv("MESHTOOL_BLENDER_PYTHON", str(tmp_path / "no-python"))
    monkeypatch.setenv("PATH", str(tmp_path))           # no gltfpack nor node on the PATH
    m = sv.run_matrix([REPO / "data" / "default.ply"], tmp_path / "w", rows="split",
                      steps="gltfpack,blender glTF,trimesh GLB", log=None)
    got = {c["step"]: c for c in m["cells"]}
    assert got["gltfpack"]["status"] == "tool missing" and "node" in got["gltfpack"]["reason"]
    assert got["blender glTF"]["status"] == "tool missing"
    assert "no-python" in got["blender glTF"]["reason"]
    assert got["trimesh GLB"]["status"] == "ok" and got["trimesh GLB"]["fraction"] == 0.0
    row = sv.summary(m)["split"]
    assert row["gltfpack"]["text"] == "n/a (tool missing)" and row["gltfpack"]["reason"]
    assert sv.table(m).splitlines()[2] == \
        "| split | n/a (tool missing) | n/a (tool missing) | 0% / - |"


def test_inputs_run_as_tasks_of_the_batch_engine(tmp_path, shared_meshes):
    """Two inputs on a pool of 2 workers give the cells of the in-process run, in input order
    (the PLY row is n/a for gltf-transform; the features row keeps every flag through join)."""
    _tools()
    box = shared_meshes / "gltf" / "Box-glTF-Binary" / "Box.glb"
    if not box.is_file():
        pytest.skip("Box.glb not in the shared set")
    inputs = [box, REPO / "data" / "default.ply"]
    kw = dict(rows="ply,features", steps="gt join", log=None)
    one = sv.run_matrix(inputs, tmp_path / "a", jobs=1, **kw)
    two = sv.run_matrix(inputs, tmp_path / "b", jobs=2, json_path=tmp_path / "m.json", **kw)
    strip = [{k: v for k, v in c.items() if k not in ("output", "seconds")}
             for c in one["cells"]]
    assert strip == [{k: v for k, v in c.items() if k not in ("output", "seconds")}
                     for c in two["cells"]]
    got = {(c["input"], c["row"]): c for c in two["cells"]}
    assert [k for k in got] == [("Box.glb", "ply"), ("Box.glb", "features"),
                                ("default.ply", "ply"), ("default.ply", "features")]
    assert got[("default.ply", "ply")]["status"] == "n/a"
    assert got[("default.ply", "features")]["fraction"] == 1.0
    assert got[("default.ply", "features")]["faces"] == 20480
    import json
    assert json.loads((tmp_path / "m.json").read_text())["cells"] == json.loads(
        json.dumps(two["cells"]))


def test_bad_rows_and_steps_are_parameter_errors():
    from meshtool.errors import BadParameterError
    with pytest.raises(BadParameterError, match="unknown rows"):
        sv.check_rows("split,obj")
    with pytest.raises(BadParameterError, match="at least one"):
        sv.check_steps("")


def _report(tmp_path, src, *extra):
    import json

    from meshtool.cli import main
    out = tmp_path / "report"
    rc = main(["report", str(src), "-o", str(out), "--ratios", "", "--refine", "",
               "--no-pictures", "--no-render", "-q", *extra])
    return rc, out


def test_report_downstream_adds_the_table_of_its_files(tmp_path, shared_meshes):
    """`meshtool report --downstream` on Box.glb with a 2 x 2 subset: the table in report.json
    (summed cells, per-file cells without the working folder's paths), and the page's table,
    whose every cell is the JSON value its data-path names; features survives weld and trimesh's
    GLB, split survives weld only (trimesh drops primitive extras)."""
    import json

    from report_page import check_cell, parse, resolve
    _tools()
    src = shared_meshes / "gltf" / "Box-glTF-Binary" / "Box.glb"
    if not src.is_file():
        pytest.skip("Box.glb not in the shared set")
    rc, out = _report(tmp_path, src, "--downstream", "--downstream-steps", "gt weld,trimesh GLB",
                      "--downstream-rows", "split,features", "-j", "1")
    assert rc == 0
    doc = json.loads((out / "report.json").read_text())
    d = doc["downstream"]
    assert (d["rows"], d["steps"]) == (["split", "features"], ["gt weld", "trimesh GLB"])
    texts = {(r, s): d["table"][r][s]["text"] for r in d["rows"] for s in d["steps"]}
    assert texts == {("split", "gt weld"): "100% / 0", ("split", "trimesh GLB"): "0% / -",
                     ("features", "gt weld"): "100% / 0",
                     ("features", "trimesh GLB"): "100% / 0"}, texts
    assert len(d["cells"]) == 4 and not any("output" in c for c in d["cells"])
    assert d["inputs"] == [str(src)] and d["table"]["split"]["gt weld"]["faces"] == 12
    page = (out / "index.html").read_text()
    rows = parse(page).tables["downstream-table"]
    assert [[c["text"] for c in r] for r in rows] == [["100% / 0", "0% / -"],
                                                      ["100% / 0", "100% / 0"]]
    for r in rows:
        for c in r:
            check_cell(c, resolve(doc, c["attrs"]["data-path"]))


def test_report_without_downstream_has_no_section_and_bad_steps_are_usage_errors(tmp_path):
    import json

    import trimesh
    src = tmp_path / "sphere.ply"
    src.write_bytes(trimesh.exchange.ply.export_ply(trimesh.creation.icosphere(subdivisions=2)))
    rc, out = _report(tmp_path, src)
    assert rc == 0 and "downstream" not in json.loads((out / "report.json").read_text())
    assert "downstream-section" not in (out / "index.html").read_text()
    rc, _ = _report(tmp_path / "b", src, "--downstream",
                    "--downstream-steps", "gltfpack,zip")
    assert rc == 2 and not (tmp_path / "b" / "report").exists()


def test_report_default_subset_is_the_packages(tmp_path):
    """The command line's defaults (kept there for a light `meshtool --help`) are the package's,
    and a matrix JSON that is not one is a clear error."""
    from meshtool.cli import report as cli_report
    from meshtool.errors import BadParameterError
    from meshtool.report import write_report
    assert (cli_report.REPORT_ROWS, cli_report.REPORT_STEPS) == (sv.REPORT_ROWS,
                                                                 sv.REPORT_STEPS)
    bad = tmp_path / "m.json"
    bad.write_text('{"rows": ["split"], "steps": ["gt weld"]}')
    with pytest.raises(BadParameterError, match="not a survival matrix"):
        write_report(REPO / "data" / "default.ply", tmp_path / "o", downstream=bad)


def test_summed_cells_and_joined_runs(tmp_path, capsys):
    """The table sums survived faces over the inputs (not fractions), counts a failed input
    as "(1 err)", and scripts/survival.py --from-json joins runs' cells before summing."""
    import json

    def cell(inp, survived, faces, unsafe, status="ok"):
        c = {"input": inp, "row": "features", "step": "gt weld", "status": status}
        return {**c, "faces": faces, "survived": survived, "unsafe": unsafe} \
            if status == "ok" else {**c, "error": "boom"}

    a = {"rows": ["features"], "steps": ["gt weld"], "cells": [cell("a", 10, 10, 0)]}
    b = {"rows": ["features"], "steps": ["gt weld"],
         "cells": [cell("b", 0, 30, None), cell("c", 0, 0, 0, status="err")]}
    s = sv.summary({**a, "cells": a["cells"] + b["cells"]})["features"]["gt weld"]
    assert (s["faces"], s["survived"], s["fraction"], s["unsafe"], s["errors"]) == \
        (40, 10, 0.25, 0, 1)
    assert s["text"] == "25.0% (1 err) / 0"
    for name, m in (("a", a), ("b", b)):
        (tmp_path / f"{name}.json").write_text(json.dumps(m))
    assert survival_module().main(["-o", str(tmp_path / "x"), "--by-step", "--from-json",
                                   str(tmp_path / "a.json"), str(tmp_path / "b.json")]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == "| gt weld | 25.0% (1 err) / 0 |"


def test_ply_fan_triangles_are_the_per_polygon_fans():
    """downstream.faces._fan_triangles: triangles (0, k, k + 1) of every face list and the face
    of each, vectorized, for fixed-length lists and ragged ones (quads, pentagons, triangles,
    a degenerate 2-list), against the polygon-by-polygon definition."""
    from meshtool.downstream.faces import _fan_triangles
    rng = np.random.default_rng(3)
    ragged = np.empty(7, dtype=object)
    for i, n in enumerate([3, 4, 5, 3, 2, 6, 4]):
        ragged[i] = rng.integers(0, 50, size=n).astype(np.int32)
    fixed = rng.integers(0, 50, size=(9, 4)).astype(np.int32)
    for polys in (ragged, fixed, fixed[:, :3]):
        want_t, want_r = [], []
        for i, p in enumerate(polys):
            for k in range(1, len(p) - 1):
                want_t.append((p[0], p[k], p[k + 1]))
                want_r.append(i)
        tris, rows = _fan_triangles(polys)
        got = sorted(zip(rows.tolist(), map(tuple, tris.tolist())))
        assert got == sorted(zip(want_r, want_t)) and tris.dtype == np.int64


def test_face_flags_of_a_baked_ply_are_its_normalize_property(tmp_path):
    import plyfile
    from meshtool.downstream.faces import face_flags
    out = meshtool.bake_files([DEFAULT_PLY], tmp_path / "out", jobs=1)[0].output
    ff = face_flags(out)
    ply = plyfile.PlyData.read(str(out))
    want = (np.asarray(ply["face"]["normalize"]) != 0).astype(np.int8)
    assert np.array_equal(ff.flags, want) and 0 < want.sum() < len(want)
    v = ply["vertex"]
    pos = np.column_stack([v["x"], v["y"], v["z"]]).astype(np.float64)
    tri = np.stack(ply["face"]["vertex_indices"]).astype(np.int64)
    np.testing.assert_array_equal(ff.centroids, pos[tri].mean(axis=1))
