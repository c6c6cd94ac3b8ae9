"""What a chapter calls to record its figures (:func:`save_metrics`) and to know whether anyone is there
(:func:`headless`); executing the chapters is :mod:`ffksm_lite.book.reproduce`'s.

No chapter explains it; the book's pages on decisions and measurements describe it.
"""

from __future__ import annotations

import os
from pathlib import Path

from ffksm_lite.files import atomic_write_json, utc_timestamp
from ffksm_lite.paths import repository_root

__all__ = ["HEADLESS_ENV", "CODE_SHA_ENV", "PROFILE_ENV", "headless", "save_metrics"]


HEADLESS_ENV = "FFKSM_HEADLESS"
CODE_SHA_ENV = "FFKSM_CHAPTER_CODE_SHA256"  # "<chapter>=<sha of its code cells>", set for the kernel that runs it
PROFILE_ENV = "FFKSM_PROFILE"  # the profile injected into the chapter that kernel runs


def headless() -> bool:
    """True inside a notebook executed by :func:`ffksm_lite.book.reproduce.execute_notebook` (tests, ``reproduce``): no one is
    there to use a widget, and nbclient can block on a cell that displays one (jupyter/nbclient#312,
    seen here once in CI on the viewer's sliders), so notebooks show widgets only when this is False."""
    return os.environ.get(HEADLESS_ENV) == "1"


def save_metrics(run_dir: str | Path, chapter: str, metrics: dict, claims=None) -> Path:
    """Write a chapter's measured figures to ``run_dir/metrics/<chapter>.json``, with the
    provenance of the measurement (code commit, package versions, machine) and the verdicts of
    its claims (a :class:`~ffksm_lite.book.claims.ClaimChecks`). The chapter's own code is recorded as
    the hash of its code cells: a figure is stale once its code changes, not its prose; and, run by
    ``reproduce`` or the tests, the profiles module as the values of the profile it ran at."""
    from ffksm_lite.book.fingerprint import CODE_CELLS, code_sha256, tag_profile
    from ffksm_lite.provenance import process_start_epoch, provenance

    source = repository_root() / "notebooks" / f"{chapter}.py"
    executed = os.environ.get(CODE_SHA_ENV, "").partition("=")
    # run by `reproduce` or the tests: the profile they injected; by hand, the profiles module whole
    injected = os.environ.get(PROFILE_ENV) if executed[0] == chapter else None
    prov = provenance()
    if injected:
        prov["code"]["modules"] = tag_profile(prov["code"]["modules"], injected, repository_root())
    if executed[0] == chapter:  # the code cells it read when it started
        prov["code"]["modules"][f"notebooks/{chapter}.py{CODE_CELLS}"] = executed[2]
    elif source.exists():  # run by hand (JupyterLab): the source now, unless it changed after the kernel started
        prov["code"]["modules"][f"notebooks/{chapter}.py{CODE_CELLS}"] = code_sha256(source)
        start = process_start_epoch()
        if start is not None and source.stat().st_mtime > start:
            prov["code"]["edited_during_run"].append(f"notebooks/{chapter}.py")
    record = {
        "chapter": chapter,
        "machine": prov["machine"],
        "code": prov["code"],
        "versions": prov["versions"],
        "date_utc": utc_timestamp(),
        "metrics": metrics,
        "claims": claims.to_list() if claims is not None else [],
    }
    return atomic_write_json(Path(run_dir) / "metrics" / f"{chapter}.json", record)
