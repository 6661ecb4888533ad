#!/usr/bin/env python
"""Accuracy against time of the per-fragment normalization methods.

Same as ``meshtool bench shading``; see :mod:`meshtool.bench.shading` (``--help``).
"""

import sys

from meshtool.bench.shading import main

if __name__ == "__main__":
    sys.exit(main())
