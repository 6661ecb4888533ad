"""docs/bake.md: its Python API example and its first command run on the bundled input."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
DOC = (REPO / "docs" / "bake.md").read_text(encoding="utf-8")


def _setup(tmp_path):
    (tmp_path / "data").mkdir()
    shutil.copy(REPO / "data" / "default.ply", tmp_path / "data" / "default.ply")
    (tmp_path / "assets" / "sub").mkdir(parents=True)
    shutil.copy(REPO / "data" / "default.ply", tmp_path / "assets" / "a.ply")
    shutil.copy(REPO / "data" / "default.ply", tmp_path / "assets" / "sub" / "b.ply")
    (tmp_path / "lights.toml").write_text(
        '[[lights]]\ntype = "directional"\ndirection = [0, 0, -1]\n')


def test_api_example_runs_on_the_default_input(tmp_path, monkeypatch, capsys):
    import meshtool
    (code,) = re.findall(r"```python\n(.*?)```", DOC, flags=re.S)
    _setup(tmp_path)
    monkeypatch.chdir(tmp_path)
    ns = {}
    exec(compile(code, "docs/bake.md", "exec"), ns)
    mesh, results = ns["mesh"], ns["results"]
    assert mesh.n_faces == 20480
    # the saved file carries the first bake's flags (the second one had a scene)
    first = meshtool.bake(mesh, criterion="eta", threshold=0.005)
    from plyfile import PlyData
    ply = PlyData.read(str(tmp_path / "out" / "default.ply"))
    np.testing.assert_array_equal(ply["face"]["normalize"], first.normalize.astype(np.float32))
    assert ns["result"].params.scene is not None
    assert [(Path(r.input).name, r.status, r.faces) for r in results] == [
        ("a.ply", "baked", 20480), ("b.ply", "baked", 20480)]
    assert (tmp_path / "baked" / "sub" / "b.ply").is_file()
    summary = json.loads((tmp_path / "baked" / "summary.json").read_text())
    assert [f["skip_rate"] for f in summary["files"]] == [r.skip_rate for r in results]
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{first.stats.skip_rate} {first.stats.skip_rate_area} " \
                     f"{first.stats.faces_normalize}"


def test_first_command_of_the_docs_with_a_progress_bar_on_a_terminal(tmp_path):
    """The docs' first command; stderr on a pseudo-terminal shows the progress bar (off a
    terminal there is none: test_cli_bake), stdout (a pipe) gets the plain summary table."""
    import os
    import pty
    cmd = re.search(r"^meshtool bake data/default\.ply -o out/", DOC, flags=re.M)
    assert cmd is not None
    _setup(tmp_path)
    import threading
    master, slave = pty.openpty()
    chunks = []

    def drain():                     # read the terminal while the child writes (no full buffer)
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:          # EIO: the child closed the terminal
                return
            if not chunk:
                return
            chunks.append(chunk)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        p = subprocess.Popen([sys.executable, "-m", "meshtool", "bake", "data/default.ply",
                              "-o", "out/", "--jobs", "1"], cwd=tmp_path, stdout=subprocess.PIPE,
                             stderr=slave, text=True,
                             env={**os.environ, "TERM": "xterm-256color", "COLUMNS": "120"})
        os.close(slave)
        stdout, _ = p.communicate(timeout=120)
        reader.join(timeout=10)
    finally:
        os.close(master)
    err = b"".join(chunks)
    assert p.returncode == 0, err
    err = err.decode("utf-8", "replace")
    assert "1/1" in err and "faces/s" in err and "error" not in err
    head, row, tail = stdout.splitlines()
    assert head.split() == ["input", "status", "faces", "normalize", "skip", "skip(area)", "s"]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    (f,) = summary["files"]
    assert f["status"] == "baked" and f["faces"] == 20480 and f["error"] is None
    assert row.split()[:4] == ["data/default.ply", "baked", "20480", str(f["faces_normalize"])]
    assert row.split()[4] == f"{100 * f['skip_rate']:.1f}%"
    assert tail.startswith("1 file(s): 1 baked, 0 up to date, 0 failed")
