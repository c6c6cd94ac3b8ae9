"""The HTML book refuses a run with an error output and marks chapters the run has not executed."""

import nbformat
import pytest

from ffksm_lite.htmlbook import BookBuildError, build_html_book


def _nb(outputs):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("# A chapter"), nbformat.v4.new_code_cell("1 + 1", outputs=outputs)]
    return nb


def test_a_chapter_with_an_error_output_is_refused_and_missing_ones_are_marked(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    nbformat.write(
        _nb([nbformat.v4.new_output("execute_result", {"text/plain": "2"}, execution_count=1)]), run / "01_data_collection.ipynb"
    )
    build = build_html_book(run, tmp_path / "html")
    assert "02_segmentation" in build.missing and "01_data_collection" not in build.missing
    assert "has not executed this chapter" in (tmp_path / "html" / "02_segmentation.html").read_text()
    assert "A chapter" in (tmp_path / "html" / "01_data_collection.html").read_text()
    nbformat.write(
        _nb([nbformat.v4.new_output("error", ename="AssertionError", evalue="claim", traceback=[])]),
        run / "01_data_collection.ipynb",
    )
    with pytest.raises(BookBuildError, match="cell 1 raised AssertionError: claim"):
        build_html_book(run, tmp_path / "html2")
    with pytest.raises(BookBuildError, match="no such run folder"):
        build_html_book(tmp_path / "nope", tmp_path / "html3")
