"""``python -m stagegym``: the same command line as ``stagegym``."""

import sys

from stagegym.cli import main

if __name__ == "__main__":
    sys.exit(main())
