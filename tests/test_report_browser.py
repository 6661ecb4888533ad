"""The report page in a real headless browser (Debian's chromium): no script error, pictures
shown, tables made and sorted, from a copy of the report folder.

Skipped with a reason where no chromium is installed (scripts/setup.sh --test installs it).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest
import trimesh
from report_page import check_cell, parse, resolve

CHROMIUM = next((p for p in (shutil.which("chromium"), "/usr/bin/chromium",
                             shutil.which("chromium-browser")) if p and shutil.which(p)), None)
pytestmark = pytest.mark.skipif(CHROMIUM is None,
                                reason="no chromium installed (apt-get install chromium)")


def _chromium(tmp_path, *args, timeout=90):
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """A report of three spheres, and a copy of its folder elsewhere (the browser reads the
    copy: the page must work from wherever its folder is copied)."""
    from meshtool.report import write_report
    root = tmp_path_factory.mktemp("browser")
    # file order (b, sphere1, sphere3) is not face order (320, 80, 1280): sorting shows
    for name, s in (("sphere1", 1), ("sphere3", 3), ("b", 2)):
        (root / f"{name}.ply").write_bytes(trimesh.exchange.ply.export_ply(
            trimesh.creation.icosphere(subdivisions=s), encoding="binary"))
    from meshtool.bench.shading import measure, sphere_mesh
    bench = measure([("icosphere-2", sphere_mesh(2))], size=(24, 24), repeats=1,
                    thresholds=(0.005,))
    res = write_report([root], root / "out", ratios=(1 / 2,), refine=(1,),
                       thresholds=(0.0025, 0.005, 0.01), bench=bench)
    copy = root / "elsewhere" / "report"
    shutil.copytree(res.html_path.parent, copy)
    return root, copy / "index.html", res.document


def _variant(html, tmp_path, edit):
    """A copy of the report folder whose page is ``edit(page text)``."""
    folder = tmp_path / "variant"
    shutil.copytree(html.parent, folder)
    (folder / "index.html").write_text(edit(html.read_text()))
    return folder / "index.html"


def test_page_runs_without_script_errors(page, tmp_path):
    _, html, _ = page
    out = _chromium(tmp_path, "--enable-logging=stderr", "--v=0", "--dump-dom",
                    html.resolve().as_uri())
    assert out.returncode == 0, out.stderr[-2000:]
    assert 'data-js="ok"' in out.stdout                  # the inline script ran to its end
    console = [ln for ln in out.stderr.splitlines() if "CONSOLE" in ln]
    assert not [ln for ln in console if "Uncaught" in ln or "Error" in ln], console
    n = out.stdout.count("<img")
    assert n >= 4 + 3 * 3                                  # library, bench, per mesh
    assert 'alt="shading error against time"' in out.stdout
    # the library's plots load with the page, each mesh's pictures when the window comes near
    text = html.read_text()
    eager = text.count("<img ") - text.count(" data-src=")
    shown, total = map(int, re.search(r'data-images-shown="(\d+)/(\d+)"', out.stdout).groups())
    assert total == n and eager == 4 and shown >= eager


def test_pictures_load_when_the_window_comes_near(page, tmp_path):
    # opened at the last mesh: its pictures are loaded (data-src moved to src), while those of
    # the first are still waiting, thousands of pixels above
    _, html, doc = page
    _last_mesh_loaded_first_waiting(html, tmp_path, doc)


def test_every_picture_decodes(page, tmp_path):
    _, html, _ = page
    eager = _variant(html, tmp_path, lambda text: text.replace(" data-src=", " src="))
    out = _chromium(tmp_path, "--dump-dom", eager.resolve().as_uri())
    assert out.returncode == 0, out.stderr[-2000:]
    n = out.stdout.count("<img")
    assert n >= 4 + 3 * 3 and f'data-images-shown="{n}/{n}"' in out.stdout


def test_rates_tables_are_made_when_opened(page, tmp_path):
    # the folded tables of every criterion at every threshold: opened, their cells are made
    # by the page's script, each showing the value its data-path points at in report.json
    _, html, doc = page
    opened = _variant(html, tmp_path, lambda text: text.replace("</body>", (
        "<script>document.querySelectorAll('details.rates').forEach(function(d){"
        "d.open = true;});</script></body>")))
    out = _chromium(tmp_path, "--virtual-time-budget=5000", "--dump-dom",
                    opened.resolve().as_uri())
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.count('data-built="ok"') == len(doc["meshes"]) == 3
    tables = parse(out.stdout).tables
    n_cells = 0
    for i, m in enumerate(doc["meshes"]):
        rows = tables[f"rates-{m['id']}"]
        assert len(rows) == len(m["levels"]) * 4 * 3         # levels x criteria x thresholds
        for row in rows:
            assert len(row) == 8
            for cell in row:
                path = cell["attrs"]["data-path"]
                assert path.startswith(f"/meshes/{i}/levels/")
                check_cell(cell, resolve(doc, path))
                n_cells += 1
    assert n_cells == 8 * sum(len(m["levels"]) * 12 for m in doc["meshes"])
    # JavaScript formats the values as the Python writer does: every value both in a table
    # written by Python (the levels tables) and in a rates table made by the script
    python = {c["attrs"]["data-path"]: c for rows in parse(html.read_text()).tables.values()
              for row in rows for c in row}
    both = [(c, python[c["attrs"]["data-path"]]) for i, m in enumerate(doc["meshes"])
            for row in tables[f"rates-{m['id']}"] for c in row
            if c["attrs"]["data-path"] in python]
    assert len(both) >= 3 * 2 * 3 * 4               # meshes x levels x skip, area, false skip..
    for js, py in both:
        assert js["text"] == py["text"], (js, py)
        a, b = dict(js["attrs"]), dict(py["attrs"])
        # the same number (Python writes repr(0.0) = '0.0', JavaScript String(0) = '0')
        va, vb = a.pop("data-value"), b.pop("data-value")
        assert (va == vb if a.get("class") == "t" else float(va) == float(vb)) and a == b


def test_screenshot_shows_the_images(page, tmp_path):
    # the library's first plot is on the screen pixel for pixel (at 1:1, its own palette)
    import matplotlib.image as mimg
    _, html, _ = page
    shot = tmp_path / "shot.png"
    out = _chromium(tmp_path, f"--screenshot={shot}", "--window-size=1200,2000",
                    "--hide-scrollbars", html.resolve().as_uri())
    assert out.returncode == 0 and shot.is_file(), out.stderr[-2000:]
    img = np.round(mimg.imread(shot)[:, :, :3] * 255).astype(np.uint8)
    assert img.shape == (2000, 1200, 3)
    assert np.any(img < 245, axis=2).mean() > 0.03
    src = re.search(r'<img alt="skip rate against face count" src="([^"]+)"', html.read_text())
    fig = np.round(mimg.imread(html.parent / src.group(1))[:, :, :3] * 255).astype(np.uint8)
    h, w, _ = fig.shape
    r = int(np.argmax((fig < 200).any(axis=2).sum(axis=1)))      # the row with most ink
    needle = fig[r].tobytes()
    found = None
    for y in range(r, img.shape[0] - (h - r) + 1):
        x3 = img[y].tobytes().find(needle)
        if x3 >= 0 and x3 % 3 == 0:
            found = (y - r, x3 // 3)
            break
    assert found is not None, "the library plot is not on the screen"
    y0, x0 = found
    shown = img[y0:y0 + h, x0:x0 + w].astype(int)
    assert np.abs(shown - fig).max() <= 2


@pytest.mark.parametrize("column, order", [(1, "desc"), (1, "asc"), (0, "desc")])
def test_library_table_sorts_in_the_browser(page, tmp_path, column, order):
    _, html, _ = page
    out = _chromium(tmp_path, "--dump-dom", html.resolve().as_uri() + f"#sort=library:{column}:{order}")
    assert out.returncode == 0, out.stderr[-2000:]
    table = re.search(r'<table id="library".*?</table>', out.stdout, re.S).group(0)
    rows = re.findall(r"<tr>(.*?)</tr>", table, re.S)
    cells = [re.findall(r'data-value="([^"]*)"', r) for r in rows[1:]]      # after the header
    keys = [float(c[column]) if column else c[column] for c in cells]
    assert len(keys) == 3
    assert keys == sorted(keys, reverse=(order == "desc"))
    if column == 1:
        assert keys == ([80, 320, 1280] if order == "asc" else [1280, 320, 80])


def test_report_json_is_the_document(page):
    _, html, doc = page
    assert json.loads((html.parent / "report.json").read_text()) == doc


def test_the_mesh_a_link_opens_shows_its_pictures_at_once(page, tmp_path):
    """A #mesh link's section shows its pictures from the script itself, not from the
    observer's first rendering frame (which a busy headless browser dumped the page before,
    once in a full test run): with an observer that never reports, the opened mesh's
    pictures are loaded and the first mesh's still wait."""
    _, html, doc = page
    stub = ("<script>window.IntersectionObserver = function(){ this.observe = function(){};"
            " this.unobserve = function(){}; };</script>")
    quiet = _variant(html, tmp_path, lambda text: text.replace("<head>", "<head>" + stub, 1))
    assert stub in quiet.read_text()
    _last_mesh_loaded_first_waiting(quiet, tmp_path, doc)


def _last_mesh_loaded_first_waiting(html, tmp_path, doc) -> None:
    """The page opened at its last mesh: that mesh's pictures are loaded (data-src moved to
    src), those of the first, thousands of pixels above, still wait."""
    last, first = doc["meshes"][-1]["id"], doc["meshes"][0]["id"]
    out = _chromium(tmp_path, "--virtual-time-budget=5000", "--window-size=1200,900",
                    "--dump-dom", html.resolve().as_uri() + f"#{last}")
    assert out.returncode == 0, out.stderr[-2000:]
    sections = {m: re.search(rf'<h2 id="{m}">.*?(?=<h2 |$)', out.stdout, re.S).group(0)
                for m in (first, last)}
    assert "<img " in sections[last] and " data-src=" not in sections[last]
    assert " data-src=" in sections[first]
