"""The book's notebooks are its regression tests: each runs headless at ci scale and asserts its claim.

Also checks that every py:percent notebook and its paired .ipynb hold the same cells.

Under pytest-xdist (`-n 2`, the default in pyproject.toml) the chapters run in one run folder shared
by the workers, as `reproduce` uses one: a chapter that reads another's outputs (`reads` in
book/toc.yml: the arm2 dataset of chapter 1) waits until that chapter's test has passed (its xdist
group would keep it on the same worker, but the pinned versions do not honour groups:
`_wait_for_chapters`), independent chapters run wherever a worker is free, and the HTML book is
built once every chapter's test has finished.
"""

import os
import re
import time
from pathlib import Path

import jupytext
import nbformat
import pytest

from ffksm_lite.book.reproduce import NotebookFailed, chapter_reads, execute_notebook, list_notebooks

NOTEBOOKS = list_notebooks()
NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"


def _groups() -> dict[str, str]:
    """Chapter -> its xdist group: the group of the first chapter it reads, else its own."""
    reads, group = chapter_reads(), {}
    for p in NOTEBOOKS:
        first = reads.get(p.stem, [])
        group[p.stem] = group[first[0]] if first else p.stem
    return group


GROUP = _groups()
BOOK_WAIT_S = 45 * 60  # the HTML book test waits this long for the other workers' chapters


def _cells(nb):
    return [(c.cell_type, c.source.strip()) for c in nb.cells]


def test_there_are_notebooks():
    assert [p.stem[:2] for p in NOTEBOOKS] == sorted(p.stem[:2] for p in NOTEBOOKS) and len(NOTEBOOKS) >= 2


@pytest.mark.parametrize("py", NOTEBOOKS, ids=lambda p: p.stem)
def test_pairs_are_in_sync(py):
    ipynb = py.with_suffix(".ipynb")
    assert ipynb.exists(), f"{py.name} has no paired {ipynb.name}: run `jupytext --sync {py}`"
    assert _cells(jupytext.read(py)) == _cells(nbformat.read(ipynb, as_version=4)), (
        f"{py.name} and {ipynb.name} differ: run `jupytext --sync notebooks/{py.name}`"
    )


def test_no_unpaired_ipynb():
    lonely = [p.name for p in NB_DIR.glob("*.ipynb") if not p.with_suffix(".py").exists()]
    assert not lonely, f"notebooks without a .py source: {lonely}"


@pytest.mark.parametrize("py", NOTEBOOKS, ids=lambda p: p.stem)
def test_parameters_cell(py):
    nb = jupytext.read(py)
    tagged = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(tagged) == 1, f"{py.name} needs exactly one cell tagged 'parameters'"
    assert 'profile = "book"' in tagged[0].source and "run_dir" in tagged[0].source


@pytest.mark.parametrize("py", NOTEBOOKS, ids=lambda p: p.stem)
def test_every_chapter_ends_with_exercises_with_hints_and_one_that_runs(py):
    cells = jupytext.read(py).cells
    starts = [k for k, c in enumerate(cells) if c.cell_type == "markdown" and c.source.lstrip().startswith("## Exercises")]
    assert starts, f"{py.name} has no '## Exercises' section"
    section = cells[starts[-1] :]
    items = re.findall(r"^\d+\. \*\*", section[0].source, re.M)
    assert 2 <= len(items) <= 3, f"{py.name}: {len(items)} exercises; a chapter sets two or three"
    assert section[0].source.count("*Hint:*") >= len(items), f"{py.name}: every exercise needs a hint"
    assert any(c.cell_type == "code" and c.source.strip() for c in section[1:]), (
        f"{py.name}: at least one exercise runs (a code cell after the exercises, executed with the chapter)"
    )


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory):
    """One run folder for all notebooks, as `reproduce` uses it: later chapters reuse datasets. Under
    xdist, the folder beside the workers' own temporary folders, which every worker of the run shares."""
    base = tmp_path_factory.getbasetemp()
    folder = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "book_ci"
    (folder / ".tests").mkdir(parents=True, exist_ok=True)
    return folder


@pytest.mark.notebooks
@pytest.mark.parametrize(
    "py", [pytest.param(p, marks=pytest.mark.xdist_group(GROUP[p.stem])) for p in NOTEBOOKS], ids=lambda p: p.stem
)
def test_notebook_runs_and_its_claims_hold(py, run_dir, request):
    done = run_dir / ".tests" / py.stem
    selected = _selected_chapters(request)
    _wait_for_chapters(run_dir, [r for r in chapter_reads().get(py.stem, []) if r in selected])
    try:
        execute_notebook(py, run_dir / f"{py.stem}.ipynb", {"profile": "ci", "run_dir": str(run_dir)}, cwd=run_dir)
    except NotebookFailed as exc:
        done.with_suffix(".failed").touch()
        pytest.fail(str(exc), pytrace=False)
    except BaseException:
        done.with_suffix(".failed").touch()
        raise
    done.with_suffix(".passed").touch()


def _selected_chapters(request) -> set[str]:
    """The chapters whose notebook test this pytest session runs."""
    return {
        item.callspec.params["py"].stem
        for item in request.session.items
        if getattr(item, "originalname", "") == "test_notebook_runs_and_its_claims_hold"
    }


def _wait_for_chapters(run_dir: Path, stems: list[str]) -> None:
    """Until the tests of the chapters ``stems`` have passed; skips if one failed (its own test says why).

    A chapter waits for the chapters it reads (chapter 3 for chapter 1's dataset) whichever
    worker runs them: pytest-xdist 3.8's ``loadgroup`` does not keep an ``xdist_group`` on one
    worker under pytest 9.2, both pinned (it still writes the node id pytest 9.2 no longer reads:
    pytest-dev/pytest-xdist#1386). In one CI run a group's tests ran on both workers and
    chapter 3 found chapter 1 still collecting its dataset. A worker runs its tests
    in collection order, and a chapter reads only chapters before it, so the wait cannot be on a
    test queued behind it."""
    deadline = time.monotonic() + BOOK_WAIT_S
    while True:
        failed = [s for s in stems if (run_dir / ".tests" / f"{s}.failed").exists()]
        if failed:
            pytest.skip(f"chapters this test needs failed (their own tests say why): {', '.join(failed)}")
        waiting = [s for s in stems if not (run_dir / ".tests" / f"{s}.passed").exists()]
        if not waiting:
            return
        if time.monotonic() > deadline:
            pytest.fail(f"chapters still not finished after {BOOK_WAIT_S} s: {', '.join(waiting)} (did pytest select them?)")
        time.sleep(2)


def test_the_book_toc_lists_every_notebook_in_order():
    import yaml

    toc = yaml.safe_load((NB_DIR.parent / "book" / "toc.yml").read_text())
    assert [c["file"] for c in toc["chapters"]] == [p.stem for p in NOTEBOOKS]


@pytest.mark.notebooks
@pytest.mark.xdist_group(GROUP[NOTEBOOKS[0].stem])
def test_the_html_book_builds_from_the_ci_run(run_dir, tmp_path, request):
    """After every chapter ran at ci: each chapter has its page, every figure a page shows exists
    and has its caption as alternative text, no equation is left in TeX, each chapter's results rows
    link to their cells, and nothing is fetched from the network when the book is read."""
    import re

    from bs4 import BeautifulSoup

    from ffksm_lite.book.htmlbook import build_html_book, load_toc
    from ffksm_lite.book.texmath import has_tex

    if _selected_chapters(request) != {p.stem for p in NOTEBOOKS}:
        pytest.skip("the book is built only in a run that executes every chapter")
    _wait_for_chapters(run_dir, [p.stem for p in NOTEBOOKS])
    build = build_html_book(run_dir, tmp_path / "html")
    assert not build.missing, f"chapters the ci run did not execute: {build.missing}"
    chapters = [c["file"] for c in load_toc()["chapters"]]
    assert chapters == [p.stem for p in NOTEBOOKS]
    for stem in ["index", *chapters, "results"]:
        page = tmp_path / "html" / f"{stem}.html"
        assert page.exists(), stem
        text = page.read_text(encoding="utf-8")
        assert not re.search(r"<(script|link|img)[^>]+(src|href)=\"https?://", text), (
            f"{stem}.html loads something from the network"
        )
        for src in re.findall(r"<img[^>]+src=\"([^\"]+)\"", text):
            assert src.startswith("data:") or (tmp_path / "html" / src).exists(), f"{stem}.html shows a missing figure {src}"
        soup = BeautifulSoup(text, "html.parser")
        for img in soup.find_all("img"):
            assert img.get("alt", "").startswith("Figure"), f"{stem}.html: a figure without its caption as alternative text"
        for div in soup.select(".jp-RenderedMarkdown"):
            for el in div.find_all(["math", "code", "pre"]):
                el.decompose()
            assert not has_tex(div.get_text()), f"{stem}.html still shows TeX: {div.get_text()[:300]}"
    assert not build.uncaptioned, f"figures without a caption cell after them: {build.uncaptioned}"
    assert len(build.figures) >= len(chapters)  # every chapter plots
    results = (tmp_path / "html" / "results.html").read_text(encoding="utf-8")
    assert "target met?" in results
    linked = set(re.findall(r'<a href="(\d\d_\w+)\.html#cell-id=', results))
    assert linked == set(chapters), f"chapters whose results rows do not link to a cell: {set(chapters) - linked}"
