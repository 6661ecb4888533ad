"""Dependencies point down (../shared/docs/ARCHITECTURE.md): every import of every module, at
the module head and inside functions, checked against a table of rules.

    cli -> {batch, lod, report, render, verify} -> bake -> {normals, criteria, guard, scene}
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
               "meshtool.executors", "meshtool._dask_plugin")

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
])
def test_the_check_finds_a_forbidden_import(module, source, expect):
    """The checker itself: imports that break a rule, at the head and inside functions."""
    got = violations(module, imports_of(source, module, False))
    assert [name for _, name, _ in got] == [expect]


def test_the_check_allows_the_layers_below():
    ok = "from ..asset import Asset\nfrom ..gltf import read_document\nfrom .base import x\n"
    assert violations("meshtool.io.x", imports_of(ok, "meshtool.io.x", False)) == []
