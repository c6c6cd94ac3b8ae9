"""Executing the book's chapters headless with papermill into a run folder (``./dev book``, the tests).

Notebooks live in ``notebooks/`` as jupytext py:percent files (the reviewed source) paired with
.ipynb. Each has one papermill ``parameters`` cell with ``profile`` and ``run_dir``; executing
injects both, so every chapter of a run reads and writes inside one run folder.

A chapter is re-run only when what its figures depend on changed (:mod:`ffksm_lite.book.fingerprint`:
its code cells, the profile, the package modules it imports, the shipped data, the chapters it
reads from, ``reads`` in ``book/toc.yml``). A chapter whose prose alone changed is not re-run:
its executed notebook takes the new Markdown cells, outputs kept.

Lanes (``jobs`` > 1, the command line's default on two cores or more): independent chapters run
at once, each in its own process with ``cores // jobs`` threads, a chapter starting once every
chapter it reads has finished, so that a chapter's single-threaded parts (the simulator, the
emulated rig) overlap the other lane's training. On the book's 2-core machine a training chapter
in a lane takes about twice its time alone on both cores (the README's book time), so the lanes
buy little there; ``benchmarks/parallel_lanes.py`` measures the pair against one training. The
next chapter to start is the one with the longest chain of work behind it (the durations of the
folder's last run, else those of ``benchmarks/results/book_time_<profile>.json``). A failing
chapter lets the other lane's chapter finish and starts nothing new.

Infrastructure of the book, not the paper: no chapter explains it; the README does.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm.auto import tqdm

from ffksm_lite.book.chapter import CODE_SHA_ENV, HEADLESS_ENV, PROFILE_ENV
from ffksm_lite.files import atomic_write_json, atomic_write_text, read_json, sha256_file
from ffksm_lite.provenance import repository_root

__all__ = [
    "STATE_FORMAT",
    "NotebookFailed",
    "RunFolderError",
    "notebooks_dir",
    "list_notebooks",
    "chapter_reads",
    "execute_notebook",
    "refresh_prose",
    "run_book",
    "default_jobs",
    "book_minutes",
    "USED_FOLDER",
]

log = logging.getLogger(__name__)

STATE_FORMAT = 2  # of a run folder's state.json; 1 (no "format") keyed each chapter on the whole package
# what book_minutes calls a run of every chapter into a folder that held an earlier run
USED_FOLDER = "wall clock in a folder that held an earlier run (its datasets and finished trainings reused: not a book time)"


class NotebookFailed(RuntimeError):
    """A notebook raised; the message holds the failing cell's source and its error output."""


class RunFolderError(ValueError):
    """The run folder cannot take this run (another profile, another version of the book)."""


def notebooks_dir() -> Path:
    """The repository's ``notebooks/`` folder (the package is installed in editable mode)."""
    d = repository_root() / "notebooks"
    if not d.is_dir():
        raise FileNotFoundError(f"{d}: the book's notebooks folder is missing (is ffksm_lite installed from the repository?)")
    return d


def list_notebooks(only: list[str] | None = None) -> list[Path]:
    """The py:percent notebooks in chapter order (their ``NN_`` prefix)."""
    paths = sorted(p for p in notebooks_dir().glob("[0-9][0-9]_*.py"))
    if only:
        paths = [p for p in paths if any(p.name.startswith(o) for o in only)]
    return paths


def chapter_reads(root: Path | None = None) -> dict[str, list[str]]:
    """Which chapters' outputs in the run folder each chapter reads (``reads`` in ``book/toc.yml``)."""
    import yaml

    path = (root or repository_root()) / "book" / "toc.yml"
    toc = yaml.safe_load(path.read_text(encoding="utf-8"))
    return {c["file"]: list(c.get("reads", [])) for c in toc["chapters"]}


@dataclass(frozen=True)
class NotebookRun:
    name: str
    seconds: float
    output: str


def execute_notebook(source: Path, output: Path, parameters: dict, cwd: Path | None = None, timeout_s: int = 3600) -> NotebookRun:
    """Execute a py:percent notebook with papermill into ``output`` (.ipynb).

    Raises :class:`NotebookFailed` with the failing cell and its traceback.
    """
    import jupytext
    import nbformat
    import papermill

    from ffksm_lite.book.fingerprint import code_sha256

    nb = jupytext.read(source)
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp_in = output.with_name(f".{output.stem}.input.ipynb")
    nbformat.write(nb, tmp_in)
    t0 = time.perf_counter()
    saved = {k: os.environ.get(k) for k in ("MPLBACKEND", HEADLESS_ENV, CODE_SHA_ENV, PROFILE_ENV)}
    # The kernel inherits these: the inline backend renders figures into the notebook, the
    # notebook knows that no one is there to drag a slider (see notebooks.headless()), and its
    # metrics record the code cells that ran, whatever happens to the file meanwhile, and the
    # values of the profile it was given rather than the whole profiles module.
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
    os.environ[HEADLESS_ENV] = "1"
    os.environ[CODE_SHA_ENV] = f"{source.stem}={code_sha256(source)}"
    os.environ.pop(PROFILE_ENV, None)
    if "profile" in parameters:
        os.environ[PROFILE_ENV] = str(parameters["profile"])  # read only with this chapter's CODE_SHA_ENV
    try:
        papermill.execute_notebook(
            str(tmp_in),
            str(output),
            parameters=parameters,
            cwd=str(cwd or source.parent),
            kernel_name="python3",
            progress_bar=False,
            execution_timeout=timeout_s,
        )
    except papermill.PapermillExecutionError as exc:
        raise NotebookFailed(_describe_failure(output, exc)) from None
    finally:
        tmp_in.unlink(missing_ok=True)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return NotebookRun(source.stem, time.perf_counter() - t0, str(output))


def _describe_failure(output: Path, exc) -> str:
    import nbformat

    lines = [f"{output.name}: cell {exc.exec_count} raised {exc.ename}: {exc.evalue}"]
    try:
        nb = nbformat.read(output, as_version=4)
        for cell in nb.cells:
            if cell.get("cell_type") == "code" and cell.get("execution_count") == exc.exec_count:
                lines += ["--- cell source ---", cell.source, "--- cell output ---"]
                for o in cell.get("outputs", []):
                    if o.get("output_type") == "stream":
                        lines.append(o.get("text", "")[-3000:])
                    elif o.get("output_type") == "error":
                        lines.append("\n".join(o.get("traceback", []))[-6000:])
                break
    except Exception:  # the report must not hide the original failure
        lines.append("\n".join(exc.traceback)[-6000:])
    return _ANSI.sub("", "\n".join(lines))


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def refresh_prose(source: Path, executed: Path) -> bool:
    """Give an executed notebook its source's current Markdown cells (added, edited or removed),
    every code cell keeping its outputs; True if it did.

    Only when the two have the same code cells in the same order (papermill's injected parameters
    cell aside): otherwise the chapter must be run again, and nothing is written.
    """
    import jupytext
    import nbformat

    src = jupytext.read(source).cells
    nb = nbformat.read(executed, as_version=4)
    ran = [c for c in nb.cells if c.cell_type == "code" and "injected-parameters" not in c.metadata.get("tags", [])]
    if [c.source for c in ran] != [c.source for c in src if c.cell_type == "code"]:
        return False
    injected = [c for c in nb.cells if "injected-parameters" in c.metadata.get("tags", [])]
    ran_iter, cells = iter(ran), []
    for c in src:
        if c.cell_type == "code":
            cells.append(next(ran_iter))
            if "parameters" in c.metadata.get("tags", []):
                cells += injected
        else:
            cells.append(nbformat.v4.new_markdown_cell(c.source, metadata=c.metadata))
    nb.cells = cells
    atomic_write_text(executed, nbformat.writes(nb))
    return True


def _claims_summary(run_dir: Path, chapter: str) -> dict:
    """What a chapter's claims say: its floors held (it asserts them, so a chapter that finished
    held them all) and which of its targets were met and missed."""
    path = run_dir / "metrics" / f"{chapter}.json"
    verdicts = read_json(path).get("claims", []) if path.exists() else []
    with_target = [v for v in verdicts if v.get("target_met") is not None]
    name = lambda v: v["claim"] + (f" [{v['label']}]" if v.get("label") else "")  # noqa: E731
    return {
        "floors_held": all(v.get("floor_held") is not False for v in verdicts),
        "floors_asserted": sum(v.get("floor_held") is not None for v in verdicts),
        "targets_met": sum(bool(v["target_met"]) for v in with_target),
        "targets_checked": len(with_target),
        "targets_missed": [name(v) for v in with_target if not v["target_met"]],
    }


def _read_state(out: Path, profile: str) -> dict:
    path = out / "state.json"
    if not path.exists():
        return {}
    state = read_json(path)
    if state.get("format", 1) != STATE_FORMAT:
        raise RunFolderError(
            f"{out} was written by another version of the book (its state.json has format {state.get('format', 1)}, "
            f"this book writes {STATE_FORMAT}): run into a new folder (--out DIR) or delete {out} to start over"
        )
    if state.get("profile") not in (None, profile):
        raise RunFolderError(f"{out} holds a run at profile {state['profile']!r}; use another folder (--out DIR) for {profile!r}")
    return state


def default_jobs() -> int:
    """The command line's lanes: two on a machine with two cores or more, else one."""
    return 2 if _cores() >= 2 else 1


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def run_book(
    profile: str,
    out: Path,
    only: list[str] | None = None,
    force: bool = False,
    reads: dict[str, list[str]] | None = None,
    jobs: int = 1,
) -> dict:
    """Execute the notebooks at ``profile`` into ``out``; stops at the first failure.

    A notebook whose content hash (:func:`ffksm_lite.book.fingerprint.chapter_key`, over the keys of
    the chapters it ``reads``, default :func:`chapter_reads`) matches the one recorded in
    ``out/state.json`` after its last successful run is skipped, unless ``force``; if only its
    prose changed, its executed notebook takes the new prose. ``only`` runs the notebooks whose
    names start with one of its entries (the others keep their records). ``jobs``: 1 runs them in
    order in this process; more runs independent ones at once in lanes (the module's docstring).
    ``out/summary.json`` covers every notebook the run folder holds, run now or before: how long
    each took, whether its floors held and which of its targets were met (every notebook ends by
    asserting its claims' floors, :mod:`ffksm_lite.book.claims`) and the results table's rows that come
    from it; ``wall_seconds`` is this invocation's, ``fresh_folder`` whether ``out`` was empty
    before it (:func:`book_minutes`), ``jobs`` its lanes, ``speed`` the machine's
    (:func:`ffksm_lite.book.hardware.speed_probe`, measured before any chapter starts), without which
    a book time cannot be compared with another machine's.
    """
    from ffksm_lite.book.fingerprint import chapter_key, inputs_sha256
    from ffksm_lite.book.hardware import speed_probe
    from ffksm_lite.book.profiles import get_profile
    from ffksm_lite.book.results import all_rows
    from ffksm_lite.provenance import machine_info

    get_profile(profile)  # an unknown profile is refused before anything is written
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    t_start = time.perf_counter()
    root = repository_root()
    out = Path(out).resolve()
    state = _read_state(out, profile)  # a run folder of another profile or version is refused first
    fresh_folder = not (out.is_dir() and any(out.iterdir()))  # else datasets and finished trainings may be reused
    speed = speed_probe()
    out.mkdir(parents=True, exist_ok=True)
    state_path = out / "state.json"
    logging.getLogger("papermill").setLevel(logging.WARNING)  # its per-cell INFO lines drown the progress bar
    records = state.get("notebooks", {})
    last_seconds = {**_measured_seconds(root, profile), **{stem: rec.get("seconds") for stem, rec in records.items()}}
    for rec in records.values():
        rec["ran_now"] = False  # until this invocation runs it
    reads = chapter_reads(root) if reads is None else reads
    selected = {p.stem for p in list_notebooks(only)}
    failure, keys, inputs_sha = None, {}, inputs_sha256(root)

    def save_state() -> None:
        atomic_write_json(state_path, {"format": STATE_FORMAT, "profile": profile, "notebooks": records})

    todo, source_shas = [], {}  # (notebook, key) to run now, in chapter order; their sources' hashes
    for nb in list_notebooks():
        missing = [r for r in reads.get(nb.stem, []) if r not in keys]
        if missing:
            raise RunFolderError(f"book/toc.yml: {nb.stem} reads {', '.join(missing)}, which is not a chapter before it")
        key = keys[nb.stem] = chapter_key(nb, profile, root, [keys[r] for r in reads.get(nb.stem, [])], inputs_sha)
        if nb.stem not in selected:
            continue
        rec, executed, source_sha = records.get(nb.stem), out / f"{nb.stem}.ipynb", sha256_file(nb)
        if not force and rec and rec.get("key") == key and executed.exists():
            if rec.get("source_sha256") != source_sha and refresh_prose(nb, executed):
                rec["source_sha256"] = source_sha
                save_state()
                log.info(
                    "%s: only its prose changed since its run of %s: prose updated, not re-run", nb.stem, rec["finished_utc"]
                )
            else:
                log.info("%s unchanged since its run of %s: skipped", nb.stem, rec.get("finished_utc"))
            continue
        todo.append((nb, key))
        source_shas[nb.stem] = source_sha  # the source as it was when the run started

    def starting(nb: Path) -> None:  # its old record goes only when it starts: a failure before keeps it
        records.pop(nb.stem, None)
        save_state()

    def finished(nb: Path, key: str, seconds: float, output: str) -> None:
        records[nb.stem] = {
            "key": key,
            "source_sha256": source_shas[nb.stem],
            "seconds": round(seconds, 1),
            "output": output,
            "ran_now": True,
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        save_state()
        log.info("%s done in %.1f s", nb.stem, seconds)

    params = {"profile": profile, "run_dir": str(out)}
    with tqdm(total=len(todo), desc=f"book ({profile})", unit="notebook") as bar:
        if jobs == 1:
            for nb, key in todo:
                starting(nb)
                try:
                    r = execute_notebook(nb, out / f"{nb.stem}.ipynb", params, cwd=out)
                except NotebookFailed as exc:
                    failure = {"notebook": nb.stem, "error": str(exc)}
                    log.error("%s failed:\n%s", nb.stem, exc)
                    break
                finished(nb, key, r.seconds, r.output)
                bar.update()
        else:
            failure = _run_lanes(todo, reads, last_seconds, out, params, jobs, starting, finished, bar)
    table = all_rows(out)
    notebooks = [
        {
            "notebook": stem,
            **_claims_summary(out, stem),
            **{k: v for k, v in rec.items() if k not in ("key", "source_sha256")},
            "results": [row.to_dict() for row in table if row.source == stem],
        }
        for stem, rec in sorted(records.items())
    ]
    summary = {
        "profile": profile,
        "run_dir": str(out),
        "ok": failure is None,
        "machine": machine_info(),
        "speed": speed,
        "seconds_total": round(sum(n["seconds"] for n in notebooks), 1),
        "wall_seconds": round(time.perf_counter() - t_start, 1),
        "fresh_folder": fresh_folder,
        "jobs": jobs,
        "notebooks": notebooks,
        "failure": failure,
    }
    atomic_write_json(out / "summary.json", summary)
    return summary


def book_minutes(summary: dict) -> tuple[float, str]:
    """A run folder's book time from its ``summary.json``: (minutes, what they are). The last
    invocation's wall clock when it ran every chapter in a fresh folder (in lanes that is less
    than the chapters' sum); the same, called :data:`USED_FOLDER`, when the folder held an earlier
    run, whose datasets and finished trainings the chapters reuse (in the eighteenth session every
    chapter re-ran that way in 11.9 min, against 37.5 and 33.7 for fresh runs); else the chapters' own times
    added up (chapters run by earlier invocations, or resumed). A summary from before
    ``fresh_folder`` was recorded counts as fresh."""
    notebooks = summary.get("notebooks", [])
    chapter_sum = sum(n["seconds"] for n in notebooks)
    every_now = bool(notebooks) and all(n.get("ran_now") for n in notebooks) and summary.get("wall_seconds") is not None
    if every_now:
        return summary["wall_seconds"] / 60, "wall clock" if summary.get("fresh_folder", True) else USED_FOLDER
    return chapter_sum / 60, "sum of the chapters"


def _measured_seconds(root: Path, profile: str) -> dict[str, float]:
    """Each chapter's seconds in the book-time measurement of ``profile`` the repository holds
    (``benchmarks/results/book_time_<profile>.json``): the lanes' durations for a fresh folder."""
    path = root / "benchmarks" / "results" / f"book_time_{profile}.json"
    try:
        return {c["notebook"]: float(c["seconds"]) for c in read_json(path)["chapters"]}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def _run_lanes(todo, reads, last_seconds, out: Path, params: dict, jobs: int, starting, finished, bar) -> dict | None:
    """Run ``todo`` [(notebook, key)] in ``jobs`` lanes of child processes; the failure, or None."""
    threads = max(1, _cores() // jobs)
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
                stem = max(ready, key=lambda s: (chain_s(s), -order[s]))
                ready.remove(stem)
                nb, key = pending.pop(stem)
                starting(nb)
                result = out / f".{stem}.result.json"
                result.unlink(missing_ok=True)
                env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
                cmd = [sys.executable, "-m", "ffksm_lite.book.reproduce", str(nb), str(out / f"{stem}.ipynb"), json.dumps(params)]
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


def _execute_child(argv: list[str]) -> int:
    """A lane's chapter: ``SOURCE OUTPUT PARAMETERS_JSON RESULT_JSON``; the result holds the
    chapter's seconds and output, or its failure."""
    source, output, params, result = Path(argv[0]), Path(argv[1]), json.loads(argv[2]), Path(argv[3])
    try:
        r = execute_notebook(source, output, params, cwd=Path.cwd())
    except NotebookFailed as exc:
        atomic_write_json(result, {"error": str(exc)})
        return 1
    atomic_write_json(result, {"seconds": r.seconds, "output": r.output})
    return 0


if __name__ == "__main__":
    raise SystemExit(_execute_child(sys.argv[1:]))
