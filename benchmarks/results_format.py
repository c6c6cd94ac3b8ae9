"""The one format every benchmark's record takes, which the book reads without knowing its name.

A record is ``benchmarks/results/NAME.json``: the benchmark's raw figures as it likes them, and

* ``benchmark``, ``date_utc`` and the provenance (``machine``, ``code``, ``versions``:
  :func:`ffksm_lite.provenance.provenance`);
* ``rows`` (optional): its lines of the book's results table, each
  ``{"claim": id, "text": the figure as shown, "values": {claim id: number}, "scale": what it was
  measured on, "label": its variant}``, judged against the claims registry
  (:func:`ffksm_lite.book.results.benchmark_rows` reads every record's rows);
* ``tables`` (optional): its tables on the book's measurements page, each
  ``{"title": ..., "header": [...], "rows": [[...], ...], "note": ...}``;
* ``headline`` (optional): one sentence the README shows (how long the book's two commands take).

:func:`write` adds ``rows``, ``tables`` and ``headline`` from the benchmark's own ``present(result)``,
writes the record atomically, and appends its date, commit, machine and tables to the benchmark's
history (``benchmarks/results/<benchmark>_history.jsonl``; the book's and CI's runs keep their own). ``./dev run python benchmarks/present.py`` re-derives them for
every saved record, without measuring again, after a change to how a benchmark presents its figures.
"""

from __future__ import annotations

import json
from pathlib import Path

from ffksm_lite.files import atomic_write_json
from ffksm_lite.paths import measurements_dir

__all__ = ["write", "where", "machine", "fmt"]


def write(path: str | Path | None, result: dict, present, history: bool = True) -> Path:
    """``result`` with what ``present(result)`` gives (``rows``, ``tables``, ``headline``), written to
    ``path`` (default ``benchmarks/results/<benchmark>.json``); with ``history``, its date, commit,
    machine and tables appended to the benchmark's history file."""
    out = {**result, **present(result)}
    target = Path(path) if path else measurements_dir() / f"{result['benchmark']}.json"
    if history:
        code = result.get("code") or {}
        entry = {
            "date_utc": result.get("date_utc"),
            "commit": code.get("commit") or result.get("commit"),
            "machine": where(result),
            "tables": out.get("tables", []),
            "rows": out.get("rows", []),
        }
        with (target.parent / f"{result['benchmark']}_history.jsonl").open("a", encoding="utf-8") as f:
            f.write(json.dumps(entry) + "\n")
    return atomic_write_json(target, out)


def where(result: dict) -> str:
    """The machine, cores and threads a record was measured with, and its date."""
    from ffksm_lite.book.results import bench_where

    return bench_where(result)


def machine(result: dict) -> str:
    """The machine in a few words: "a 2-core AMD EPYC (family 25 model 17)"."""
    from ffksm_lite.book.results import machine_name

    m = result.get("machine") or {}
    return f"a {m.get('cores', '?')}-core {machine_name(m)}" if m.get("cpu") else "an unrecorded machine"


def fmt(value, digits: int = 3) -> str:
    """A figure with ``digits`` significant digits (whole numbers above 1,000)."""
    if value is None:
        return "(none)"
    return f"{value:.{digits}g}" if abs(value) < 1000 else f"{value:.0f}"
