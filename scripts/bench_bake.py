#!/usr/bin/env python
"""Bake benchmark: whole bake vs bare trimesh I/O, --jobs 1 vs 2, peak RSS per face.

Same as ``meshtool bench bake``; see :mod:`meshtool.bench.bake` for the options.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from meshtool.bench.bake import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
