"""Shared fixtures: the public mesh set in ../shared (skipped with a reason when absent)."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED_MESHES = Path(os.environ.get("MESHTOOL_SHARED_MESHES", REPO.parent / "shared" / "data" / "meshes"))


@pytest.fixture(scope="session")
def shared_meshes() -> Path:
    """Path of ../shared/data/meshes; skips the test when the folder is absent."""
    if not (SHARED_MESHES / "MANIFEST.md").is_file():
        pytest.skip(f"shared mesh set not found at {SHARED_MESHES}")
    return SHARED_MESHES


def shared_mesh_files():
    """Every mesh file (or glTF entry file) of the shared set, for parametrize (empty if absent)."""
    if not SHARED_MESHES.is_dir():
        return []
    exts = {".ply", ".obj", ".stl", ".off", ".gltf", ".glb"}
    return sorted(p for p in SHARED_MESHES.rglob("*") if p.suffix.lower() in exts)


def ctrl_c_live() -> None:
    """``preexec_fn`` of a child that a test interrupts: SIGINT as a terminal gives it. A
    process started in the background by a non-interactive shell (``cmd &``, as a CI runner
    may start the suite) inherits SIGINT ignored, and Python then never raises
    KeyboardInterrupt: the test would test nothing."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def survival_module():
    """scripts/survival.py as a module (the survival matrix and its face matcher)."""
    import importlib.util
    import sys
    if "survival" not in sys.modules:
        path = Path(__file__).resolve().parent.parent / "scripts" / "survival.py"
        spec = importlib.util.spec_from_file_location("survival", path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules["survival"] = mod        # dataclasses look their module up while defined
        spec.loader.exec_module(mod)
    return sys.modules["survival"]
