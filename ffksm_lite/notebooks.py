"""Executing the book's notebooks headless with papermill (the tests and ``reproduce`` use this).

Notebooks live in ``notebooks/`` as jupytext py:percent files (the reviewed source) paired with
.ipynb. Each has one papermill ``parameters`` cell with ``profile`` and ``run_dir``; executing
injects both, so every notebook of a run reads and writes inside one run folder.
"""

from __future__ import annotations

import logging
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm.auto import tqdm

from .io import atomic_write_json

__all__ = ["NotebookFailed", "notebooks_dir", "list_notebooks", "execute_notebook", "run_book", "save_metrics"]

log = logging.getLogger(__name__)


class NotebookFailed(RuntimeError):
    """A notebook raised; the message holds the failing cell's source and its error output."""


def notebooks_dir() -> Path:
    """The repository's ``notebooks/`` folder (the package is installed in editable mode)."""
    d = Path(__file__).resolve().parents[1] / "notebooks"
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
    env_backend = os.environ.get("MPLBACKEND")
    # The kernel inherits this: the inline backend renders figures into the notebook, headless.
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
    try:
        papermill.execute_notebook(
            str(tmp_in), str(output), parameters=parameters, cwd=str(cwd or source.parent),
            kernel_name="python3", progress_bar=False, execution_timeout=timeout_s,
        )
    except papermill.PapermillExecutionError as exc:
        raise NotebookFailed(_describe_failure(output, exc)) from None
    finally:
        tmp_in.unlink(missing_ok=True)
        if env_backend is None:
            os.environ.pop("MPLBACKEND", None)
        else:
            os.environ["MPLBACKEND"] = env_backend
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


def save_metrics(run_dir: str | Path, chapter: str, metrics: dict) -> Path:
    """Write a chapter's measured figures to ``run_dir/metrics/<chapter>.json`` (with the machine)."""
    from .machine import machine_info

    record = {"chapter": chapter, "machine": machine_info(), "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
              "metrics": metrics}
    return atomic_write_json(Path(run_dir) / "metrics" / f"{chapter}.json", record)


def run_book(profile: str, out: Path, only: list[str] | None = None) -> dict:
    """Execute every notebook at ``profile`` into ``out``; stops at the first failure."""
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    logging.getLogger("papermill").setLevel(logging.WARNING)  # its per-cell INFO lines drown the progress bar
    runs, failure = [], None
    for nb in tqdm(list_notebooks(only), desc=f"book ({profile})", unit="notebook"):
        try:
            r = execute_notebook(nb, out / f"{nb.stem}.ipynb", {"profile": profile, "run_dir": str(out)}, cwd=out)
            runs.append({"notebook": r.name, "seconds": round(r.seconds, 1), "output": r.output})
            log.info("%s done in %.1f s", nb.stem, r.seconds)
        except NotebookFailed as exc:
            failure = {"notebook": nb.stem, "error": str(exc)}
            log.error("%s failed:\n%s", nb.stem, exc)
            break
    summary = {"profile": profile, "run_dir": str(out), "ok": failure is None, "notebooks": runs, "failure": failure}
    atomic_write_json(out / "summary.json", summary)
    return summary
