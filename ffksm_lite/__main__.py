"""``python -m ffksm_lite``: see :mod:`ffksm_lite.cli`."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
