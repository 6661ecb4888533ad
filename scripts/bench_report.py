#!/usr/bin/env python
"""LOD chain and report of a 1M-face mesh, timed per stage.

Same as ``meshtool bench report``; see :mod:`meshtool.bench.report` (``--help``).
"""

import sys

from meshtool.bench.report import main

if __name__ == "__main__":
    sys.exit(main())
