"""Dependencies point down (../shared/docs/ARCHITECTURE.md): every import of every module, at
the module head and inside functions, checked against a table of rules.

    cli -> {batch, lod, report, render, verify, downstream} -> bake
        -> {normals, criteria, guard, scene}
        -> {io, gltf} -> {asset, mesh} -> kernels -> errors

A row names a package (or module) and either the meshtool packages it may import (an
allow-list) or those it must not (a deny-list). Add a row for another layer's rule.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "meshtool"

_BASE = ("meshtool.errors",)
_KERNELS = _BASE + ("meshtool.kernels",)
_RECORDS = _KERNELS + ("meshtool.asset", "meshtool.mesh", "meshtool.resolve")
_ABOVE_BAKE = ("meshtool.pipeline", "meshtool.batch", "meshtool.cli", "meshtool.lod",
               "meshtool.report", "meshtool.render", "meshtool.verify", "meshtool.bench",
               "meshtool.downstream", "meshtool.executors", "meshtool._dask_plugin",
               "meshtool.info")

#: The commands built on the batch engine, and what only the command line may import.
_COMMANDS = ("meshtool.cli", "meshtool.lod", "meshtool.report", "meshtool.render",
             "meshtool.verify", "meshtool.info", "meshtool.bench", "meshtool.downstream")
_TOP = ("meshtool.cli", "meshtool.bench")

#: (module prefix, "allow" or "deny", meshtool module prefixes, why). A module's own package
#: is always allowed.
RULES = [
    ("meshtool.errors", "allow", (), "the bottom: imports nothing of meshtool"),
    ("meshtool.kernels", "allow", _KERNELS, "kernels: arrays in, arrays out"),
    ("meshtool.resolve", "allow", _BASE, "the resource resolver sits beside the asset record"),
    ("meshtool.asset", "allow", _KERNELS, "the asset record: below every reader and writer"),
    ("meshtool.mesh", "allow", _KERNELS + ("meshtool.asset",),
     "a Mesh is the geometric view of an Asset"),
    ("meshtool.gltf", "allow", _RECORDS, "the one glTF layer: beside io, below the bake"),
    ("meshtool.io", "allow", _RECORDS + ("meshtool.gltf",),
     "io fills and writes Assets; it decides no flags (no bake, guard, scene, batch)"),
    ("meshtool.bake", "deny", _ABOVE_BAKE, "the bake is below the batch and its users"),
    ("meshtool.batch", "deny", _COMMANDS,
     "the batch engine is below every command that runs on it"),
    ("meshtool.executors", "deny", _COMMANDS + ("meshtool.batch",),
     "executors run tasks; they know nothing of what the tasks do"),
    ("meshtool.normals", "deny", _COMMANDS + ("meshtool.batch", "meshtool.pipeline"),
     "the normals policy is below the bake and every command"),
    ("meshtool.lod", "deny", _TOP + ("meshtool.report", "meshtool.render", "meshtool.verify"),
     "lod uses the bake and the batch; report and render use lod, not the other way"),
    ("meshtool.info", "deny", _TOP + ("meshtool.report", "meshtool.render"),
     "info uses the bake and the batch"),
    ("meshtool.report", "deny", _TOP + ("meshtool.verify", "meshtool.downstream"),
     "report never imports bench (nor the command line); it shows the survival matrix the "
     "command line gives it"),
    ("meshtool.downstream", "deny", _TOP + ("meshtool.report", "meshtool.lod"),
     "the survival matrix bakes, runs tools and verifies; the report shows it, not the other "
     "way"),
    ("meshtool.render", "deny", _TOP + ("meshtool.batch", "meshtool.lod", "meshtool.report",
                                        "meshtool.info", "meshtool.executors"),
     "render never imports the batch: it draws one mesh"),
]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(source: str, module: str, is_package: bool) -> list:
    """(line, imported module) for every import in ``source``, anywhere (functions too);
    relative imports resolved against ``module``."""
    pkg = module if is_package else module.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[:len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
                if node.module is None:       # "from . import a, b": the submodules
                    out += [(node.lineno, f"{name}.{a.name}") for a in node.names]
                    continue
            else:
                name = node.module
            out.append((node.lineno, name))
    return out


def _within(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def violations(module: str, imported) -> list:
    """The (line, module, rule) of every import that breaks a row of :data:`RULES`."""
    bad = []
    for prefix, kind, listed, why in RULES:
        if not _within(module, (prefix,)):
            continue
        for line, name in imported:
            if name != "meshtool" and not name.startswith("meshtool."):
                continue
            if _within(name, (prefix,)):
                continue
            allowed = _within(name, listed)
            if (kind == "allow" and not allowed) or (kind == "deny" and allowed):
                bad.append((line, name, f"{prefix}: {why}"))
    return bad


def _modules():
    return sorted(PACKAGE.rglob("*.py"))


@pytest.mark.parametrize("path", _modules(), ids=lambda p: module_name(p))
def test_imports_follow_the_layers(path):
    mod = module_name(path)
    bad = violations(mod, imports_of(path.read_text(encoding="utf-8"), mod,
                                     path.name == "__init__.py"))
    assert not bad, "\n".join(f"{path}:{line}: imports {name} ({why})" for line, name, why in bad)


def test_every_rule_covers_an_existing_module():
    names = {module_name(p) for p in _modules()}
    for prefix, _, _, _ in RULES:
        assert any(_within(n, (prefix,)) for n in names), prefix


@pytest.mark.parametrize("module,source,expect", [
    ("meshtool.io.x", "def f():\n    from ..bake import bake\n", "meshtool.bake"),
    ("meshtool.io.x", "import meshtool.pipeline\n", "meshtool.pipeline"),
    ("meshtool.io.x", "from ..guard import decide_normalize\n", "meshtool.guard"),
    ("meshtool.gltf.x", "from ..io import read_asset\n", "meshtool.io"),
    ("meshtool.asset", "from .mesh import Mesh\n", "meshtool.mesh"),
    ("meshtool.kernels.x", "from ..io.base import RawMesh\n", "meshtool.io.base"),
    ("meshtool.bake.x", "def f():\n    from ..pipeline import bake_files\n", "meshtool.pipeline"),
    ("meshtool.bake.x", "import meshtool.cli.bake\n", "meshtool.cli.bake"),
    ("meshtool.batch.engine", "def f():\n    from ..lod import lod_chain\n", "meshtool.lod"),
    ("meshtool.batch.x", "import meshtool.cli.bake\n", "meshtool.cli.bake"),
    ("meshtool.report.x", "def f():\n    from ..bench.shading import measure\n",
     "meshtool.bench.shading"),
    ("meshtool.report.x", "from ..bench import report\n", "meshtool.bench"),
    ("meshtool.render.core", "def f():\n    from ..batch import run_files\n", "meshtool.batch"),
    ("meshtool.render.x", "import meshtool.batch.engine\n", "meshtool.batch.engine"),
    ("meshtool.executors", "from .batch import bake_files\n", "meshtool.batch"),
    ("meshtool.normals", "def f():\n    from .pipeline import bake\n", "meshtool.pipeline"),
    ("meshtool.lod", "def f():\n    from .report import write_report\n", "meshtool.report"),
])
def test_the_check_finds_a_forbidden_import(module, source, expect):
    """The checker itself: imports that break a rule, at the head and inside functions."""
    got = violations(module, imports_of(source, module, False))
    assert [name for _, name, _ in got] == [expect]


def test_the_check_allows_the_layers_below():
    ok = ("from ..batch import run_files\nfrom ..pipeline import bake\n"
          "from ..normals import NormalsPolicy\nfrom .data import lod_document\n")
    assert violations("meshtool.report.x", imports_of(ok, "meshtool.report.x", False)) == []
    assert violations("meshtool.lod", imports_of("from .batch import run_files\n",
                                                 "meshtool.lod", False)) == []
    ok = "from ..asset import Asset\nfrom ..gltf import read_document\nfrom .base import x\n"
    assert violations("meshtool.io.x", imports_of(ok, "meshtool.io.x", False)) == []
