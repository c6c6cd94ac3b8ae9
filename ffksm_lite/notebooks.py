"""What a chapter calls to record its figures (:func:`save_metrics`) and to know whether anyone is there
(:func:`headless`); executing the chapters is :mod:`ffksm_lite.reproduce`'s.

Infrastructure of the book, not the paper: no chapter explains it; the README does.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from .io import atomic_write_json
from .machine import CODE_CELLS, repository_root

__all__ = ["HEADLESS_ENV", "CODE_SHA_ENV", "PROFILE_ENV", "headless", "save_metrics"]


HEADLESS_ENV = "FFKSM_HEADLESS"
CODE_SHA_ENV = "FFKSM_CHAPTER_CODE_SHA256"  # "<chapter>=<sha of its code cells>", set for the kernel that runs it
PROFILE_ENV = "FFKSM_PROFILE"  # the profile injected into the chapter that kernel runs


def headless() -> bool:
    """True inside a notebook executed by :func:`ffksm_lite.reproduce.execute_notebook` (tests, ``reproduce``): no one is
    there to use a widget, and nbclient can block on a cell that displays one (jupyter/nbclient#312,
    seen here once in CI on the viewer's sliders), so notebooks show widgets only when this is False."""
    return os.environ.get(HEADLESS_ENV) == "1"


def save_metrics(run_dir: str | Path, chapter: str, metrics: dict, claims=None) -> Path:
    """Write a chapter's measured figures to ``run_dir/metrics/<chapter>.json``, with the
    provenance of the measurement (code commit, package versions, machine) and the verdicts of
    its claims (a :class:`~ffksm_lite.claims.ClaimChecks`). The chapter's own code is recorded as
    the hash of its code cells: a figure is stale once its code changes, not its prose; and, run by
    ``reproduce`` or the tests, the profiles module as the values of the profile it ran at."""
    from .fingerprint import code_sha256
    from .machine import process_start_epoch, provenance

    prov = provenance()
    source = repository_root() / "notebooks" / f"{chapter}.py"
    executed = os.environ.get(CODE_SHA_ENV, "").partition("=")
    if executed[0] == chapter:  # run by `reproduce` or the tests: the code cells it read when it started
        prov["code"]["modules"][f"notebooks/{chapter}.py{CODE_CELLS}"] = executed[2]
        _record_profile_values(prov["code"]["modules"], os.environ.get(PROFILE_ENV))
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
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "metrics": metrics,
        "claims": claims.to_list() if claims is not None else [],
    }
    return atomic_write_json(Path(run_dir) / "metrics" / f"{chapter}.json", record)


def _record_profile_values(modules: dict[str, str], profile: str | None) -> None:
    """Replace the profiles module's file hash in ``modules`` by what a chapter at ``profile``
    depends on of it (``ffksm_lite/profiles.py#profile=NAME``, :func:`~ffksm_lite.fingerprint.profile_sha256`):
    editing another profile's values leaves the figure current. Only for a chapter whose profile
    its executor injected (``reproduce``, the tests: the same call that set this chapter's code
    hash); an edit of the file during the run still marks the figure stale (``edited_during_run``)."""
    from .fingerprint import PROFILE_TAG, PROFILES_MODULE, profile_sha256

    if not profile or PROFILES_MODULE not in modules:
        return
    try:
        sha = profile_sha256(repository_root(), profile)
    except ValueError:  # not one of the file's profiles: keep the whole file
        return
    del modules[PROFILES_MODULE]
    modules[f"{PROFILES_MODULE}{PROFILE_TAG}{profile}"] = sha
