"""One vocabulary (issue 14, item 6): the same option names in every batch command, old
spellings as hidden aliases, "up to date" instead of "skipped", warnings in command-line
terms, one line per file, and no raw Python warning on the terminal."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _sphere(path, subdiv=1):
    import trimesh
    trimesh.creation.icosphere(subdiv).export(str(path))
    return path


def _cli(*args):
    from meshtool.cli import main
    return main([str(a) for a in args])


@pytest.mark.parametrize("name", ["info", "bake", "lod", "report"])
def test_batch_commands_share_the_options(name):
    import importlib
    command = importlib.import_module(f"meshtool.cli.{name}").command
    opts = {o for p in command.params for o in p.opts}
    for o in ("--normals", "--crease-angle", "-j", "--jobs", "-q", "--quiet", "--executor",
              "--scheduler", "-v", "--verbose"):
        assert o in opts, (name, o)
    normals = next(p for p in command.params if p.name == "normals")
    assert list(normals.type.choices) == ["auto", "file", "area", "angle", "uniform"]
    if name != "info":
        assert {"-o", "--output"} <= opts


@pytest.mark.parametrize("argv, hidden", [
    (["report", "--help"], ["--out", "--crease-angle-deg"]),
    (["lod", "--help"], ["--json", "--crease-angle-deg"]),
    (["bake", "--help"], ["--out", "--crease-angle-deg"]),
])
def test_old_spellings_are_hidden_in_help(argv, hidden, capsys):
    assert _cli(*argv) == 0
    out = capsys.readouterr().out
    assert "-o, --output" in out and "--crease-angle" in out
    for h in hidden:
        assert h + " " not in out and h + "\n" not in out, (argv, h)


def test_old_spellings_still_work(tmp_path):
    src = _sphere(tmp_path / "s.ply")
    assert _cli("lod", src, "--ratios", "", "--refine", "", "--json", tmp_path / "a.json",
                "--crease-angle-deg", "40", "-j", "1", "-q") == 0
    assert _cli("lod", src, "--ratios", "", "--refine", "", "-o", tmp_path / "b.json",
                "--crease-angle", "40", "-j", "1", "-q") == 0
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    assert a["parameters"] == b["parameters"] and a["parameters"]["crease_angle_deg"] == 40.0
    assert _cli("report", src, "--out", tmp_path / "r", "--ratios", "", "--refine", "",
                "--no-render", "--no-pictures", "-j", "1", "-q") == 0
    assert (tmp_path / "r" / "report.json").is_file()
    assert _cli("bake", src, "--out", tmp_path / "k", "-j", "1", "-q") == 0
    assert (tmp_path / "k" / "s.ply").is_file()


@pytest.mark.parametrize("value, ok", [("auto", True), ("none", True), ("30", True),
                                       ("0", False), ("181", False), ("x", False)])
def test_crease_angle_values(value, ok, tmp_path, capsys):
    src = _sphere(tmp_path / "s.ply")
    rc = _cli("info", src, "--crease-angle", value, "-j", "1")
    assert rc == (0 if ok else 2), capsys.readouterr().err


def test_up_to_date_status_in_the_table_and_the_summary(tmp_path, capsys):
    src = _sphere(tmp_path / "s.ply")
    assert _cli("bake", src, "-o", tmp_path / "o", "-j", "1") == 0
    capsys.readouterr()
    assert _cli("bake", src, "-o", tmp_path / "o", "-j", "1") == 0
    out = capsys.readouterr().out
    assert "up to date" in out and "skipped" not in out
    assert "1 file(s): 0 baked, 1 up to date, 0 failed" in out
    totals = json.loads((tmp_path / "o" / "summary.json").read_text())["totals"]
    assert totals["up_to_date"] == 1 and "skipped" not in totals


def test_lod_and_report_run_files_in_parallel(tmp_path):
    """--jobs 2: the same records as --jobs 1 (timings aside)."""
    (tmp_path / "in").mkdir()
    for k in range(3):
        _sphere(tmp_path / "in" / f"s{k}.ply", subdiv=k + 1)
    docs = []
    for jobs in ("1", "2"):
        out = tmp_path / f"lod{jobs}.json"
        assert _cli("lod", tmp_path / "in", "--ratios", "1/2", "--refine", "", "-o", out,
                    "-j", jobs, "-q") == 0
        d = json.loads(out.read_text())
        for m in d["meshes"]:
            m.pop("seconds")
            for lv in m["levels"]:
                lv.pop("seconds")
        docs.append(d)
    assert docs[0] == docs[1]


def test_warnings_are_one_line_per_file_in_cli_terms_and_quiet_silences_them(tmp_path):
    """A PLY with authored normals and --crease-angle: the API's warning says "pass
    normals='angle'"; the command line says "use --normals angle", once per file, with a count;
    a numpy RuntimeWarning raised in a file's work is one of that file's warnings, never a raw
    warning; -q prints nothing."""
    import numpy as np
    import trimesh
    s = trimesh.creation.icosphere(1)
    v = np.asarray(s.vertices)
    v[0] = [np.nan, 0, 0]                            # a non-finite vertex: another warning
    path = tmp_path / "n.ply"
    trimesh.Trimesh(v, s.faces, vertex_normals=np.asarray(s.vertex_normals),
                    process=False).export(str(path))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-m", "meshtool", "bake", str(path), "-o", str(tmp_path / "o"),
           "--crease-angle", "30", "-j", "1", "--overwrite"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env, cwd=REPO)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"warning: {path}: ") and " warning(s): " in lines[0]
    assert "normals='angle'" not in r.stderr and "Warning:" not in r.stderr
    r = subprocess.run(cmd + ["-v"], capture_output=True, text=True, timeout=300, env=env,
                       cwd=REPO)
    assert "use --normals angle" in r.stderr and "normals='angle'" not in r.stderr
    assert all(ln.startswith("warning: ") for ln in r.stderr.splitlines() if ln.strip())
    r = subprocess.run(cmd + ["-q"], capture_output=True, text=True, timeout=300, env=env,
                       cwd=REPO)
    assert r.returncode == 0 and r.stderr == "" and r.stdout == ""


def test_a_warning_repeated_per_primitive_is_merged():
    from meshtool.batch import merge_warnings
    assert merge_warnings(["a", "b", "a", "a"]) == ("a (3 times)", "b")
    from meshtool.cli._options import cli_terms
    assert cli_terms("ignored (pass normals='angle' to compute them)") == \
        "ignored (use --normals angle to compute them)"
