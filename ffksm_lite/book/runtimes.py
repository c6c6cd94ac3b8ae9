"""How long a book run took: a run folder's book time, read from its ``summary.json``, and the
measured chapter times that order the lanes of a fresh run.

No chapter explains it; the book's measurements page reports its figures.
"""

from __future__ import annotations

from pathlib import Path

from ffksm_lite.files import read_json
from ffksm_lite.paths import measurements_dir

__all__ = ["USED_FOLDER", "book_minutes", "measured_seconds"]

# what book_minutes calls a run of every chapter into a folder that held an earlier run
USED_FOLDER = "wall clock in a folder that held an earlier run (its datasets and finished trainings reused: not a book time)"


def book_minutes(summary: dict) -> tuple[float, str]:
    """A run folder's book time from its ``summary.json``: (minutes, what they are). The last
    invocation's wall clock when it ran every chapter in a fresh folder (in lanes that is less
    than the chapters' sum); the same, called :data:`USED_FOLDER`, when the folder held an earlier
    run, whose datasets and finished trainings the chapters reuse (every chapter re-run that way took about a third of a fresh run's time); else the chapters' own times
    added up (chapters run by earlier invocations, or resumed). A summary from before
    ``fresh_folder`` was recorded counts as fresh."""
    notebooks = summary.get("notebooks", [])
    chapter_sum = sum(n["seconds"] for n in notebooks)
    every_now = bool(notebooks) and all(n.get("ran_now") for n in notebooks) and summary.get("wall_seconds") is not None
    if every_now:
        return summary["wall_seconds"] / 60, "wall clock" if summary.get("fresh_folder", True) else USED_FOLDER
    return chapter_sum / 60, "sum of the chapters"


def measured_seconds(root: Path, profile: str) -> dict[str, float]:
    """Each chapter's seconds in the book-time measurement of ``profile`` the repository holds
    (``benchmarks/results/book_time_<profile>.json``): the lanes' durations for a fresh folder."""
    path = measurements_dir(root) / f"book_time_{profile}.json"
    try:
        return {c["notebook"]: float(c["seconds"]) for c in read_json(path)["chapters"]}
    except (OSError, ValueError, KeyError, TypeError):
        return {}
