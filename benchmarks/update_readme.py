"""Regenerate the README's results table from measured figures (never typed by hand).

The table is :mod:`ffksm_lite.results` (the book's results page shows the same one); this writes
it between ``<!-- results:begin -->`` and ``<!-- results:end -->`` in README.md, and the chapter
times of the book run's ``summary.json`` between ``<!-- times:begin -->`` and ``<!-- times:end -->``.

    ./dev run python benchmarks/update_readme.py [--run runs/book runs/ci]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ffksm_lite.io import atomic_write_text
from ffksm_lite.machine import repository_root
from ffksm_lite.results import table

BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
TIMES_BEGIN, TIMES_END = "<!-- times:begin -->", "<!-- times:end -->"


def _replace(text: str, begin: str, end: str, body: str) -> str:
    if begin not in text or end not in text:
        raise SystemExit(f"README.md lacks the {begin} ... {end} markers")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{begin}\n{body}\n{end}{tail}"


def times_table(run: Path) -> str:
    """Minutes per chapter of a reproduce run (its summary.json), with the machine."""
    path = run / "summary.json"
    if not path.exists():
        return f"(no {path} yet: run `./dev book`)"
    s = json.loads(path.read_text())
    m = s.get("machine", {})
    cells = " | ".join(f"{n['notebook'][:2]}: {n['seconds'] / 60:.1f}" for n in s["notebooks"])
    return (
        f"Minutes per chapter of the last `{s['profile']}` run ({m.get('cpu', '?')}, {m.get('cores', '?')} cores, no GPU), "
        f"{s['seconds_total'] / 60:.0f} min in all: {cells}."
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--run",
        type=Path,
        nargs="+",
        default=[repository_root() / "runs" / "book"],
        help="run folders; each chapter's metrics come from the first that has them",
    )
    args = ap.parse_args()
    readme = repository_root() / "README.md"
    body = table(args.run)
    text = _replace(readme.read_text(), BEGIN, END, body)
    text = _replace(text, TIMES_BEGIN, TIMES_END, times_table(Path(args.run[0])))
    atomic_write_text(readme, text)
    print(body)


if __name__ == "__main__":
    main()
