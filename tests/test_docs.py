"""The README is what a new user runs: its commands and its API example must work."""

import re
import shutil
from pathlib import Path

import pytest

from meshtool.cli import COMMANDS

REPO = Path(__file__).resolve().parent.parent
README = (REPO / "README.md").read_text(encoding="utf-8")


def _blocks(lang):
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


def test_readme_opens_with_the_two_commands_and_ci_runs_the_second():
    blocks = re.findall(r"```(\w*)\n(.*?)```", README, flags=re.S)
    (lang1, main_job), (lang2, tests) = blocks[:2]
    assert "scripts/setup.sh" in main_job and "meshtool bake data/default.ply" in main_job
    assert "meshtool report data/default.ply" in main_job
    assert tests.strip() == "bash scripts/test.sh"
    ci = (REPO / ".ci" / "run").read_text()
    assert "bash scripts/test.sh" in ci
    assert "pytest" in (REPO / "scripts" / "test.sh").read_text()


def test_every_command_is_documented_in_the_readme():
    for name in COMMANDS:
        assert f"meshtool {name}" in README, name


def test_readme_api_example_runs(tmp_path, monkeypatch):
    (code,) = _blocks("python")
    shutil.copy(REPO / "data" / "default.ply", tmp_path / "default.ply")
    (tmp_path / "assets").mkdir()
    shutil.copy(REPO / "data" / "default.ply", tmp_path / "assets" / "a.ply")
    (tmp_path / "lights.toml").write_text(
        '[[lights]]\ntype = "directional"\ndirection = [0, 0, -1]\n')
    code = code.replace("data/default.ply", str(tmp_path / "default.ply"))
    monkeypatch.chdir(tmp_path)
    ns = {}
    exec(compile(code, "README.md", "exec"), ns)
    assert (tmp_path / "out" / "default.ply").is_file()
    assert (tmp_path / "out" / "default.usd").read_bytes().startswith(b"PXR-USDC")
    assert ns["result"].normalize.shape == (ns["mesh"].n_faces,)
    assert [r.status for r in ns["results"]] == ["baked"]
    assert (tmp_path / "baked" / "summary.json").is_file()


@pytest.mark.parametrize("name", ["info", "bake", "lod", "report", "render", "verify"])
def test_every_option_is_documented(name):
    """Each long option of each command (render's GL backend, the executors of bake, lod and
    report included) is named in the README or a doc page."""
    import importlib
    command = importlib.import_module(f"meshtool.cli.{name}").command
    docs = README + "".join(p.read_text(encoding="utf-8") for p in (REPO / "docs").glob("*.md"))
    names = [o for p in command.params for o in p.opts if o.startswith("--")
             and o not in getattr(p, "hidden_aliases", ())]
    assert len(names) >= 2
    if name == "render":
        assert "--backend" in names and "--gl-variant" in names
    if name in ("info", "bake", "lod", "report"):    # one vocabulary on every batch command
        for option in ("--executor", "--scheduler", "--jobs", "--quiet", "--normals",
                       "--crease-angle"):
            assert option in names, (name, option)
    if name in ("bake", "lod", "report"):
        assert "--output" in names
    missing = [o for o in names if o not in docs]
    assert not missing, missing
