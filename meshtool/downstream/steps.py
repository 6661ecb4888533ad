"""The downstream steps of the survival matrix: each tool a baked file may pass through on its
way to a renderer, run with the options a pipeline uses (docs/integration.md).

A :class:`Step` takes ``(baked file, output folder)`` and returns the tool's output. Where its
tool is not installed, :func:`missing_tool` says why, and the matrix shows the cell as
"n/a (tool missing)" instead of failing. Tools and where they are looked for:

* gltfpack 1.3 and gltf-transform 4.5: ``$MESHTOOL_NODE_MODULES`` (a ``node_modules`` folder),
  else ``tests/js/node_modules`` of this source tree (``cd tests/js && npm ci``), else the
  ``PATH``; ``node`` on the ``PATH``;
* Blender: ``$MESHTOOL_BLENDER_PYTHON`` (a Python where ``import bpy`` works), else
  ``.venv-blender/bin/python`` of this source tree;
* trimesh and pymeshlab: importable here.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

__all__ = ["Step", "STEPS", "ROWS", "GLTF_ROWS", "missing_tool", "tool_paths"]

#: The encodings (rows): PLY, the three glTF layouts, OpenUSD.
ROWS = ("ply", "split", "portable", "features", "usd")
GLTF_ROWS = frozenset({"split", "portable", "features"})
_TREE = Path(__file__).resolve().parent.parent.parent
#: One tool run longer than this is a failed cell.
TOOL_TIMEOUT_S = 900


@dataclass(frozen=True)
class Step:
    """One column of the matrix.

    Attributes
    ----------
    name : str
        The column's label (``"gltfpack -ke"``).
    tool : str
        ``gltfpack``, ``gltf-transform``, ``blender``, ``trimesh`` or ``pymeshlab``.
    run : callable
        ``run(src: Path, out: Path) -> Path``, the tool's output file.
    rows : frozenset of str
        The encodings the tool reads.
    """

    name: str
    tool: str
    run: Callable
    rows: frozenset


def tool_paths() -> dict:
    """Where each external tool is looked for: ``{"node_modules", "blender_python"}``."""
    nm = os.environ.get("MESHTOOL_NODE_MODULES") or str(_TREE / "tests" / "js" / "node_modules")
    bp = os.environ.get("MESHTOOL_BLENDER_PYTHON") or str(_TREE / ".venv-blender" / "bin" /
                                                          "python")
    return {"node_modules": Path(nm), "blender_python": Path(bp)}


def _node_bin(name: str) -> Path | None:
    p = tool_paths()["node_modules"] / ".bin" / name
    if p.exists():
        return p
    found = shutil.which(name)
    return Path(found) if found else None


def missing_tool(tool: str) -> str | None:
    """Why ``tool`` cannot run here (None: it can)."""
    if tool in ("gltfpack", "gltf-transform"):
        if shutil.which("node") is None:
            return "node is not on the PATH"
        if _node_bin(tool) is None:
            return (f"{tool} not found in {tool_paths()['node_modules']} nor on the PATH "
                    "(cd tests/js && npm ci, or set MESHTOOL_NODE_MODULES)")
        return None
    if tool == "blender":
        bp = tool_paths()["blender_python"]
        return None if bp.exists() else (f"no Blender Python at {bp} (set "
                                          "MESHTOOL_BLENDER_PYTHON to a Python with bpy)")
    if importlib.util.find_spec(tool) is None:
        return f"{tool} is not installed"
    return None


def _run(cmd, **kw):
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True,
                       timeout=TOOL_TIMEOUT_S, **kw)
    if p.returncode < 0:          # pymeshlab 2023.12 segfaults on some PLY files
        raise RuntimeError(f"{Path(str(cmd[0])).name} crashed (signal {-p.returncode})")
    if p.returncode != 0:
        raise RuntimeError(((p.stderr or p.stdout).strip().splitlines() or ["failed"])[-1][:300])
    return p


def _gltfpack(*opts):
    def step(src: Path, out: Path) -> Path:
        dst = out / "gltfpack.glb"
        _run([_node_bin("gltfpack"), "-i", src, "-o", dst, *opts])
        return dst
    return step


def _gltf_transform(op, *opts):
    def step(src: Path, out: Path) -> Path:
        dst = out / f"{op}.glb"
        modules = tool_paths()["node_modules"]
        _run([_node_bin("gltf-transform"), op, src, dst, *opts], cwd=modules.parent)
        if op == "optimize":          # its default compresses with meshopt: decode it first
            _run(["node", modules.parent / "decode.mjs", dst, dst], cwd=modules.parent)
        return dst
    return step


def _blender(name):
    def step(src: Path, out: Path) -> Path:
        if not (out / name).is_file():          # one Blender run writes all three
            p = _run([tool_paths()["blender_python"], Path(__file__).with_name("blender.py"),
                      src, out])
            rep = [json.loads(x) for x in p.stdout.splitlines() if x.startswith('{"file"')]
            if rep and name in rep[0]["errors"]:
                raise RuntimeError(rep[0]["errors"][name])
        if not (out / name).is_file():
            raise RuntimeError(f"Blender wrote no {name}")
        return out / name
    return step


#: The Python libraries' steps, each run in a child Python (a library that crashes on a
#: file loses that cell, not the matrix): ``python -c CODE SRC DST``.
_TRIMESH = """
import sys, trimesh
src, dst = sys.argv[1:3]
scene = trimesh.load(src, force="scene" if dst.endswith(".glb") else None)
if dst.endswith(".ply") and isinstance(scene, trimesh.Scene):
    scene = scene.to_geometry()          # one mesh in world space: what PLY holds
scene.export(dst)
"""
_PYMESHLAB = """
import sys, pymeshlab
ms = pymeshlab.MeshSet()
ms.load_new_mesh(sys.argv[1])
ms.save_current_mesh(sys.argv[2])
"""


def _python(code: str, name: str):
    def step(src: Path, out: Path) -> Path:
        dst = out / name
        _run([sys.executable, "-c", code, src, dst])
        return dst
    return step


_ALL = GLTF_ROWS | {"ply", "usd"}
_MESH_IN = GLTF_ROWS | {"ply"}
#: Every column, in the table's order.
STEPS = {s.name: s for s in (
    Step("gltfpack", "gltfpack", _gltfpack(), GLTF_ROWS),
    Step("gltfpack -ke", "gltfpack", _gltfpack("-ke"), GLTF_ROWS),
    Step("gltfpack -kn", "gltfpack", _gltfpack("-kn"), GLTF_ROWS),
    Step("gltfpack -vn 8", "gltfpack", _gltfpack("-vn", "8"), GLTF_ROWS),
    Step("gltfpack -vn 12", "gltfpack", _gltfpack("-vn", "12"), GLTF_ROWS),
    Step("gltfpack -vn 16", "gltfpack", _gltfpack("-vn", "16"), GLTF_ROWS),
    Step("gltfpack -si 0.5", "gltfpack", _gltfpack("-si", "0.5"), GLTF_ROWS),
    Step("gt optimize", "gltf-transform",
         _gltf_transform("optimize", "--texture-compress", "false"), GLTF_ROWS),
    Step("gt weld", "gltf-transform", _gltf_transform("weld"), GLTF_ROWS),
    Step("gt quantize", "gltf-transform", _gltf_transform("quantize"), GLTF_ROWS),
    Step("gt simplify", "gltf-transform", _gltf_transform("simplify", "--ratio", "0.5"),
         GLTF_ROWS),
    Step("gt dedup", "gltf-transform", _gltf_transform("dedup"), GLTF_ROWS),
    Step("gt join", "gltf-transform", _gltf_transform("join"), GLTF_ROWS),
    Step("blender glTF", "blender", _blender("blender.glb"), _ALL),
    Step("blender PLY", "blender", _blender("blender.ply"), _ALL),
    Step("blender USD", "blender", _blender("blender.usdc"), _ALL),
    Step("trimesh PLY", "trimesh", _python(_TRIMESH, "trimesh.ply"), _MESH_IN),
    Step("trimesh GLB", "trimesh", _python(_TRIMESH, "trimesh.glb"), _MESH_IN),
    Step("pymeshlab PLY", "pymeshlab", _python(_PYMESHLAB, "pymeshlab.ply"), _MESH_IN),
)}
