"""Where a book run's time goes: minutes per chapter and the slowest cells of each.

Reads a run folder's executed notebooks (papermill records each cell's duration in its metadata)
and ``summary.json``; prints a table and writes ``benchmarks/results/book_time_<profile>.json``
with the machine the run was made on. Nothing is re-run: it measures the run you point it at.
``minutes`` is the book's time: the last invocation's wall-clock time when it ran every chapter
(in lanes, less than the chapters' sum), else the sum of the chapters' times. A run into a folder
that held an earlier one (its datasets and trainings reused) is printed but not written.

    ./dev run python benchmarks/book_time.py --run runs/book [--top 4]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from results_format import fmt, machine, where, write

from ffksm_lite.book.hardware import describe_speed
from ffksm_lite.book.runtimes import USED_FOLDER, book_minutes
from ffksm_lite.files import utc_timestamp
from ffksm_lite.paths import measurements_dir, repository_root


def cell_times(executed: Path) -> list[dict]:
    """Every code cell's duration (s), its index and its first line, slowest first."""
    nb = json.loads(executed.read_text(encoding="utf-8"))
    out = []
    for k, c in enumerate(nb["cells"]):
        pm = c.get("metadata", {}).get("papermill", {})
        if c["cell_type"] == "code" and pm.get("duration") is not None:
            source = "".join(c["source"]) if isinstance(c["source"], list) else c["source"]
            first = next((ln for ln in source.splitlines() if ln.strip() and not ln.startswith("#")), "")
            out.append({"cell": k, "seconds": round(pm["duration"], 1), "first_line": first[:100]})
    return sorted(out, key=lambda r: -r["seconds"])


def present(result: dict) -> dict:
    """Its table on the measurements page (each chapter's minutes, and the runs before it, from
    ``book_time_history.jsonl``) and the README's sentence on how long ``./dev book`` takes."""
    speed = describe_speed(result.get("speed"))
    full = f"{result['machine'].get('cpu')} ({speed}), {result['machine'].get('cores')} cores" if speed else where(result)
    chapters = [[c["notebook"], fmt(c["seconds"] / 60, 2)] for c in result["chapters"]]
    history_path = measurements_dir() / "book_time_history.jsonl"
    history = [json.loads(ln) for ln in history_path.read_text().splitlines() if ln.strip()] if history_path.exists() else []
    when = str(result.get("date_utc", ""))[:10]
    return {
        "headline": f"`./dev book` (the {result['profile']} profile, a fresh folder) took {result['minutes']:.0f} min on the "
        f"wall clock in {result['jobs']} lanes on {machine(result)}, no GPU{f', {when}' if when else ''}.",
        "tables": [
            {
                "title": f"The book at the {result['profile']} profile: {result['minutes']:.1f} min ({result['minutes_are']}, "
                f"{result['jobs']} lanes; the chapters' own times add up to {result['chapter_minutes_sum']:.1f} min), {full}",
                "header": ["chapter", "minutes"],
                "rows": chapters,
            },
            {
                "title": "Book runs in fresh folders, oldest first",
                "header": ["date", "commit", "minutes", "lanes", "machine"],
                "rows": [
                    [
                        h.get("date_utc", "?")[:10],
                        (h.get("commit") or "?")[:7],
                        fmt(h["minutes"]),
                        str(h.get("jobs", 1)),
                        h.get("machine_name", "?"),
                    ]
                    for h in history
                ],
            },
        ],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, default=Path("runs/book"))
    ap.add_argument("--top", type=int, default=4, help="slowest cells shown per chapter")
    args = ap.parse_args()
    summary = json.loads((args.run / "summary.json").read_text())
    chapters = []
    for n in summary["notebooks"]:
        executed = args.run / f"{n['notebook']}.ipynb"
        cells = cell_times(executed) if executed.exists() else []
        chapters.append({"notebook": n["notebook"], "seconds": n["seconds"], "ran_now": n.get("ran_now"), "cells": cells})
    chapter_sum = sum(c["seconds"] for c in chapters)
    minutes, minutes_are = book_minutes(summary)
    jobs = summary.get("jobs", 1)
    print(
        f"{summary['profile']} run {args.run}: {minutes:.1f} min "
        f"({minutes_are}{f', {jobs} lanes' if minutes_are == 'wall clock' else ''}; chapters' sum "
        f"{chapter_sum / 60:.1f} min) on {summary['machine'].get('cpu')}"
        + (f" ({describe_speed(summary.get('speed'))})" if summary.get("speed") else " (a run from before the speed probe)")
    )
    for c in sorted(chapters, key=lambda c: -c["seconds"]):
        print(f"  {c['notebook']:32s} {c['seconds'] / 60:5.1f} min")
        for cell in c["cells"][: args.top]:
            print(f"      cell {cell['cell']:3d} {cell['seconds'] / 60:5.1f} min  {cell['first_line']}")
    out = repository_root() / "benchmarks" / "results" / f"book_time_{summary['profile']}.json"
    if minutes_are == USED_FOLDER:  # the record is the book's time, and its chapters' seconds order reproduce's lanes
        print(f"not written to {out}: run the book into a new folder (./dev book --out DIR) to measure its time")
        return
    result = {
        "benchmark": f"book_time_{summary['profile']}",
        "run": str(args.run),
        "profile": summary["profile"],
        "date_utc": summary.get("date_utc") or utc_timestamp(),
        "commit": summary.get("commit"),
        "machine": summary["machine"],
        "speed": summary.get("speed"),
        "minutes": minutes,
        "minutes_are": minutes_are,
        "jobs": jobs,
        "chapter_minutes_sum": chapter_sum / 60,
        "chapters": chapters,
    }
    with (out.parent / "book_time_history.jsonl").open("a", encoding="utf-8") as f:
        entry = {k: result[k] for k in ("date_utc", "commit", "profile", "minutes", "jobs")}
        f.write(json.dumps({**entry, "machine_name": where(result)}) + "\n")
    write(out, result, present, history=False)
    print(f"written {out}")


if __name__ == "__main__":
    main()
