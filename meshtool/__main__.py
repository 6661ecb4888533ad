import sys

from meshtool.cli import main

sys.exit(main())
