"""Regenerate the README's results table from measured figures (never typed by hand).

The table is :mod:`ffksm_lite.book.results` (the book's results page shows the same one); this writes
it between ``<!-- results:begin -->`` and ``<!-- results:end -->`` in README.md, the chapter
times of the book run's ``summary.json`` between ``<!-- times:begin -->`` and ``<!-- times:end -->``,
and the training-recipe ablation (``benchmarks/results/recipe_ablation.json``, written by
``benchmarks/recipe_ablation.py``) between ``<!-- ablation:begin -->`` and ``<!-- ablation:end -->``,
and the shipped models' rows alone between ``<!-- shipped:begin -->`` and ``<!-- shipped:end -->``
(the full table then leaves them out).

    ./dev run python benchmarks/update_readme.py [--run runs/book runs/ci] [--sections results times ablation shipped]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ffksm_lite.book.hardware import describe_speed
from ffksm_lite.book.results import HEADER, shipped_rows, table
from ffksm_lite.book.runtimes import USED_FOLDER, book_minutes
from ffksm_lite.files import atomic_write_text
from ffksm_lite.paths import repository_root

BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
TIMES_BEGIN, TIMES_END = "<!-- times:begin -->", "<!-- times:end -->"
ABLATION_BEGIN, ABLATION_END = "<!-- ablation:begin -->", "<!-- ablation:end -->"
SHIPPED_BEGIN, SHIPPED_END = "<!-- shipped:begin -->", "<!-- shipped:end -->"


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
    speed = describe_speed(s.get("speed"))
    where = f"{m.get('cpu', '?')}{f' ({speed})' if speed else ''}, {m.get('cores', '?')} cores, no GPU"
    jobs = s.get("jobs", 1)
    minutes, what = book_minutes(s)
    if what == USED_FOLDER:  # its chapters' seconds are what was left after reusing an earlier run's work
        return (
            f"Minutes per chapter of the last `{s['profile']}` run ({where}), {minutes:.0f} min in all, on the {what}: {cells}."
        )
    if what == "wall clock" and jobs > 1:  # one invocation ran them all, in lanes
        return (
            f"Minutes per chapter of the last `{s['profile']}` run ({where}), {minutes:.0f} min in all "
            f"on the wall clock in {jobs} lanes of {max(1, m.get('cores', jobs) // jobs)} thread(s) each "
            f"(the chapters' own times add up to {s['seconds_total'] / 60:.0f} min): {cells}."
        )
    return f"Minutes per chapter of the last `{s['profile']}` run ({where}), {s['seconds_total'] / 60:.0f} min in all: {cells}."


def shipped_table() -> str:
    """The shipped models' rows of the results table alone (their metrics.json), for a README whose
    full table waits for a book run."""
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    return "\n".join(lines + ["| " + " | ".join(r.cells()) + " |" for r in shipped_rows()])


def ablation_table(path: Path) -> str:
    """The recipe ablation's variants, worst exact-mask MSE first, with where and when they were measured."""
    if not path.exists():
        return f"(no {path.name} yet: run `benchmarks/recipe_ablation.py`)"
    rows = sorted(json.loads(path.read_text())["results"].values(), key=lambda r: -r["exact_mse"]["mean"])
    lines = [
        "| variant | what it changes | steps | training min | val MSE, exact masks | val MSE, segmented | val voxel IoU (threshold) | restarts | machine, commit |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        code = r.get("code") or {}
        commit = (code.get("commit") or "?")[:7] + (" (dirty)" if code.get("dirty") else "")
        lines.append(
            f"| {r['variant']} | {r['changes']} | {r['steps']} | {r['train_minutes']:.1f} | {r['exact_mse']['mean']:.5f} "
            f"| {r['segmented_mse']['mean']:.5f} | {r['voxel_iou']['mean']:.3f} ({r['threshold']}) | {r['restarts']} "
            f"| {r['machine'].get('cpu', '?')}, {r['date_utc'][:10]}, {commit} |"
        )
    n_2d, n_3d = (rows[0]["val_images"], rows[0]["voxel_iou"]["n"]) if rows else (0, 0)
    return "\n".join(lines) + f"\n\n{n_2d} validation images in 2D; voxel IoU on {n_3d} validation poses."


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--run",
        type=Path,
        nargs="+",
        default=[repository_root() / "runs" / "book"],
        help="run folders; each chapter's metrics come from the first that has them",
    )
    sections = ("results", "times", "ablation", "shipped")
    ap.add_argument("--sections", nargs="+", choices=sections, default=list(sections))
    args = ap.parse_args()
    readme = repository_root() / "README.md"
    text = readme.read_text()
    if "results" in args.sections:
        body = table(args.run, shipped=SHIPPED_BEGIN not in text)  # not twice where they have their own block
        text = _replace(text, BEGIN, END, body)
        print(body)
    if "times" in args.sections:
        text = _replace(text, TIMES_BEGIN, TIMES_END, times_table(Path(args.run[0])))
    if "ablation" in args.sections:
        body = ablation_table(repository_root() / "benchmarks" / "results" / "recipe_ablation.json")
        text = _replace(text, ABLATION_BEGIN, ABLATION_END, body)
        print(body)
    if "shipped" in args.sections:
        text = _replace(text, SHIPPED_BEGIN, SHIPPED_END, shipped_table())
    atomic_write_text(readme, text)


if __name__ == "__main__":
    main()
