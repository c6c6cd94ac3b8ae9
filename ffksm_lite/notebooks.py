"""Executing the book's notebooks headless with papermill (the tests and ``reproduce`` use this).

Notebooks live in ``notebooks/`` as jupytext py:percent files (the reviewed source) paired with
.ipynb. Each has one papermill ``parameters`` cell with ``profile`` and ``run_dir``; executing
injects both, so every notebook of a run reads and writes inside one run folder.

Infrastructure of the book, not the paper: no chapter explains it; the README does.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm.auto import tqdm

from .io import atomic_write_json, read_json
from .machine import repository_root

__all__ = [
    "headless",
    "NotebookFailed",
    "notebooks_dir",
    "list_notebooks",
    "execute_notebook",
    "run_book",
    "save_metrics",
    "code_fingerprint",
    "notebook_key",
]

log = logging.getLogger(__name__)


HEADLESS_ENV = "FFKSM_HEADLESS"


def headless() -> bool:
    """True inside a notebook executed by :func:`execute_notebook` (tests, ``reproduce``): no one is
    there to use a widget, and nbclient can block on a cell that displays one (jupyter/nbclient#312,
    seen here once in CI on the viewer's sliders), so notebooks show widgets only when this is False."""
    return os.environ.get(HEADLESS_ENV) == "1"


class NotebookFailed(RuntimeError):
    """A notebook raised; the message holds the failing cell's source and its error output."""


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

    nb = jupytext.read(source)
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp_in = output.with_name(f".{output.stem}.input.ipynb")
    nbformat.write(nb, tmp_in)
    t0 = time.perf_counter()
    saved = {k: os.environ.get(k) for k in ("MPLBACKEND", HEADLESS_ENV)}
    # The kernel inherits these: the inline backend renders figures into the notebook, and the
    # notebook knows that no one is there to drag a slider (see headless()).
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
    os.environ[HEADLESS_ENV] = "1"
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


def save_metrics(run_dir: str | Path, chapter: str, metrics: dict, claims=None) -> Path:
    """Write a chapter's measured figures to ``run_dir/metrics/<chapter>.json``, with the
    provenance of the measurement (code commit, package versions, machine) and the verdicts of
    its claims (a :class:`~ffksm_lite.claims.ClaimChecks`)."""
    from .machine import process_start_epoch, provenance

    prov = provenance()
    source = repository_root() / "notebooks" / f"{chapter}.py"
    if source.exists():  # the chapter's own source is part of the code its figures came from
        prov["code"]["modules"][f"notebooks/{chapter}.py"] = hashlib.sha256(source.read_bytes()).hexdigest()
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


def code_fingerprint(root: Path | None = None) -> str:
    """SHA-256 over what every notebook's result depends on besides its own source: the package's
    code, the pinned environment and the shipped data (checkpoints, scenes)."""
    root = Path(root) if root else repository_root()
    files = sorted((root / "ffksm_lite").rglob("*.py")) + [root / "environment.txt"]
    files += sorted(p for p in (root / "data" / "checkpoints").rglob("*") if p.is_file())
    files += sorted((root / "data" / "scenes").glob("*.json"))
    h = hashlib.sha256()
    for f in files:
        if f.exists():
            h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def notebook_key(source: Path, profile: str, code_sha: str, previous_key: str) -> str:
    """A notebook's content hash: its source, the profile, the code and the notebook before it
    (whose outputs, datasets and checkpoints in the run folder, it may read)."""
    h = hashlib.sha256()
    for part in (Path(source).read_bytes(), profile.encode(), code_sha.encode(), previous_key.encode()):
        h.update(part + b"\0")
    return h.hexdigest()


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


def run_book(profile: str, out: Path, only: list[str] | None = None, force: bool = False) -> dict:
    """Execute the notebooks at ``profile`` into ``out``, in order; stops at the first failure.

    A notebook whose content hash (:func:`notebook_key`: its source, the profile, the package
    code and shipped data, and the hash of the notebook before it) matches the one recorded in
    ``out/state.json`` after its last successful run is skipped, unless ``force``. ``only`` runs
    the notebooks whose names start with one of its entries (the others keep their records).
    ``out/summary.json`` covers every notebook the run folder holds, run now or before: how long
    each took, whether its floors held and which of its targets were met (every notebook ends by
    asserting its claims' floors, :mod:`ffksm_lite.claims`) and the results
    table's rows that come from it.
    """
    from .machine import machine_info
    from .results import all_rows

    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    logging.getLogger("papermill").setLevel(logging.WARNING)  # its per-cell INFO lines drown the progress bar
    state_path = out / "state.json"
    state = read_json(state_path) if state_path.exists() else {}
    if state.get("profile") not in (None, profile):
        raise ValueError(f"{out} holds a run at profile {state['profile']!r}; use another folder for {profile!r}")
    records = state.get("notebooks", {})
    for rec in records.values():
        rec["ran_now"] = False  # until this invocation runs it
    code_sha = code_fingerprint()
    selected = {p.stem for p in list_notebooks(only)}
    failure, previous = None, ""
    for nb in tqdm(list_notebooks(), desc=f"book ({profile})", unit="notebook"):
        key = notebook_key(nb, profile, code_sha, previous)
        previous = key
        if nb.stem not in selected:
            continue
        rec = records.get(nb.stem)
        if not force and rec and rec.get("key") == key and (out / f"{nb.stem}.ipynb").exists():
            log.info("%s unchanged since its run of %s: skipped", nb.stem, rec.get("finished_utc"))
            continue
        records.pop(nb.stem, None)
        atomic_write_json(state_path, {"profile": profile, "notebooks": records})
        try:
            r = execute_notebook(nb, out / f"{nb.stem}.ipynb", {"profile": profile, "run_dir": str(out)}, cwd=out)
        except NotebookFailed as exc:
            failure = {"notebook": nb.stem, "error": str(exc)}
            log.error("%s failed:\n%s", nb.stem, exc)
            break
        records[nb.stem] = {
            "key": key,
            "seconds": round(r.seconds, 1),
            "output": r.output,
            "ran_now": True,
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        atomic_write_json(state_path, {"profile": profile, "notebooks": records})
        log.info("%s done in %.1f s", nb.stem, r.seconds)
    table = all_rows(out)
    notebooks = [
        {
            "notebook": stem,
            **_claims_summary(out, stem),
            **{k: v for k, v in rec.items() if k != "key"},
            "results": [row.to_dict() for row in table if row.source == stem],
        }
        for stem, rec in sorted(records.items())
    ]
    summary = {
        "profile": profile,
        "run_dir": str(out),
        "ok": failure is None,
        "machine": machine_info(),
        "seconds_total": round(sum(n["seconds"] for n in notebooks), 1),
        "notebooks": notebooks,
        "failure": failure,
    }
    atomic_write_json(out / "summary.json", summary)
    return summary
