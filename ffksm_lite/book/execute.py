"""Executing one chapter headless: a py:percent notebook run by papermill into an executed .ipynb,
with the environment its kernel needs (the inline backend, ``headless()``, the code and profile it
records), and a failure reported as its failing cell and traceback.

No chapter explains it; ``./dev book`` and the tests run every chapter through it.
"""

from __future__ import annotations

import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from ffksm_lite.book.chapter import CODE_SHA_ENV, HEADLESS_ENV, PROFILE_ENV

__all__ = ["NotebookFailed", "RunFolderError", "NotebookRun", "execute_notebook"]


class NotebookFailed(RuntimeError):
    """A notebook raised; the message holds the failing cell's source and its error output."""


class RunFolderError(ValueError):
    """The run folder cannot take this run (another profile, another version of the book)."""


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
            # the kernel is stopped, not asked to stop: a chapter interrupted mid-cell would
            # otherwise print the kernel's own traceback of the lost reply after the run has ended
            shutdown_kernel="immediate",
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
