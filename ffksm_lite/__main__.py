"""``python -m ffksm_lite``: see :mod:`ffksm_lite.cli`.

No chapter explains it; the book's pages on decisions and measurements describe it.
"""

import sys

from ffksm_lite.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
