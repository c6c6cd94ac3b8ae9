"""How long CI takes: ``.ci/run`` on a clean clone of the current commit, timed and recorded.

    ./dev run python benchmarks/ci_time.py [--durations 30] [--keep]

CI runs ``.ci/run`` on a fresh clone (2 cores, no GPU). This script does exactly that: it clones
HEAD into a temporary folder (uncommitted changes are not in it, which the result records), runs
``bash .ci/run`` there (the set-up of ``.venv``, ruff, then the README's test command) with
pytest's ``--durations`` added through ``PYTEST_ADDOPTS``, and records the wall clock of the
whole run, pytest's own time for the tests (its summary line), the counts, the slowest tests and
the machine, probed just before (:func:`ffksm_lite.book.hardware.speed_probe`). Writes
``benchmarks/results/ci_time.json`` and, so that the history survives the next run, appends the
same record to ``benchmarks/results/ci_time_history.jsonl``. The book's goal is 12 minutes of
tests. Nothing else should run on the machine meanwhile: two heavy jobs on two cores slow each
other by more than half.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results_format import fmt, machine, where, write

from ffksm_lite.book.hardware import describe_speed, speed_probe
from ffksm_lite.files import utc_timestamp
from ffksm_lite.paths import measurements_dir, repository_root
from ffksm_lite.provenance import code_version, machine_info

SUMMARY = re.compile(
    r"^=*\s*(?P<counts>\d+ (?:passed|failed|error)[^=]*?) in (?P<seconds>[0-9.]+)s(?: \((?P<clock>[0-9:]+)\))?\s*=*$"
)
DURATION = re.compile(r"^(?P<seconds>[0-9.]+)s (?P<phase>call|setup|teardown)\s+(?P<test>\S+)")


def parse_pytest(output: str) -> dict:
    """pytest's final counts and seconds, and its ``--durations`` lines, from its output."""
    summary = None
    for line in output.splitlines():
        m = SUMMARY.search(line)
        if m:
            summary = m
    counts = {}
    if summary:
        for part in summary["counts"].split(","):
            n, _, what = part.strip().partition(" ")
            if n.isdigit():
                counts[what] = int(n)
    durations = [
        {"seconds": float(m["seconds"]), "phase": m["phase"], "test": m["test"]}
        for m in (DURATION.match(ln.strip()) for ln in output.splitlines())
        if m
    ]
    return {"counts": counts, "tests_s": float(summary["seconds"]) if summary else None, "slowest": durations}


def present(result: dict) -> dict:
    """Its tables on the measurements page (the last run's slowest tests, and every run from
    ``ci_time_history.jsonl``) and the README's sentence on how long ``./dev test`` takes."""
    history_path = measurements_dir() / "ci_time_history.jsonl"
    history = [json.loads(ln) for ln in history_path.read_text().splitlines() if ln.strip()] if history_path.exists() else []
    speed = describe_speed(result.get("speed"))
    full = f"{result['machine'].get('cpu')} ({speed}), {result['machine'].get('cores')} cores" if speed else where(result)
    passed = result.get("counts", {}).get("passed")
    return {
        "headline": f"`./dev test` ({passed} tests, the ten chapters at the ci profile among them) took "
        f"{result['tests_minutes']} min of tests, {result['wall_s'] / 60:.0f} min with the set-up, on a clean clone on {machine(result)}, "
        f"{result['date_utc'][:10]}.",
        "tables": [
            {
                "title": f"CI on a clean clone of {result['commit'][:7]}: {result['tests_minutes']} min of tests, {full}",
                "header": ["seconds", "phase", "test"],
                "rows": [[fmt(d["seconds"]), d["phase"], d["test"]] for d in result["slowest"][:12]],
                "note": f"the slowest tests of the run; the book's goal for the tests is {result['target_tests_minutes']} min",
            },
            {
                "title": "CI on clean clones, oldest first",
                "header": [
                    "date",
                    "commit",
                    "passed",
                    "minutes of tests",
                    "minutes with the set-up",
                    "float32 GFLOP/s, 1 thread",
                ],
                "rows": [
                    [
                        h["date_utc"][:10],
                        (h.get("commit") or "?")[:7],
                        str(h.get("counts", {}).get("passed", "?")),
                        fmt(h.get("tests_minutes")),
                        fmt(h["wall_s"] / 60),
                        fmt(((h.get("speed") or {}).get("gemm_gflops_by_threads") or {}).get("1")),
                    ]
                    for h in history
                ],
            },
        ],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=int, default=30, help="slowest tests recorded")
    ap.add_argument("--keep", action="store_true", help="keep the clone (its folder is printed)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "ci_time.json")
    args = ap.parse_args()
    root = repository_root()
    code = code_version(root)  # the commit the clone gets, and whether the tree has changes it leaves out
    commit, dirty = code["commit"], code["dirty"]
    speed = speed_probe()
    folder = Path(tempfile.mkdtemp(prefix="ffksm_ci_"))
    clone = folder / "clone"
    try:
        subprocess.run(["git", "clone", "-q", str(root), str(clone)], check=True)
        env = {k: v for k, v in os.environ.items() if not k.startswith(("VIRTUAL_ENV", "PYTHONPATH"))}
        env["PYTEST_ADDOPTS"] = f"{env.get('PYTEST_ADDOPTS', '')} --durations={args.durations}".strip()
        t0 = time.perf_counter()
        run = subprocess.run(["bash", ".ci/run"], cwd=clone, env=env, capture_output=True, text=True)
        wall_s = time.perf_counter() - t0
    finally:
        if not args.keep:
            shutil.rmtree(folder, ignore_errors=True)
    output = run.stdout + run.stderr
    parsed = parse_pytest(output)
    result = {
        "benchmark": "ci_time",
        "date_utc": utc_timestamp(),
        "commit": commit,
        "uncommitted_changes_left_out": dirty,
        "returncode": run.returncode,
        "wall_s": round(wall_s, 1),
        "tests_s": parsed["tests_s"],
        "tests_minutes": round(parsed["tests_s"] / 60, 1) if parsed["tests_s"] else None,
        "target_tests_minutes": 12,
        "counts": parsed["counts"],
        "slowest": parsed["slowest"],
        "speed": speed,
        "machine": machine_info(),
    }
    if run.returncode != 0:  # pytest's report is on stdout; stderr is mostly pip's set-up
        result["output_tail"] = run.stdout[-6000:]
        result["stderr_tail"] = run.stderr[-1500:]
    history = args.out.with_name(args.out.stem + "_history.jsonl")
    with history.open("a", encoding="utf-8") as f:
        f.write(json.dumps({k: v for k, v in result.items() if not k.endswith("_tail")}) + "\n")
    write(args.out, result, present, history=False)
    print(
        f".ci/run on a clean clone of {commit[:7]}: rc {run.returncode}, {parsed['counts']}, "
        f"tests {result['tests_minutes']} min, {wall_s / 60:.1f} min with the set-up"
        + (f" (kept in {clone})" if args.keep else "")
    )
    for d in parsed["slowest"][:10]:
        print(f"  {d['seconds']:7.1f} s  {d['phase']:8s} {d['test']}")
    sys.exit(run.returncode)


if __name__ == "__main__":
    main()
