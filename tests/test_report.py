"""The report: the paper's claim on a sphere, page and JSON agree, failures listed, one file."""

from __future__ import annotations

import base64
import json
import os
import re
from html.parser import HTMLParser

import numpy as np
import pytest
import trimesh

from meshtool.errors import BadParameterError

THRESHOLD = 0.005
CORRUPT = b"ply\nformat binary_little_endian 1.0\nelement vertex 50\nproperty float x\n" \
          b"property float y\nproperty float z\nelement face 10\n" \
          b"property list uchar int vertex_indices\nend_header\n\x00\x00\x80"


@pytest.fixture(scope="module")
def sphere_report(tmp_path_factory):
    """Icospheres of subdivisions 1..5 (80 .. 20,480 faces) and a corrupt file, one folder,
    reported through the CLI (exit code 1: one input failed)."""
    from meshtool.cli import main
    root = tmp_path_factory.mktemp("spheres")
    src = root / "meshes"
    (src / "deeper").mkdir(parents=True)
    for s in range(1, 6):
        folder = src / "deeper" if s == 3 else src            # folders are searched recursively
        (folder / f"sphere{s}.ply").write_bytes(trimesh.exchange.ply.export_ply(
            trimesh.creation.icosphere(subdivisions=s), encoding="binary"))
    (src / "corrupt.ply").write_bytes(CORRUPT)
    (src / "readme.txt").write_text("not a mesh")
    out = root / "report"
    # the shading benchmark, tiny: its numbers go into the page through --bench
    from meshtool.bench.shading import measure, sphere_mesh
    bench = root / "shading.json"
    bench.write_text(json.dumps(measure([("icosphere-2", sphere_mesh(2))], size=(24, 24),
                                        repeats=1, thresholds=(0.005,))))
    rc = main(["report", str(src), "-o", str(out), "--ratios", "", "--refine", "",
               "--thresholds", "0.0025,0.005,0.01", "--bench", str(bench)])
    doc = json.loads((out / "report.json").read_text())
    page = (out / "index.html").read_text()
    return {"rc": rc, "doc": doc, "page": page, "out": out, "src": src, "bench": bench}


def _by_faces(doc):
    return sorted(doc["meshes"], key=lambda m: m["levels"][0]["faces"])


def _rate(level, criterion, threshold):
    (r,) = [r for r in level["rates"] if r["criterion"] == criterion and r["threshold"] == threshold]
    return r


def test_skip_rate_grows_with_density_and_reaches_one(sphere_report):
    # The paper's claim on a case where it must hold: on a sphere, denser tessellation means
    # smaller angles between corner normals, so more faces may skip (at a fixed threshold).
    meshes = _by_faces(sphere_report["doc"])
    assert [m["levels"][0]["faces"] for m in meshes] == [80 * 4 ** k for k in range(5)]
    angles = [m["levels"][0]["angle_median_deg"] for m in meshes]
    assert all(a > b for a, b in zip(angles, angles[1:]))
    for c in ("eta", "eta-quadratic", "eta-linear", "bound"):
        rates = [_rate(m["levels"][0], c, THRESHOLD)["skip_rate"] for m in meshes]
        assert all(a <= b for a, b in zip(rates, rates[1:])), (c, rates)
        assert rates[-1] == 1.0, (c, rates)
        area = [_rate(m["levels"][0], c, THRESHOLD)["skip_area_rate"] for m in meshes]
        assert all(a <= b + 1e-12 for a, b in zip(area, area[1:])), (c, area)
    # the coarsest sphere (edge angles near 32 deg, eta near 0.1) never skips with eta
    assert _rate(meshes[0]["levels"][0], "eta", THRESHOLD)["skip_rate"] == 0.0
    # the page's headline: sparsest bin (80 faces) against densest (20,480), one sphere each
    h = sphere_report["doc"]["library"]["headline"]
    assert h["sparsest"]["levels"] == h["densest"]["levels"] == 1
    assert h["skip_rate"]["eta"] == {"sparsest": 0.0, "densest": 1.0}
    assert h["skip_rate"]["bound"] == {"sparsest": 0.0, "densest": 1.0}


def test_corrupt_file_still_gives_a_report(sphere_report):
    rep = sphere_report
    assert rep["rc"] == 1
    corrupt = str(rep["src"] / "corrupt.ply")
    (fail,) = rep["doc"]["failures"]
    assert fail["path"] == corrupt and fail["reason"].startswith(corrupt + ": ")
    assert len(rep["doc"]["meshes"]) == 5
    tables = _parse(rep["page"]).tables
    (row,) = tables["failures"]
    assert [c["text"] for c in row] == [corrupt, fail["reason"]]


class _Page(HTMLParser):
    """Tables (by id: rows of cells with attributes and text), images, links, scripts."""

    def __init__(self):
        super().__init__()
        self.tables, self.images, self.refs, self.scripts = {}, [], [], []
        self._table = self._row = self._cell = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("href", "src"):
            if key in a and tag != "img":
                self.refs.append(a[key])
        if tag == "table":
            self._table = self.tables.setdefault(a.get("id", f"t{len(self.tables)}"), [])
        elif tag == "tr" and self._table is not None:
            self._row = []
        elif tag == "td" and self._row is not None:
            self._cell = {"attrs": a, "text": ""}
        elif tag == "img":
            self.images.append(a)
        elif tag == "script":
            self.scripts.append(a)
        elif tag == "link":
            self.refs.append(a.get("href", ""))

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None:
            self._cell["text"] = self._cell["text"].strip()
            self._row.append(self._cell)
            self._cell = None
        elif tag == "tr" and self._row is not None:
            if self._row:
                self._table.append(self._row)
            self._row = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell["text"] += data


def _parse(page) -> _Page:
    p = _Page()
    p.feed(page)
    return p


def _resolve(doc, pointer):
    node = doc
    for part in pointer.lstrip("/").split("/"):
        part = part.replace("~1", "/").replace("~0", "~")
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


def _check_cell(cell, value):
    text = cell["text"]
    if value is None:
        assert text == "\u2013", cell
        return
    if isinstance(value, str):
        assert text == value, cell
        return
    scale = float(cell["attrs"].get("data-scale", 1))
    num = text.replace(",", "").replace("%", "").strip()
    shown = float(num)
    want = value * scale
    if "e" in num:
        assert shown == pytest.approx(want, rel=5e-4), cell
    else:
        decimals = len(num.split(".")[1]) if "." in num else 0
        assert abs(shown - want) <= 0.5 * 10.0 ** -decimals * (1 + 1e-9) + 1e-12, (cell, value)


def test_every_table_value_comes_from_the_json(sphere_report):
    doc, page = sphere_report["doc"], sphere_report["page"]
    parsed = _parse(page)
    n_cells = 0
    for tid, rows in parsed.tables.items():
        for row in rows:
            for cell in row:
                assert "data-path" in cell["attrs"], (tid, cell)
                _check_cell(cell, _resolve(doc, cell["attrs"]["data-path"]))
                n_cells += 1
    assert n_cells > 200
    # the tables say what they must (independent truth, not only consistency)
    lib = parsed.tables["library"]
    assert sorted(r[0]["text"] for r in lib) == [
        "deeper/sphere3.ply", "sphere1.ply", "sphere2.ply", "sphere4.ply", "sphere5.ply"]
    assert sorted(int(r[1]["text"].replace(",", "")) for r in lib) == [80 * 4 ** k for k in range(5)]
    for m in doc["meshes"]:
        (row,) = parsed.tables[f"levels-{m['id']}"]
        assert row[0]["text"] == "original"
        assert row[2]["text"] == f"{m['levels'][0]['faces']:,}"
        rates = parsed.tables[f"rates-{m['id']}"]
        assert len(rates) == 4 * 3                       # criteria x thresholds
    agg = parsed.tables["aggregate"]
    assert sum(int(r[3]["text"]) for r in agg) == 5      # every level pooled exactly once


def test_bench_and_renderer_tables(sphere_report):
    doc, page = sphere_report["doc"], sphere_report["page"]
    parsed = _parse(page)
    bench = json.loads(sphere_report["bench"].read_text())
    assert doc["bench"]["source"] == str(sphere_report["bench"])
    (s,) = bench["sets"]
    # the file's numbers, keys a method lacks (skip rates of non-adaptive methods) as null
    got = doc["bench"]["shading"]["sets"][0]["methods"]
    for name, e in s["methods"].items():
        assert {k: v for k, v in got[name].items() if k in e} == e
        assert all(got[name][k] is None for k in set(got[name]) - set(e))
    assert got["exact"]["skip_rate_fragments"] is None
    rows = parsed.tables["bench-shading"]
    assert len(rows) == len(s["methods"]) == 8      # 6 methods + adaptive@0.005 + tiered@0.005
    assert rows[0][0]["attrs"]["data-path"] == "/bench/shading/sets/0/methods/exact/ns_per_fragment_best"
    assert "shading error against time" in [i["alt"] for i in parsed.images]
    if doc["renderer"]["available"]:
        for m in doc["meshes"]:
            r = parsed.tables[f"render-{m['id']}"]
            assert [row[5]["text"] for row in r] == ["\u2013", "0"]  # exact: none; adaptive: 0


@pytest.mark.parametrize("content, why", [("{", "not JSON"), ('{"benchmark": "bake"}',
                                                               "not the output of")])
def test_bad_bench_file_names_the_file(tmp_path, content, why):
    from meshtool.errors import MeshtoolError
    from meshtool.report import write_report
    p = tmp_path / "b.json"
    p.write_text(content)
    with pytest.raises(MeshtoolError) as e:
        write_report([tmp_path / "none"], tmp_path / "out", pictures=False, bench=p)
    assert str(e.value).startswith(f"{p}: ") and why in str(e.value)


def test_page_is_self_contained(sphere_report):
    parsed = _parse(sphere_report["page"])
    assert parsed.scripts and all("src" not in s for s in parsed.scripts)
    assert all(r.startswith("#") for r in parsed.refs), parsed.refs
    assert "http://" not in sphere_report["page"] and "https://" not in sphere_report["page"]
    assert len(parsed.images) >= 4 + 5 * 3
    for img in parsed.images:
        assert img["src"].startswith("data:image/png;base64,")
        png = base64.b64decode(img["src"].split(",", 1)[1], validate=True)
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        assert img.get("alt")
    # only the two outputs in the folder: no temporary files left behind, readable by others
    out = sphere_report["out"]
    assert sorted(os.listdir(out)) == ["index.html", "report.json"]
    mask = os.umask(0)
    os.umask(mask)
    for name in ("index.html", "report.json"):
        assert os.stat(out / name).st_mode & 0o777 == 0o666 & ~mask


def test_the_pictures_show_the_flags_of_the_original_level(sphere_report):
    """The page's "adaptive (baked flags)" image: the flags of the original level at the
    reference threshold, which are the bake's (the same digest as the level's rate)."""
    doc = sphere_report["doc"]
    t = doc["parameters"]["reference_threshold"]
    for m in doc["meshes"]:
        orig = next(lv for lv in m["levels"] if lv["kind"] == "original")
        rend = m["pictures"]["render"]
        assert rend["flags_sha256"] == _rate(orig, "eta", t)["flags_sha256"]
        assert rend["faces_normalize"] == orig["faces"] - _rate(orig, "eta", t)["skip_count"]


def test_flag_picture_counts(sphere_report):
    meshes = _by_faces(sphere_report["doc"])
    first, last = meshes[0]["pictures"]["flags"], meshes[-1]["pictures"]["flags"]
    assert first["counts"] == {"skip_both": 0, "skip_bound_only": 0, "normalize": 80, "undefined": 0}
    assert last["counts"]["skip_both"] == 20480 and last["threshold"] == THRESHOLD
    for m in meshes:
        c = m["pictures"]["flags"]["counts"]
        lv = m["levels"][0]
        assert sum(c.values()) == lv["faces"]
        assert c["skip_both"] == _rate(lv, "eta", THRESHOLD)["skip_count"]
        assert c["skip_both"] + c["skip_bound_only"] == _rate(lv, "bound", THRESHOLD)["skip_count"]


def test_renderer_pictures_or_note(sphere_report):
    doc, page = sphere_report["doc"], sphere_report["page"]
    alts = [i["alt"] for i in _parse(page).images]
    for m in doc["meshes"]:
        r = m["pictures"]["render"]
        if r["available"]:
            assert r["metrics"]["adaptive"]["bound_violations"] == 0
    if doc["renderer"]["available"]:
        assert alts.count("error heat map") == 5 and alts.count("adaptive (baked flags)") == 5
    else:
        assert "Shading simulator:" in page


def test_lod_levels_and_library_aggregate(tmp_path):
    from meshtool.report import write_report
    s = trimesh.creation.icosphere(subdivisions=2)
    (tmp_path / "s.ply").write_bytes(trimesh.exchange.ply.export_ply(s, encoding="binary"))
    res = write_report([tmp_path / "s.ply"], tmp_path / "out", ratios=(1 / 2, 1 / 4),
                       refine=(1,), thresholds=(0.005,), pictures=False, render=False)
    doc = json.loads(res.json_path.read_text())
    assert doc == json.loads(json.dumps(res.document))
    (m,) = doc["meshes"]
    assert [lv["name"] for lv in m["levels"]] == ["1/4", "1/2", "original", "loop x1"]
    # the pooled aggregate over one mesh is the mesh itself, bin by bin
    pooled = {}
    for b in doc["library"]["aggregate"]:
        pooled.update({lv["name"]: b for lv in m["levels"]
                       if b["faces_lo"] <= lv["faces"] < (b["faces_hi"] or np.inf)})
    for lv in m["levels"]:
        b = pooled[lv["name"]]
        lvs = [x for x in m["levels"] if pooled[x["name"]] is b]
        want = sum(_rate(x, "eta", 0.005)["skip_count"] for x in lvs) / sum(x["faces"] for x in lvs)
        assert b["rates"]["eta"]["0.005"]["skip_rate"] == pytest.approx(want, rel=1e-12)
    assert "Shading simulator: renderer pictures disabled" in res.html_path.read_text()


def test_bad_reference_threshold(tmp_path):
    from meshtool.report import write_report
    with pytest.raises(BadParameterError, match=re.escape(
            "reference_threshold 0.003 is not one of the thresholds 0.001, 0.005")):
        write_report([tmp_path], tmp_path / "out", thresholds=(0.001, 0.005),
                     reference_threshold=0.003)
    assert not (tmp_path / "out").exists()


def test_a_missing_input_gives_a_page_and_an_empty_folder_an_error(tmp_path, capsys):
    from meshtool.batch import NoInputError
    from meshtool.cli import main
    from meshtool.report import write_report
    res = write_report([tmp_path / "nothing-here"], tmp_path / "out", pictures=False)
    assert res.document["meshes"] == [] and len(res.failures) == 1
    assert "nothing-here: no such file or folder" in res.html_path.read_text()
    (tmp_path / "empty").mkdir()
    with pytest.raises(NoInputError, match="no mesh files found in"):
        write_report([tmp_path / "empty"], tmp_path / "out2")
    assert not (tmp_path / "out2").exists()
    assert main(["report", str(tmp_path / "empty"), "-o", str(tmp_path / "out2")]) == 1
    assert f"no mesh files found in {tmp_path / 'empty'}" in capsys.readouterr().err


def test_bench_report_smoke(tmp_path):
    # the benchmark at a tiny size: its figures (not its timings) are right
    from meshtool.bench.report import bumpy_torus, main
    v, f = bumpy_torus(4000)
    assert len(f) == 2 * 2 * 32 * 32 and len(v) == 2 * 32 * 32           # nv = 32, nu = 64
    tm = trimesh.Trimesh(v, f, process=False)
    assert tm.is_watertight and tm.euler_number == 0                     # a closed torus
    assert main(["--faces", "4000", "--levels", "3", "--out", str(tmp_path), "--no-render"]) == 0
    res = json.loads((tmp_path / "bench_report.json").read_text())
    assert res["faces"] == 4096 and res["level_faces"] == [1024, 2048, 4096]
    rep = json.loads((tmp_path / "report.json").read_text())
    (m,) = rep["meshes"]
    for lv in m["levels"]:
        assert res["skip_rate_eta"][lv["name"]] == _rate(lv, "eta", 0.005)["skip_rate"]
    assert {"read + first normals (meshtool.load)", "simplify (fast-simplification)",
            "criteria (of the stored normals)", "normals per level (the normals policy)",
            "page (HTML, base64)"} <= set(res["stages"])


@pytest.mark.parametrize("max_polygons", [10**9, 0])            # polygons / centroid pixels
def test_flag_picture_shows_the_classes(monkeypatch, max_polygons):
    import io

    import matplotlib.image as mimg

    from meshtool.report import pictures
    monkeypatch.setattr(pictures, "MAX_POLYGONS", max_polygons)
    s = trimesh.creation.icosphere(subdivisions=4)
    x = np.asarray(s.vertices)[s.faces].mean(axis=1)[:, 0]
    cls = np.where(x < 0, 0, 2).astype(np.int8)                  # left half skips, right must not
    png, method = pictures.flag_picture(s.vertices, s.faces, cls, size=(200, 200))
    assert method == ("polygons" if max_polygons else "centroids")
    img = mimg.imread(io.BytesIO(png))[:170, :, :3]             # above the legend
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    green = (g > r + 0.15) & (g > b + 0.15)
    red = (r > g + 0.15) & (r > b + 0.15)
    cols = np.arange(img.shape[1])[None, :].repeat(img.shape[0], 0)
    # the view is rotated about the vertical axis, so halves stay left and right (mostly)
    assert green.sum() > 1000 and red.sum() > 1000
    assert np.median(cols[green]) < np.median(cols[red])


def test_a_failing_picture_or_bug_does_not_lose_the_report(tmp_path, monkeypatch):
    from meshtool import lod
    from meshtool.report import pictures, write_report
    for s in (1, 2):
        (tmp_path / f"s{s}.ply").write_bytes(trimesh.exchange.ply.export_ply(
            trimesh.creation.icosphere(subdivisions=s), encoding="binary"))

    def broken_picture(*a, **k):
        raise RuntimeError("no\ndisplay")
    monkeypatch.setattr(pictures, "flag_picture", broken_picture)
    real = lod.level_statistics

    def buggy(level, **k):
        if level.mesh.n_faces == 80:
            raise ZeroDivisionError("boom")
        return real(level, **k)
    monkeypatch.setattr(lod, "level_statistics", buggy)
    # jobs=1: the patched functions are this process's (worker processes import their own)
    res = write_report([tmp_path], tmp_path / "out", ratios=(), refine=(), render=False, jobs=1)
    p1 = str(tmp_path / "s1.ply")
    assert res.failures == ((p1, f"{p1}: unexpected error: ZeroDivisionError: boom"),)
    (m,) = res.document["meshes"]
    assert m["pictures"]["flags"]["error"] == "RuntimeError: no display"
    page = res.html_path.read_text()
    assert "Flag picture failed: RuntimeError: no display." in page
    assert "unexpected error: ZeroDivisionError: boom" in page


def test_unwritable_output_is_an_error_with_the_path(tmp_path, capsys):
    from meshtool.cli import main
    from meshtool.errors import MeshtoolError
    from meshtool.report import write_report
    mesh = tmp_path / "s.ply"
    mesh.write_bytes(trimesh.exchange.ply.export_ply(
        trimesh.creation.icosphere(subdivisions=1), encoding="binary"))
    blocker = tmp_path / "out"
    blocker.write_text("a file where the folder should go")
    fast = dict(ratios=(), refine=(), pictures=False, render=False)
    with pytest.raises(MeshtoolError) as err:
        write_report([mesh], blocker / "sub", **fast)
    assert str(err.value) == f"{blocker / 'sub'}: cannot write: Not a directory"
    assert blocker.read_text() == "a file where the folder should go"
    rc = main(["report", str(mesh), "-o", str(blocker / "sub"), "--ratios", "", "--refine", "",
               "--no-pictures", "--no-render"])
    assert rc == 1
    assert f"Error: {blocker / 'sub'}: cannot write: Not a directory" in capsys.readouterr().err
    assert main(["report", str(mesh), "-o", str(blocker)]) == 2     # click: "is a file"
    rc = main(["lod", str(mesh), "--ratios", "", "--refine", "",
               "--json", str(blocker / "lod.json")])
    assert rc == 1
    assert f"Error: {blocker / 'lod.json'}: cannot write: File exists" in capsys.readouterr().err
