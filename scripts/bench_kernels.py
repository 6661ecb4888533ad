#!/usr/bin/env python
"""Throughput of the criteria kernels against a read-only ceiling (1M and 5M faces).

Same as ``meshtool bench kernels``; see :mod:`meshtool.bench.kernels` (``--help``).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))   # run from a checkout

from meshtool.bench.kernels import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
