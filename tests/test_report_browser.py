"""The report page in a real headless browser (Debian's chromium): no script error, images shown.

Skipped with a reason where no chromium is installed (scripts/setup.sh --test installs it).
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
import trimesh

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
    return root, res.html_path


def test_page_runs_without_script_errors(page, tmp_path):
    _, html = page
    out = _chromium(tmp_path, "--enable-logging=stderr", "--v=0", "--dump-dom",
                    html.resolve().as_uri())
    assert out.returncode == 0, out.stderr[-2000:]
    assert 'data-js="ok"' in out.stdout                  # the inline script ran to its end
    console = [ln for ln in out.stderr.splitlines() if "CONSOLE" in ln]
    assert not [ln for ln in console if "Uncaught" in ln or "Error" in ln], console
    n = out.stdout.count("<img")
    assert n >= 4 + 3 * 3                                  # library, bench, per mesh
    assert 'alt="shading error against time"' in out.stdout
    assert f'data-images-shown="{n}/{n}"' in out.stdout      # every image decoded


def test_screenshot_shows_the_images(page, tmp_path):
    import matplotlib.image as mimg
    _, html = page
    shot = tmp_path / "shot.png"
    out = _chromium(tmp_path, f"--screenshot={shot}", "--window-size=1200,2000",
                    "--hide-scrollbars", html.resolve().as_uri())
    assert out.returncode == 0 and shot.is_file(), out.stderr[-2000:]
    img = np.round(mimg.imread(shot)[:, :, :3] * 255).astype(np.uint8)
    assert img.shape == (2000, 1200, 3)
    non_white = np.any(img < 245, axis=2).mean()
    colours = len(np.unique(img.reshape(-1, 3) // 8, axis=0))
    # a page of text and tables alone has about a hundred colours (in 8-level steps); the plots
    # and pictures bring hundreds more
    assert non_white > 0.03, non_white
    assert colours > 200, colours


@pytest.mark.parametrize("column, order", [(1, "desc"), (1, "asc"), (0, "desc")])
def test_library_table_sorts_in_the_browser(page, tmp_path, column, order):
    import re
    root, html = page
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
