"""The report: the paper's claim on a sphere, page and JSON agree, failures listed, one file."""

from __future__ import annotations

import json
import os
import re
import shutil

import numpy as np
import pytest
import trimesh
from report_page import check_cell, parse, rates_cells, resolve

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


_parse, _resolve, _check_cell = parse, resolve, check_cell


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
        # the folded table of every criterion at every threshold: its cells are made by the
        # page's script from its JSON (test_report_browser checks the cells it makes)
        assert parsed.tables[f"rates-{m['id']}"] == []
        rows = rates_cells(parsed.rates_data[f"rates-{m['id']}"])
        assert len(rows) == 4 * 3                       # criteria x thresholds
        for row in rows:
            for pointer, value, _ in row:
                assert _resolve(doc, pointer) == value, pointer
                n_cells += 1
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


def test_page_links_only_relative_pictures_that_exist(sphere_report, tmp_path):
    page, out = sphere_report["page"], sphere_report["out"]
    parsed = _parse(page)
    links = [r for r in parsed.refs if not r.startswith("#")]
    assert parsed.scripts and all("src" not in s for s in parsed.scripts)
    assert "http://" not in page and "https://" not in page and "file:" not in page
    # no absolute path, nothing outside the folder: the output folder's own path is not in the
    # page (the input paths are, as text: the failures table and each mesh's section)
    assert str(out) not in page
    assert links and all(re.fullmatch(r"img/[a-z0-9_-]+-[0-9a-f]{16}\.png", r) for r in links)
    assert len(parsed.images) >= 4 + 5 * 3
    # each mesh in a section laid out only near the window (content-visibility: auto), its
    # pictures loaded by the page's script (data-src); the library's plots load at once
    assert page.count('<section class="mesh"><h2 id="m') == len(sphere_report["doc"]["meshes"])
    later = [i for i in parsed.images if "data-src" in i]
    assert len(later) >= 5 * 3 and not [i for i in later if "src" in i]
    assert all(i["alt"].startswith(("skip rate against", "false-skip", "bound over", "shading "))
               for i in parsed.images if "src" in i)
    for img in parsed.images:
        src = img.get("src") or img["data-src"]
        assert img.get("alt") and src in links
        png = (out / src).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        size = (int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big"))
        assert (int(img["width"]), int(img["height"])) == size
    # the folder: the page, its JSON and exactly the pictures it links, nothing temporary,
    # readable by others (atomic writes keep the umask's mode)
    assert sorted(os.listdir(out)) == ["img", "index.html", "report.json"]
    assert sorted(f"img/{n}" for n in os.listdir(out / "img")) == sorted(set(links))
    mask = os.umask(0)
    os.umask(mask)
    for rel in ["index.html", "report.json", *set(links)]:
        assert os.stat(out / rel).st_mode & 0o777 == 0o666 & ~mask
    # a copy of the folder elsewhere has every file its page links
    copy = tmp_path / "elsewhere" / "copy"
    shutil.copytree(out, copy)
    assert all((copy / r).is_file() for r in links)
    assert (copy / "index.html").read_text() == page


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


# ------------------------------------------------------------------ the folder and its size
def _spheres(folder, levels):
    folder.mkdir(parents=True, exist_ok=True)
    for s in levels:
        (folder / f"s{s}.ply").write_bytes(trimesh.exchange.ply.export_ply(
            trimesh.creation.icosphere(subdivisions=s), encoding="binary"))
    return folder


@pytest.fixture
def cheap_plots(monkeypatch):
    """The report's plots as tiny pictures that still depend on the document (drawing them is
    what makes a report slow; these tests are about the page and its folder)."""
    import io

    from PIL import Image

    from meshtool.report import plots

    def tiny(*args):
        # a mesh's plots are drawn beside its chain, from {"parameters"} and its record
        key = json.dumps([[a.get("name", ""), len(a["levels"])] for a in args[1:]]
                         or [len(args[0]["meshes"])])
        buf = io.BytesIO()
        Image.frombytes("RGB", (4, 4), key.encode()[:48].ljust(48, b".")).save(buf, "PNG")
        return buf.getvalue()
    for name in ("library_skip_figure", "library_false_skip_figure",
                 "library_conservative_figure", "mesh_skip_figure", "mesh_distribution_figure"):
        monkeypatch.setattr(plots, name, tiny)


def test_page_and_json_stay_small(tmp_path, cheap_plots):
    # The 77-mesh library (563 levels) was a 36 MB page (pictures inline as base64, 98,000
    # cells of folded rates tables) and 5.9 MB of JSON (indented, the histogram edges repeated
    # in every level). Per level the page now takes about 3 kB and the JSON about 4.5 kB; the
    # bounds below give 4.3 MB and 4 MB for that library, and fail for either old layout.
    from meshtool.report import write_report
    src = _spheres(tmp_path / "in", (1, 2, 3))
    for k in (1, 2, 3):
        t = trimesh.creation.torus(1.0, 0.3, major_sections=8 * k, minor_sections=6 * k)
        (src / f"t{k}.ply").write_bytes(trimesh.exchange.ply.export_ply(t, encoding="binary"))
    res = write_report([src], tmp_path / "out", ratios=(1 / 2, 1 / 4), refine=(1,),
                       picture_size=(48, 48))
    n_levels = sum(len(m["levels"]) for m in res.document["meshes"])
    assert len(res.document["meshes"]) == 6 and n_levels == 24
    page = res.html_path.read_text()
    assert len(page.encode()) <= 30_000 + 7_500 * n_levels, len(page)
    assert "base64" not in page and page.count("<td") <= 40 * n_levels + 40 * 6
    assert res.json_path.stat().st_size <= 20_000 + 7_000 * n_levels, res.json_path.stat()
    # every picture is a file of its own, linked from the page (none inline)
    assert len(res.pictures) == len(set(res.pictures)) >= 6 * 4 + 3
    assert all(f'src="{p.relative_to(res.html_path.parent).as_posix()}"' in page
               for p in res.pictures)


def test_report_json_layout(tmp_path, cheap_plots):
    from meshtool import lod
    from meshtool.report import write_report
    from meshtool.report.data import histogram_edges
    res = write_report([_spheres(tmp_path / "in", (1, 2))], tmp_path / "out", ratios=(1 / 2,),
                       refine=(), render=False)
    text = res.json_path.read_text()
    doc = json.loads(text)
    assert doc == res.document and doc["schema"] == "meshtool-report/2"
    # a line per top-level key and per mesh, nothing indented
    lines = text.splitlines()
    assert lines[0] == "{" and lines[-1] == "}" and not any(ln.startswith(" ") for ln in lines)
    assert sum(ln.startswith('{"path":') for ln in lines) == len(doc["meshes"]) == 2
    # the histogram edges once for the library, none in the levels
    assert doc["library"]["histogram_edges"] == {"eta": list(lod.LOG_HIST_EDGES),
                                                 "bound": list(lod.LOG_HIST_EDGES),
                                                 "bound_over_eta": list(lod.RATIO_HIST_EDGES)}
    for m in doc["meshes"]:
        for lv in m["levels"]:
            for key, d in lv["distributions"].items():
                assert "edges" not in d
                assert len(histogram_edges(doc, d, key)) == len(d["counts"]) + 1
        # times to the microsecond; counts and rates exactly as counted
        for t in list(m["seconds"].values()) + [m["summary"]["seconds"]]:
            assert t == round(t, 6)
        orig = next(lv for lv in m["levels"] if lv["kind"] == "original")
        r = _rate(orig, "eta", 0.005)
        assert r["skip_rate"] == r["skip_count"] / orig["faces"]
    assert all(v == round(v, 6) for v in doc["timings"].values())


def test_json_lines_is_the_same_json():
    from meshtool.report.atomic import json_lines
    obj = {"a": [1, {"b": [2.5, None]}, "x\ny"], "c": {"d": []}, "e": [], "f": 1e-300}
    assert json.loads(json_lines(obj)) == obj
    assert json_lines(obj).splitlines() == [
        "{", '"a":[', "1,", '{"b":[2.5,null]},', '"x\\ny"', "],", '"c":{"d":[]},', '"e":[],',
        '"f":1e-300', "}"]
    assert json.loads(json_lines([1, 2])) == [1, 2]
    with pytest.raises(ValueError):
        json_lines({"nan": float("nan")})


def test_histogram_edges_stay_per_level_where_they_differ():
    from meshtool.report.data import histogram_edges, hoist_histogram_edges
    lv = lambda e: {"distributions": {"eta": {"edges": e, "counts": [0] * (len(e) - 1)},
                                      "bound": {"edges": [0, 1], "counts": [3]}}}
    meshes = [{"levels": [lv([0, 1, 2]), lv([0, 1, 2])]}, {"levels": [lv([0, 2, 4])]}]
    hoisted = hoist_histogram_edges(meshes)
    assert hoisted == {"bound": [0, 1]}
    doc = {"library": {"histogram_edges": hoisted}}
    assert [histogram_edges(doc, x["distributions"]["eta"], "eta")
            for m in meshes for x in m["levels"]] == [[0, 1, 2], [0, 1, 2], [0, 2, 4]]
    assert histogram_edges(doc, meshes[1]["levels"][0]["distributions"]["bound"], "bound") == [0, 1]
    assert "edges" not in meshes[1]["levels"][0]["distributions"]["bound"]


def test_rerun_rewrites_no_picture_and_removes_the_unlinked(tmp_path, cheap_plots):
    import subprocess
    import sys

    from meshtool.io.atomic import TEMP_SUFFIX, _host_tag
    from meshtool.report import write_report
    fast = dict(ratios=(), refine=(), picture_size=(48, 48))
    out = tmp_path / "out"
    first = write_report([_spheres(tmp_path / "a", (1, 2))], out, **fast)
    img = out / "img"
    names = sorted(p.name for p in first.pictures)
    assert sorted(os.listdir(img)) == names
    stamp = {n: ((img / n).stat().st_ino, (img / n).stat().st_mtime_ns) for n in names}
    # a file of the user's and a temporary file of a killed run (its process is gone)
    (img / "notes.txt").write_text("mine")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    temp = img / f".x.png.{_host_tag()}~{dead}.abcd{TEMP_SUFFIX}"
    temp.write_bytes(b"partial")
    again = write_report([tmp_path / "a"], out, **fast)
    assert sorted(p.name for p in again.pictures) == names      # the same pictures, same names
    assert all(((img / n).stat().st_ino, (img / n).stat().st_mtime_ns) == stamp[n]
               for n in names)                                    # ... not written again
    assert not temp.exists()
    other = write_report([_spheres(tmp_path / "b", (3,))], out, **fast)
    left = sorted(os.listdir(img))
    assert left == sorted([p.name for p in other.pictures] + ["notes.txt"])
    assert not set(names) & set(left) - {p.name for p in other.pictures}
    page = other.html_path.read_text()
    assert all(f"img/{n}" in page for n in left if n != "notes.txt")


def test_pictures_are_in_place_before_the_page(tmp_path, cheap_plots, monkeypatch):
    from meshtool.report import folder, write_report
    seen = []
    real = folder.write_text_atomic

    def check(path, text):
        links = set(re.findall(r'src="(img/[^"]+)"', text))
        seen.append(all((path.parent / rel).is_file() for rel in links) and bool(links))
        return real(path, text)
    monkeypatch.setattr(folder, "write_text_atomic", check)
    write_report([_spheres(tmp_path / "a", (1,))], tmp_path / "out", ratios=(), refine=())
    assert seen == [True]


def test_unwritable_picture_folder_keeps_the_old_page(tmp_path, cheap_plots):
    from meshtool.errors import MeshtoolError
    from meshtool.report import write_report
    fast = dict(ratios=(), refine=(), render=False)
    out = tmp_path / "out"
    write_report([_spheres(tmp_path / "a", (1,))], out, **fast)
    old = (out / "index.html").read_text()
    for p in (out / "img").iterdir():
        p.unlink()
    (out / "img").rmdir()
    (out / "img").write_text("a file where the pictures' folder should be")
    with pytest.raises(MeshtoolError) as err:
        write_report([_spheres(tmp_path / "b", (2,))], out, **fast)
    assert str(err.value).startswith(f"{out / 'img'}") and "cannot write" in str(err.value)
    assert (out / "index.html").read_text() == old


@pytest.mark.parametrize("kind", ["grey", "rgb-grey", "few", "256", "shaded", "rgba"])
def test_encode_png(kind):
    # grey and at most 256 colours: lossless; more (a shaded picture): 256 by median cut
    import io

    from PIL import Image

    from meshtool.report.pictures import encode_png
    rng = np.random.default_rng(3)
    g = rng.integers(0, 256, (30, 40), dtype=np.uint8)
    ramp = np.linspace(0.2, 1.0, 40)[None, :, None] * np.linspace(0.5, 1.0, 30)[:, None, None]
    few = (rng.integers(0, 5, (30, 40, 3)) * 60).astype(np.uint8)             # 125 colours
    k = np.arange(256)
    full = np.stack([k % 7 * 36, k // 7 % 7 * 36, k // 49 * 40], axis=-1).astype(np.uint8)
    full = np.tile(rng.permutation(full)[None], (8, 2, 1))                 # 256 colours
    img = {"grey": g, "rgb-grey": np.dstack([g, g, g]), "few": few, "256": full,
           "shaded": np.rint(255 * ramp * np.array([0.9, 0.5, 0.2])).astype(np.uint8),
           "rgba": np.dstack([few, rng.choice([0, 128, 255], (30, 40)).astype(np.uint8)])}[kind]
    png = Image.open(io.BytesIO(encode_png(img)))
    back = np.asarray(png.convert("RGB")).astype(int)
    want = np.dstack([img] * 3) if img.ndim == 2 else img[..., :3].astype(int)
    if kind == "rgba":                                   # composited onto white
        a = img[..., 3:].astype(float) / 255
        want = img[..., :3] * a + 255 * (1 - a)
    err = np.abs(back - want)
    if kind in ("grey", "rgb-grey"):
        assert png.mode == "L" and err.max() == 0
    elif kind in ("few", "256"):
        assert len(np.unique(img.reshape(-1, 3), axis=0)) == {"few": 125, "256": 256}[kind]
        assert png.mode == "P" and err.max() == 0
    elif kind == "rgba":
        assert png.mode == "P" and err.max() <= 0.5 + 1e-9    # rounded once
    else:
        assert len(np.unique(img.reshape(-1, 3), axis=0)) > 256
        assert png.mode == "P" and len(png.getcolors()) <= 256
        assert 0 < err.max() <= 8 and err.mean() < 1.5
    with pytest.raises(ValueError, match="uint8"):
        encode_png(img.astype(np.float32))


def test_page_says_what_the_renderer_leaves_out(tmp_path, cheap_plots):
    from textured import textured_glb

    from meshtool.render.core import material_warnings
    from meshtool.render.flags import load_mesh
    from meshtool.report import write_report
    (tmp_path / "in").mkdir()
    glb = textured_glb(tmp_path / "in" / "t.glb", metallic=0.0)
    res = write_report([glb], tmp_path / "out", ratios=(), refine=(), picture_size=(48, 48))
    (m,) = res.document["meshes"]
    (w,) = material_warnings(load_mesh(glb))
    assert m["pictures"]["render"]["warnings"] == [w] and "baseColorTexture" in w
    from html import escape
    assert f'<p class="note">Shading simulator: {escape(w)}.</p>' in res.html_path.read_text()
