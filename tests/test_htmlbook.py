"""The HTML book refuses a run with an error output and marks chapters the run has not executed."""

import nbformat
import pytest

from ffksm_lite.book.htmlbook import BookBuildError, build_html_book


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


def test_the_introduction_says_how_long_the_run_took_and_on_what_machine(tmp_path):
    import json

    run = tmp_path / "run"
    run.mkdir()
    nbformat.write(_nb([]), run / "01_data_collection.ipynb")
    build_html_book(run, tmp_path / "html")
    assert "took" not in (tmp_path / "html" / "index.html").read_text()  # no summary.json: nothing said
    speed = {"cpu": {"family": 23, "model": 1, "mhz": 1996, "units": ["avx2"]}, "gemm_gflops_by_threads": {"1": 28.6}}
    notebooks = [{"notebook": "01_data_collection", "seconds": 120.0, "ran_now": True}]
    summary = {"profile": "ci", "machine": {"cpu": "AMD EPYC", "cores": 2}, "speed": speed, "wall_seconds": 90.0, "jobs": 2}
    (run / "summary.json").write_text(json.dumps({**summary, "notebooks": notebooks}))
    build_html_book(run, tmp_path / "html")
    intro = (tmp_path / "html" / "index.html").read_text()
    assert "Its ci profile took 1.5 min (wall clock in 2 lanes) on AMD EPYC (family 23 model 1, 2.0 GHz, avx2; " in intro
    assert "the timings in the chapters are that machine&#x27;s." in intro
    notebooks[0]["ran_now"] = False  # run by an earlier invocation: the chapters' sum, not this one's wall clock
    (run / "summary.json").write_text(json.dumps({**summary, "notebooks": notebooks}))
    build_html_book(run, tmp_path / "html")
    intro = (tmp_path / "html" / "index.html").read_text()
    assert "add up to 2.0 min; some ran in earlier invocations" in intro and "the last ran on AMD EPYC" in intro
    (run / "summary.json").write_text(json.dumps({**summary, "machine": None, "speed": [1], "notebooks": notebooks}))
    build_html_book(run, tmp_path / "html")  # a malformed summary.json is not the book's to refuse: nothing said
    assert "add up to" not in (tmp_path / "html" / "index.html").read_text()


PNG = "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNk+M9QDwADhgGAWjR9awAAAABJRU5ErkJggg=="


def _chapter_with_math_figures_and_a_claim():
    nb = nbformat.v4.new_notebook()
    image = nbformat.v4.new_output("display_data", {"image/png": PNG, "text/plain": "<Figure>"})
    nb.cells = [
        nbformat.v4.new_markdown_cell("# A chapter\n\nThe density $\\sigma = 1 - e^{-\\mathrm{ReLU}(B)}$,\n\n$$X' = R^\\top X$$"),
        nbformat.v4.new_code_cell("plot()", outputs=[image]),
        nbformat.v4.new_markdown_cell("**Figure 1.** The *true* body of three poses, $A_2 = 40$ degrees."),
        nbformat.v4.new_code_cell("plot_again()", outputs=[image]),
        nbformat.v4.new_code_cell('claims.check(\n    "camera_centre_error", 0.0)'),
    ]
    for c in nb.cells:  # as a notebook written before nbformat 4.5 ids
        c.pop("id", None)
    nb.nbformat_minor = 4
    return nb


def test_equations_become_mathml_figures_get_their_captions_as_alt_and_rows_link_to_their_cell(tmp_path):
    import json

    from bs4 import BeautifulSoup

    from ffksm_lite.book.texmath import has_tex

    run = tmp_path / "run"
    (run / "metrics").mkdir(parents=True)
    nbformat.write(_chapter_with_math_figures_and_a_claim(), run / "01_data_collection.ipynb")
    (run / "metrics" / "01_data_collection.json").write_text(
        json.dumps(
            {
                "chapter": "01_data_collection",
                "machine": {"cpu": "test cpu"},
                "date_utc": "2026-12-18T00:00:00Z",
                "code": {"modules": {}},
                "metrics": {"profile": "ci"},
                "claims": [{"claim": "camera_centre_error", "value": 0.0, "label": "", "scale": "ci"}],
            }
        )
    )
    build = build_html_book(run, tmp_path / "html")
    assert build.uncaptioned == ["01_data_collection cell 3"]
    page = (tmp_path / "html" / "01_data_collection.html").read_text(encoding="utf-8")
    soup = BeautifulSoup(page, "html.parser")
    markdown = soup.select(".jp-RenderedMarkdown")
    assert len(soup.find_all("math")) == 3 and soup.find("math", attrs={"display": "block"}) is not None
    for div in markdown:
        for el in div.find_all(["math", "code", "pre"]):
            el.decompose()
        assert not has_tex(div.get_text()), div.get_text()
    alts = [img.get("alt") for img in soup.find_all("img")]
    assert alts[0] == "Figure 1. The true body of three poses, A_2 = 40 degrees."
    assert alts[1] == "No description has been provided for this image"  # nbconvert's, reported in build.uncaptioned
    assert 'id="cell-id=cell4"' in page
    results = (tmp_path / "html" / "results.html").read_text(encoding="utf-8")
    assert '<a href="01_data_collection.html#cell-id=cell4">01_data_collection, the cell</a>' in results


def test_an_equation_the_builder_cannot_render_names_the_chapter_and_cell(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    nb = _chapter_with_math_figures_and_a_claim()
    nb.cells[2].source = "**Figure 1.** broken $x^$"
    nbformat.write(nb, run / "01_data_collection.ipynb")
    with pytest.raises(BookBuildError, match=r"01_data_collection cell 2: cannot render the equation 'x\^'"):
        build_html_book(run, tmp_path / "html")


def test_every_page_has_the_sidebar_and_the_pager_and_the_search_finds_a_chapter_by_its_words(tmp_path):
    import json
    import re

    from ffksm_lite.book.htmlbook import load_toc

    run = tmp_path / "run"
    run.mkdir()
    nb = _nb([])
    nb.cells[0] = nbformat.v4.new_markdown_cell("# 6. Following a spiral\n\nThe paper's spiral, by gradient IK.")
    nbformat.write(nb, run / "06_ik_spiral.ipynb")
    build = build_html_book(run, tmp_path / "html")
    toc = load_toc()
    hrefs = ["index.html"] + [f"{c['file']}.html" for c in toc["chapters"]] + [f"{q['file']}.html" for q in toc["pages"]]
    assert [p.name for p in build.pages] == [*hrefs, "search.html"]
    for page in build.pages:
        text = page.read_text()
        assert text.count('class="ffksm-side"') == 1, f"{page.name}: no sidebar"
        assert all(f'href="{h}"' in text for h in hrefs), f"{page.name}: its sidebar misses a page"
        assert 'action="search.html"' in text and "ffksm-pager" in text
    decisions = (tmp_path / "html" / "decisions.html").read_text()
    assert "Decisions and known limits" in decisions and 'href="results.html"' in decisions  # .md links become .html
    index = json.loads(re.sub(r"^window\.FFKSM_SEARCH = |;\s*$", "", (tmp_path / "html" / "search_index.js").read_text()))
    by_href = {e["href"]: e for e in index}
    assert "gradient IK" in by_href["06_ik_spiral.html"]["text"]
    assert "gradient IK" not in by_href["01_data_collection.html"]["text"]  # the sidebar's titles are not a page's words
    assert "<script" not in by_href["index.html"]["text"] and "search.html" not in by_href
    assert '<script src="search_index.js"></script>' in (tmp_path / "html" / "search.html").read_text()
