"""Executing the book's chapters headless with papermill into a run folder (``./dev book``, the tests).

Notebooks live in ``notebooks/`` as jupytext py:percent files (the source of record) paired with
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

No chapter explains it; the book's pages on decisions and measurements describe it.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from tqdm.auto import tqdm

from ffksm_lite.book.execute import NotebookFailed, RunFolderError, execute_notebook
from ffksm_lite.files import atomic_write_json, atomic_write_text, read_json, sha256_file, utc_timestamp
from ffksm_lite.paths import notebooks_dir, repository_root
from ffksm_lite.runlock import run_lock

__all__ = [
    "STATE_FORMAT",
    "NotebookFailed",
    "RunFolderError",
    "list_notebooks",
    "chapter_reads",
    "execute_notebook",
    "refresh_prose",
    "run_book",
    "default_jobs",
]

log = logging.getLogger(__name__)

STATE_FORMAT = 2  # of a run folder's state.json; 1 (no "format") keyed each chapter on the whole package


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
    held them all) and which of its targets were met and missed; its checks (figures true by
    construction) are counted apart and never as claims."""
    path = run_dir / "metrics" / f"{chapter}.json"
    everything = read_json(path).get("claims", []) if path.exists() else []
    verdicts = [v for v in everything if v.get("kind", "claim") == "claim"]
    checks = [v for v in everything if v.get("kind", "claim") == "check"]
    with_target = [v for v in verdicts if v.get("target_met") is not None]
    name = lambda v: v["claim"] + (f" [{v['label']}]" if v.get("label") else "")  # noqa: E731
    return {
        "floors_held": all(v.get("floor_held") is not False for v in everything),
        "floors_asserted": sum(v.get("floor_held") is not None for v in verdicts),
        "checks_passed": sum(v.get("floor_held") is True for v in checks),
        "checks": len(checks),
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
    from ffksm_lite.book.lanes import cores

    return 2 if cores() >= 2 else 1


class _Records:
    """A run folder's ``state.json``: each chapter's last successful run there (its content hash,
    its source's hash, its seconds, its output), written after every change."""

    def __init__(self, out: Path, profile: str, state: dict):
        self.path, self.profile = out / "state.json", profile
        self.notebooks: dict[str, dict] = state.get("notebooks", {})
        self.source_shas: dict[str, str] = {}  # of the chapters run now, as they were when the run started
        for rec in self.notebooks.values():
            rec["ran_now"] = False  # until this invocation runs it

    def save(self) -> None:
        atomic_write_json(self.path, {"format": STATE_FORMAT, "profile": self.profile, "notebooks": self.notebooks})

    def starting(self, nb: Path) -> None:  # its old record goes only when it starts: a failure before keeps it
        self.notebooks.pop(nb.stem, None)
        self.save()

    def finished(self, nb: Path, key: str, seconds: float, output: str) -> None:
        self.notebooks[nb.stem] = {
            "key": key,
            "source_sha256": self.source_shas[nb.stem],
            "seconds": round(seconds, 1),
            "output": output,
            "ran_now": True,
            "finished_utc": utc_timestamp(),
        }
        self.save()
        log.info("%s done in %.1f s", nb.stem, seconds)


def _chapters_to_run(records: _Records, out: Path, profile: str, root: Path, reads, selected, force: bool) -> list:
    """(notebook, content hash) of every selected chapter whose inputs changed since its last run in
    ``out`` (all of them with ``force``), in chapter order; a chapter whose prose alone changed gets
    its new prose in its executed notebook instead."""
    from ffksm_lite.book.fingerprint import chapter_key, inputs_sha256

    todo, keys, inputs_sha = [], {}, inputs_sha256(root)
    for nb in list_notebooks():
        missing = [r for r in reads.get(nb.stem, []) if r not in keys]
        if missing:
            raise RunFolderError(f"book/toc.yml: {nb.stem} reads {', '.join(missing)}, which is not a chapter before it")
        key = keys[nb.stem] = chapter_key(nb, profile, root, [keys[r] for r in reads.get(nb.stem, [])], inputs_sha)
        if nb.stem not in selected:
            continue
        rec, executed, source_sha = records.notebooks.get(nb.stem), out / f"{nb.stem}.ipynb", sha256_file(nb)
        if not force and rec and rec.get("key") == key and executed.exists():
            if rec.get("source_sha256") != source_sha and refresh_prose(nb, executed):
                rec["source_sha256"] = source_sha
                records.save()
                log.info(
                    "%s: only its prose changed since its run of %s: prose updated, not re-run", nb.stem, rec["finished_utc"]
                )
            else:
                log.info("%s unchanged since its run of %s: skipped", nb.stem, rec.get("finished_utc"))
            continue
        todo.append((nb, key))
        records.source_shas[nb.stem] = source_sha
    return todo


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
    names start with one of its entries (the others keep their records). ``jobs``: 1 runs them one
    after another in chapter order, more runs independent ones at once (:mod:`ffksm_lite.book.lanes`);
    either way each chapter runs in a process of its own, so that an interrupt stops it cleanly.
    ``out/summary.json`` covers every notebook the run folder holds, run now or before: how long
    each took, whether its floors held and which of its targets were met (every notebook ends by
    asserting its claims' floors, :mod:`ffksm_lite.book.claims`) and the results table's rows that come
    from it; ``wall_seconds`` is this invocation's, ``fresh_folder`` whether ``out`` was empty
    before it (:func:`~ffksm_lite.book.runtimes.book_minutes`), ``jobs`` its lanes, ``speed`` the
    machine's (:func:`ffksm_lite.book.hardware.speed_probe`, measured before any chapter starts),
    without which a book time cannot be compared with another machine's.
    """
    from ffksm_lite.book.profiles import get_profile

    get_profile(profile)  # an unknown profile is refused before anything is written
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    t_start = time.perf_counter()
    out = Path(out).resolve()
    state = _read_state(out, profile)  # a run folder of another profile or version is refused first
    selected = {p.stem for p in list_notebooks(only)}
    if only and not selected:
        raise ValueError(
            f"--only {' '.join(only)}: no chapter's name starts with that (they are {', '.join(p.stem for p in list_notebooks())})"
        )
    fresh_folder = not (out.is_dir() and any(out.iterdir()))  # else datasets and finished trainings may be reused
    with run_lock(out, "reproduce"):
        return _run_book_locked(profile, out, state, selected, force, reads, jobs, t_start, fresh_folder)


def _run_book_locked(
    profile, out: Path, state: dict, selected: set, force: bool, reads, jobs: int, t_start: float, fresh_folder: bool
):
    """:func:`run_book`'s work, with the run folder's lock held (one book run per folder)."""
    from ffksm_lite.book.hardware import speed_probe
    from ffksm_lite.book.lanes import run_lanes
    from ffksm_lite.book.runtimes import measured_seconds

    root = repository_root()
    speed = speed_probe()
    out.mkdir(parents=True, exist_ok=True)
    logging.getLogger("papermill").setLevel(logging.WARNING)  # its per-cell INFO lines drown the progress bar
    records = _Records(out, profile, state)
    last_seconds = {**measured_seconds(root, profile), **{stem: rec.get("seconds") for stem, rec in records.notebooks.items()}}
    reads = chapter_reads(root) if reads is None else reads
    todo = _chapters_to_run(records, out, profile, root, reads, selected, force)
    params = {"profile": profile, "run_dir": str(out)}
    with tqdm(total=len(todo), desc=f"book ({profile})", unit="notebook") as bar:
        failure = run_lanes(todo, reads, last_seconds, out, params, jobs, records.starting, records.finished, bar)
    summary = {
        "profile": profile,
        "run_dir": str(out),
        "ok": failure is None,
        "speed": speed,
        "fresh_folder": fresh_folder,
        "jobs": jobs,
        "failure": failure,
    }
    return _write_summary(out, records, summary, t_start)


def _write_summary(out: Path, records: _Records, summary: dict, t_start: float) -> dict:
    """``out/summary.json``: ``summary`` with every chapter the folder holds, its claims' verdicts
    and its rows of the results table, the machine, and the invocation's wall clock since ``t_start``
    (the table included, as a reader waits for it)."""
    from ffksm_lite.book.results import all_rows
    from ffksm_lite.provenance import machine_info

    table = all_rows(out)
    notebooks = [
        {
            "notebook": stem,
            **_claims_summary(out, stem),
            **{k: v for k, v in rec.items() if k not in ("key", "source_sha256")},
            "results": [row.to_dict() for row in table if row.source == stem],
        }
        for stem, rec in sorted(records.notebooks.items())
    ]
    summary = {
        **summary,
        "machine": machine_info(),
        "seconds_total": round(sum(n["seconds"] for n in notebooks), 1),
        "wall_seconds": round(time.perf_counter() - t_start, 1),
        "notebooks": notebooks,
    }
    atomic_write_json(out / "summary.json", summary)
    return summary
