"""Which downstream tools keep meshtool's flags, per encoding: the survival matrix
(docs/integration.md), used by ``scripts/survival.py`` and ``meshtool report --downstream``.

    from meshtool.downstream import run_matrix, table
    m = run_matrix(["data/default.ply"], "work/", rows="split,features", steps="gltfpack -ke")

- :mod:`.faces`: a file's world-space faces and their flags in any encoding, and the matcher
  (:func:`survival`);
- :mod:`.steps`: the columns (gltfpack, gltf-transform, Blender, trimesh, pymeshlab), with
  "tool missing" where a tool is not installed;
- :mod:`.matrix`: :func:`run_matrix` on the batch engine, :func:`summary`, :func:`table`.

A command-level package (beside report and verify): it bakes, runs tools and verifies; the
report only shows its matrix.
"""

from __future__ import annotations

from .faces import MATCH_TOL, Z_UP_TO_Y_UP, FaceFlags, face_flags, survival
from .matrix import InputCells, bake_row, check_rows, check_steps, input_cells, run_matrix, \
    summary, table
from .steps import GLTF_ROWS, ROWS, STEPS, Step, missing_tool, tool_paths

#: The report's default subset (``meshtool report --downstream``): the steps that decide the
#: recommended encoding, on the two glTF layouts a pipeline picks between
#: (docs/integration.md gives their cost on the shared glTF set).
REPORT_ROWS = ("split", "features")
REPORT_STEPS = ("gltfpack", "gltfpack -ke", "gltfpack -vn 16", "gt weld")
# (meshtool.cli.report repeats the two tuples to keep `meshtool --help` light; a test checks)

__all__ = ["FaceFlags", "face_flags", "survival", "MATCH_TOL", "Z_UP_TO_Y_UP", "InputCells",
           "bake_row", "input_cells", "run_matrix", "summary", "table", "check_rows",
           "check_steps", "Step", "STEPS", "ROWS", "GLTF_ROWS", "missing_tool", "tool_paths",
           "REPORT_ROWS", "REPORT_STEPS"]
