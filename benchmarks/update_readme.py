"""Regenerate the README's results table from measured figures (never typed by hand).

The table is :mod:`ffksm_lite.results` (the book's results page shows the same one); this writes
it between ``<!-- results:begin -->`` and ``<!-- results:end -->`` in README.md.

    ./dev run python benchmarks/update_readme.py [--run runs/book runs/ci]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ffksm_lite.io import atomic_write_text
from ffksm_lite.results import ROOT, table

BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, nargs="+", default=[ROOT / "runs" / "book"],
                    help="run folders; each chapter's metrics come from the first that has them")
    args = ap.parse_args()
    readme = ROOT / "README.md"
    text = readme.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{readme} lacks the {BEGIN} ... {END} markers")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    body = table(args.run)
    atomic_write_text(readme, f"{head}{BEGIN}\n{body}\n{END}{tail}")
    print(body)


if __name__ == "__main__":
    main()
