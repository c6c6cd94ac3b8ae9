"""The book's notebooks are its regression tests: each runs headless at ci scale and asserts its claim.

Also checks that every py:percent notebook and its paired .ipynb hold the same cells.
"""

from pathlib import Path

import jupytext
import nbformat
import pytest

from ffksm_lite.reproduce import NotebookFailed, execute_notebook, list_notebooks

NOTEBOOKS = list_notebooks()
NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"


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


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """One run folder for all notebooks, as `reproduce` uses it: later chapters reuse datasets."""
    return tmp_path_factory.mktemp("book_ci")


@pytest.mark.notebooks
@pytest.mark.parametrize("py", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_and_its_claims_hold(py, run_dir):
    try:
        execute_notebook(py, run_dir / f"{py.stem}.ipynb", {"profile": "ci", "run_dir": str(run_dir)}, cwd=run_dir)
    except NotebookFailed as exc:
        pytest.fail(str(exc), pytrace=False)


def test_the_book_toc_lists_every_notebook_in_order():
    import yaml

    toc = yaml.safe_load((NB_DIR.parent / "book" / "toc.yml").read_text())
    assert [c["file"] for c in toc["chapters"]] == [p.stem for p in NOTEBOOKS]


@pytest.mark.notebooks
def test_the_html_book_builds_from_the_ci_run(run_dir, tmp_path):
    """After every chapter ran at ci: each chapter has its page, every figure a page shows exists,
    and nothing is fetched from the network when the book is read."""
    import re

    from ffksm_lite.htmlbook import build_html_book, load_toc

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
    assert len(build.figures) >= len(chapters)  # every chapter plots
    assert "target met?" in (tmp_path / "html" / "results.html").read_text(encoding="utf-8")
