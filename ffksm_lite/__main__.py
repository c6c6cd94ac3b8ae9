"""``python -m ffksm_lite``: see :mod:`ffksm_lite.cli`.

Infrastructure of the book, not the paper: no chapter explains it; the README does.
"""

import sys

from ffksm_lite.cli import main

if __name__ == "__main__":
    sys.exit(main())
