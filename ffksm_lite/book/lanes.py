"""Lanes: independent chapters of a book run at once, each in its own process.

Each lane's chapter runs in a child process (``python -m ffksm_lite.book.lanes SOURCE OUTPUT
PARAMETERS RESULT``) with ``cores // lanes`` threads, ``lanes`` the smaller of ``jobs`` and the
chapters to run (one chapter alone gets every core); a chapter starts once every chapter it reads
has finished, the next one the one with the longest chain of work behind it (measured durations).
With one lane the chapters run in their order. A failing chapter lets the other lane's chapter
finish and starts nothing new; an interrupted run stops every lane, kernels included. A chapter's
process has a session of its own, so that the terminal's Ctrl-C reaches this process alone, which
stops the lanes: no kernel is interrupted mid-cell, and no half-run chapter reports its traceback.

No chapter explains it; the book's measurements page reports the book's time in lanes.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from ffksm_lite.book.execute import NotebookFailed, RunFolderError, execute_notebook
from ffksm_lite.files import atomic_write_json, read_json

__all__ = ["run_lanes", "execute_child", "cores"]

log = logging.getLogger(__name__)


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def run_lanes(todo, reads, last_seconds, out: Path, params: dict, jobs: int, starting, finished, bar) -> dict | None:
    """Run ``todo`` [(notebook, key)] in ``jobs`` lanes of child processes; the failure, or None."""
    jobs = max(1, min(jobs, len(todo)))  # a lane with no chapter to run would only take threads from the others
    threads = max(1, cores() // jobs)
    pending = {nb.stem: (nb, key) for nb, key in todo}
    order = {stem: i for i, stem in enumerate(pending)}  # chapter order breaks ties
    # a chapter waits for the chapters it reads that run now (the others' outputs are there already)
    waits = {stem: {r for r in reads.get(stem, []) if r in pending} for stem in pending}
    readers = {stem: [s for s in pending if stem in waits[s]] for stem in pending}
    chain: dict[str, float] = {}

    def chain_s(stem: str) -> float:  # its own last duration and the longest chain of its readers
        if stem not in chain:
            own = last_seconds.get(stem) or 1.0
            chain[stem] = own + max((chain_s(r) for r in readers[stem]), default=0.0)
        return chain[stem]

    running: dict[str, tuple[subprocess.Popen, Path, Path, str]] = {}  # stem -> process, result file, notebook, key
    failure = None
    try:
        while pending or running:
            ready = [s for s in pending if not waits[s]]
            while failure is None and ready and len(running) < jobs:
                stem = min(ready, key=order.get) if jobs == 1 else max(ready, key=lambda s: (chain_s(s), -order[s]))
                ready.remove(stem)
                nb, key = pending.pop(stem)
                starting(nb)
                result = out / f".{stem}.result.json"
                result.unlink(missing_ok=True)
                env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
                cmd = [sys.executable, "-m", "ffksm_lite.book.lanes", str(nb), str(out / f"{stem}.ipynb"), json.dumps(params)]
                proc = subprocess.Popen([*cmd, str(result)], cwd=out, env=env, start_new_session=True)
                running[stem] = (proc, result, nb, key)
                log.info("%s started (%d threads, %d running)", stem, threads, len(running))
            if failure is not None and not running:
                break
            if not running:
                raise RunFolderError(f"chapters waiting on each other: {', '.join(sorted(pending))} (book/toc.yml reads)")
            time.sleep(0.5)
            for stem, (proc, result, nb, key) in list(running.items()):
                if proc.poll() is None:
                    continue
                del running[stem]
                got = read_json(result) if result.exists() else {"error": f"its process exited with {proc.returncode}"}
                result.unlink(missing_ok=True)
                if "error" in got:
                    failure = failure or {"notebook": stem, "error": got["error"]}
                    log.error("%s failed:\n%s", stem, got["error"])
                    continue
                finished(nb, key, got["seconds"], got["output"])
                bar.update()
                for r in readers[stem]:
                    waits[r].discard(stem)
            if failure is not None:
                pending.clear()  # nothing new starts; the chapters running finish and are kept
    finally:
        for proc, *_ in running.values():  # interrupted: stop the lanes, kernels included (each resumes from its start)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
        for proc, *_ in running.values():
            proc.wait()
    return failure


def _stop_quietly(signum, frame) -> None:
    """SIGTERM from the book run, which was interrupted and has said so: leave through papermill's
    clean-up, which shuts the chapter's kernel down; the half-run chapter's traceback is not news."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stderr.fileno())
    raise SystemExit(128 + signum)


def execute_child(argv: list[str]) -> int:
    """A lane's chapter: ``SOURCE OUTPUT PARAMETERS_JSON RESULT_JSON``; the result holds the
    chapter's seconds and output, or its failure."""
    source, output, params, result = Path(argv[0]), Path(argv[1]), json.loads(argv[2]), Path(argv[3])
    signal.signal(signal.SIGTERM, _stop_quietly)
    try:
        r = execute_notebook(source, output, params, cwd=Path.cwd())
    except NotebookFailed as exc:
        atomic_write_json(result, {"error": str(exc)})
        return 1
    atomic_write_json(result, {"seconds": r.seconds, "output": r.output})
    return 0


if __name__ == "__main__":
    raise SystemExit(execute_child(sys.argv[1:]))
