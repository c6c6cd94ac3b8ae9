"""The HTML book, built offline from a run folder's executed notebooks.

``python -m ffksm_lite book`` (after ``reproduce``) writes ``book/_build/html``: an introduction
(``book/intro.md``), one page per chapter in ``book/toc.yml``'s order (nbconvert's lab template,
the figures extracted into ``_images/`` beside the pages), the book's own pages (``pages`` in
the toc: decisions, measurements, the command line, the package, from ``book/<page>.md``), a
results page (the table of :mod:`ffksm_lite.book.results`, for that run, each row linked to the
cell that checked its claim) and a search page (:mod:`ffksm_lite.book.htmlsearch`). Every page has
a sidebar with every chapter and page, a search box, and previous and next links.
Nothing is fetched at build or reading time: the template's CDN scripts (require.js, MathJax,
mermaid, the widget embedder) are left out, and the chapters' equations are rendered at build
time to MathML (:mod:`ffksm_lite.book.texmath`), which browsers show without a script; widget outputs
(progress bars, the viewer's sliders) are left out too (the viewer's static figure stays).

A figure's alternative text is its caption: the Markdown cell right after the cell that drew it,
starting ``**Figure``, kept on the page below the figure. A figure without one is reported
(:attr:`BookBuild.uncaptioned`).

A chapter whose executed notebook holds an error output is refused (the book shows only runs
whose asserted floors held); a chapter the run has not executed gets a page saying so.

No chapter explains it; the book's pages on decisions and measurements describe it.
"""

from __future__ import annotations

import html
import json
import logging
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from ffksm_lite.files import atomic_write_text
from ffksm_lite.paths import repository_root

__all__ = ["BookBuildError", "BookBuild", "CAPTION_START", "load_toc", "claim_cells", "build_html_book", "latest_run"]

log = logging.getLogger(__name__)


class BookBuildError(RuntimeError):
    """The book cannot be built from this run (an error output in a chapter, no toc, ...)."""


@dataclass
class BookBuild:
    out_dir: Path
    pages: list[Path] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)  # chapters the run has not executed
    uncaptioned: list[str] = field(default_factory=list)  # "<chapter> cell <k>": figures without a caption


def load_toc(root: Path | None = None) -> dict:
    root = root or repository_root()
    import yaml

    path = root / "book" / "toc.yml"
    try:
        toc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise BookBuildError(f"{path}: cannot read the table of contents ({exc})") from exc
    if not isinstance(toc, dict) or not isinstance(toc.get("chapters"), list) or not all("file" in c for c in toc["chapters"]):
        raise BookBuildError(f"{path}: needs a title and a list of chapters, each with a file")
    return toc


def latest_run(root: Path | None = None) -> Path:
    """The run folder under ``runs/`` whose ``summary.json`` is newest."""
    root = root or repository_root()
    summaries = sorted((root / "runs").glob("*/summary.json"), key=lambda p: p.stat().st_mtime)
    if not summaries:
        raise BookBuildError(f"no run folder with a summary.json under {root / 'runs'}: run `./dev book` first")
    return summaries[-1].parent


_EXTERNAL_SCRIPT = re.compile(r"<script[^>]*\bsrc=\"https?://[^\"]*\"[^>]*>\s*</script>", re.S)
_MODULE_SCRIPT = re.compile(r"<script type=\"module\">.*?</script>", re.S)
_WIDGET_LOADER = re.compile(r"<script>\s*\(function\(\) \{\s*function addWidgetsRenderer\(\).*?</script>", re.S)
_MATHJAX_CONFIG = re.compile(r"<!-- Load mathjax -->.*?<!-- End of mathjax configuration -->", re.S)
_BODY = re.compile(r"<body[^>]*>")

_CSS = """
body { margin-left: 260px !important; }
.ffksm-side { position: fixed; top: 0; left: 0; bottom: 0; width: 240px; overflow-y: auto; z-index: 10; background: #1f2933;
  color: #e4e7eb; padding: 1em 0.8em; font: 14px/1.45 system-ui, sans-serif; box-sizing: border-box; }
.ffksm-side a { color: #e4e7eb; text-decoration: none; display: block; padding: 0.15em 0.3em; border-radius: 3px; }
.ffksm-side a.current { background: #3e4c59; font-weight: bold; }
.ffksm-side h4 { margin: 1em 0 0.3em; font-size: 11px; text-transform: uppercase; letter-spacing: 0.06em; color: #9aa5b1; }
.ffksm-side input { width: 100%; box-sizing: border-box; margin-bottom: 0.5em; }
.ffksm-pager { font: 15px system-ui, sans-serif; display: flex; justify-content: space-between; max-width: 1100px;
  margin: 2em auto; padding: 0 1em; }
.ffksm-page { max-width: 1100px; margin: 1.5em auto; padding: 0 1em; font: 16px/1.55 system-ui, sans-serif; }
.ffksm-page table { border-collapse: collapse; font-size: 13px; } .ffksm-page td, .ffksm-page th { border: 1px solid #cbd2d9; padding: 3px 6px; vertical-align: top; }
.ffksm-page th { background: #f0f4f8; } .ffksm-page td:last-child { word-break: break-word; font-size: 12px; }
.ffksm-page pre { background: #f5f7fa; padding: 0.6em; overflow-x: auto; }
"""


def _nav(pages: list[tuple[str, str, str]], current: str) -> str:
    """The sidebar: a search box, then every page (href, title, group) under its group's heading."""
    out, last = ['<form action="search.html"><input name="q" type="search" placeholder="Search the book"></form>'], None
    for href, title, group in pages:
        if group != last:
            out.append(f"<h4>{html.escape(group)}</h4>" if group else "")
            last = group
        out.append(f'<a href="{href}"{" class=current" if href == current else ""}>{html.escape(title)}</a>')
    return f'<nav class="ffksm-side">{"".join(out)}</nav>'


def _pager(pages: list[tuple[str, str, str]], current: str) -> str:
    i = [h for h, _, _ in pages].index(current)
    prev = f'<a href="{pages[i - 1][0]}">&larr; {html.escape(pages[i - 1][1])}</a>' if i > 0 else "<span></span>"
    nxt = f'<a href="{pages[i + 1][0]}">{html.escape(pages[i + 1][1])} &rarr;</a>' if i + 1 < len(pages) else "<span></span>"
    return f'<div class="ffksm-pager">{prev}{nxt}</div>'


def _standalone(title: str, body: str, pages, current: str) -> str:
    return (
        f'<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f'<style>{_CSS}</style></head><body>{_nav(pages, current)}<main class="ffksm-page">{body}</main>'
        f"{_pager(pages, current)}</body></html>\n"
    )


def _markdown(text: str) -> str:
    import mistune

    return mistune.create_markdown(escape=False, plugins=["table"])(text)


def _inline(markdown: str) -> str:
    """One table cell's Markdown (bold, code) as inline HTML."""
    return re.sub(r"^<p>|</p>\s*$", "", _markdown(markdown.replace("\\|", "|")).strip())


def _results_table(run_dir: Path, cells_by_chapter: dict[str, dict[str, str]]) -> str:
    """The results table; a row from a chapter links to the cell that checked its claim (to the
    chapter's page where no cell names it)."""
    from ffksm_lite.book.results import HEADER, all_rows

    rows = all_rows(run_dir)
    if not rows:
        return "<p>No results yet: run <code>./dev book</code> and the benchmarks.</p>"
    head = "".join(f"<th>{html.escape(h)}</th>" for h in HEADER)
    body = []
    for row in rows:
        cells = [_inline(c) for c in row.cells()]
        if row.source in cells_by_chapter:
            cell_id = cells_by_chapter[row.source].get(row.claim)
            anchor = f"#cell-id={html.escape(cell_id)}" if cell_id else ""
            cells[-1] = f'<a href="{row.source}.html{anchor}">{html.escape(row.source)}{", the cell" if cell_id else ""}</a>'
        body.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _error_outputs(nb) -> list[str]:
    return [
        f"cell {k} raised {o.get('ename')}: {o.get('evalue')}"
        for k, c in enumerate(nb.cells)
        if c.cell_type == "code"
        for o in c.get("outputs", [])
        if o.get("output_type") == "error"
    ]


def _note_parameters(nb) -> None:
    """papermill's injected cell (absolute paths of the machine that ran it) becomes a one-line note
    of the profile the chapter ran at; the notebook's own parameters cell stays as a reader sees it."""
    for k, c in enumerate(nb.cells):
        if "injected-parameters" in c.metadata.get("tags", []):
            profile = re.search(r"profile\s*=\s*['\"]([^'\"]+)", c.source)
            nb.cells[k] = nbformat_markdown(f"*Executed at profile `{profile.group(1) if profile else '?'}`.*")


def nbformat_markdown(text: str):
    import nbformat

    return nbformat.v4.new_markdown_cell(text)


def _static_widgets(nb) -> None:
    """Widget outputs (progress bars, the viewer's sliders) are left out: their renderer is on a CDN,
    and their static text is only the widget's first state (a progress bar at 0%)."""
    nb.metadata.pop("widgets", None)
    for c in nb.cells:
        if "outputs" in c:
            c.outputs = [o for o in c.outputs if "application/vnd.jupyter.widget-view+json" not in o.get("data", {})]


_IMAGE_TYPES = ("image/png", "image/jpeg", "image/svg+xml")
CAPTION_START = "**Figure"


def _plain(markdown: str) -> str:
    """A caption as alternative text: one line, without Markdown emphasis, code marks or TeX dollars."""
    text = re.sub(r"\*\*|__|`|\$", "", markdown)
    text = re.sub(r"(?<!\w)[*_]|[*_](?!\w)", "", text)
    return " ".join(text.split())


def _captions(nb) -> tuple[dict[int, str], list[int]]:
    """Cell index -> caption of every code cell that draws a figure, and the cells drawing one without."""
    captions, missing = {}, []
    for k, c in enumerate(nb.cells):
        if c.cell_type != "code" or not any(t in o.get("data", {}) for o in c.get("outputs", []) for t in _IMAGE_TYPES):
            continue
        after = nb.cells[k + 1] if k + 1 < len(nb.cells) else None
        if after is not None and after.cell_type == "markdown" and after.source.lstrip().startswith(CAPTION_START):
            captions[k] = _plain(after.source)
        else:
            missing.append(k)
    return captions, missing


def _ensure_cell_ids(nb) -> None:
    """Every cell gets an id (nbformat 4.5's), the anchor a results row links to; a notebook written
    before ids existed gets ``cell<k>``."""
    nb.nbformat_minor = max(nb.get("nbformat_minor", 0), 5)
    for k, c in enumerate(nb.cells):
        if not c.get("id"):
            c.id = f"cell{k}"


def _render_math(nb, stem: str) -> None:
    from ffksm_lite.book.texmath import TexError, markdown_tex_to_mathml

    for k, c in enumerate(nb.cells):
        if c.cell_type == "markdown":
            try:
                c.source = markdown_tex_to_mathml(c.source, where=f"{stem} cell {k}")
            except TexError as exc:
                raise BookBuildError(str(exc)) from None


def claim_cells(nb) -> dict[str, str]:
    """Claim id -> the id of the first code cell that checks it (``claims.check("<id>", ...)``)."""
    out = {}
    for c in nb.cells:
        if c.cell_type == "code" and c.get("id"):
            for claim_id in re.findall(r"\.check\(\s*[\"']([A-Za-z0-9_]+)[\"']", c.source):
                out.setdefault(claim_id, c.id)
    return out


class _DropMissingAlt(logging.Filter):
    """nbconvert warns of images without alternative text before the book gives them theirs."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "Alternative text is missing" not in record.getMessage()


def _set_alt(body: str, stem: str, captions: dict[int, str]) -> str:
    from bs4 import BeautifulSoup

    soup = BeautifulSoup(body, features="html.parser")
    for img in soup.find_all("img"):
        m = re.search(rf"_images/{re.escape(stem)}/{re.escape(stem)}_(\d+)_\d+\.\w+$", img.get("src", ""))
        if m and int(m.group(1)) in captions:
            img["alt"] = captions[int(m.group(1))]
    return str(soup)


def _chapter_html(nb, stem: str, title: str, pages, current: str) -> tuple[str, dict[str, bytes], list[int]]:
    from nbconvert import HTMLExporter
    from nbconvert.preprocessors import ExtractOutputPreprocessor
    from traitlets.config import Config

    cfg = Config()
    cfg.ExtractOutputPreprocessor.output_filename_template = "{unique_key}_{cell_index}_{index}{extension}"
    exporter = HTMLExporter(template_name="lab", config=cfg)
    exporter.register_preprocessor(ExtractOutputPreprocessor(config=cfg), enabled=True)
    if not any(isinstance(f, _DropMissingAlt) for f in exporter.log.filters):  # its logger is shared
        exporter.log.addFilter(_DropMissingAlt())
    _static_widgets(nb)
    _note_parameters(nb)
    captions, uncaptioned = _captions(nb)
    _render_math(nb, stem)
    body, res = exporter.from_notebook_node(
        nb, resources={"output_files_dir": f"_images/{stem}", "unique_key": stem, "metadata": {"name": title}}
    )
    for pattern in (_EXTERNAL_SCRIPT, _MODULE_SCRIPT, _WIDGET_LOADER, _MATHJAX_CONFIG):
        body = pattern.sub("", body)
    body = _set_alt(body, stem, captions)
    body = _BODY.sub(lambda m: f"{m.group(0)}<style>{_CSS}</style>{_nav(pages, current)}", body, count=1)
    body = body.replace("</body>", f"{_pager(pages, current)}</body>", 1)
    return body, res.get("outputs", {}), uncaptioned


def _run_line(run_dir: Path) -> str:
    """A sentence on how long the run took and on what machine (its summary.json), or "" for a run
    folder without a readable one."""
    from ffksm_lite.book.hardware import describe_speed
    from ffksm_lite.book.runtimes import USED_FOLDER, book_minutes

    try:
        summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
        minutes, what = book_minutes(summary)
        machine, jobs = summary.get("machine") or {}, summary.get("jobs") or 1
        speed = describe_speed(summary.get("speed"))
        where = f"{machine.get('cpu', 'an unrecorded CPU')}{f' ({speed})' if speed else ''}, {machine.get('cores', '?')} cores"
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return ""
    if what == "wall clock":  # one invocation ran every chapter: one machine
        lanes = f" in {jobs} lanes" if jobs > 1 else ""
        return html.escape(
            f" Its {summary.get('profile', '?')} profile took {minutes:.1f} min (wall clock{lanes}) on {where}: "
            "the timings in the chapters are that machine's."
        )
    if what == USED_FOLDER:
        return html.escape(
            f" Its {summary.get('profile', '?')} profile's last run took {minutes:.1f} min on the {what}, on {where}."
        )
    return html.escape(
        f" Its chapters' own times at the {summary.get('profile', '?')} profile add up to {minutes:.1f} min; some ran "
        f"in earlier invocations, perhaps on other machines (the last ran on {where})."
    )


def _read_notebooks(run_dir: Path, chapters: list[dict]) -> dict:
    """The run's executed chapters by name; a chapter with an error output is refused."""
    import nbformat

    notebooks = {}
    for c in chapters:
        p = run_dir / f"{c['file']}.ipynb"
        if p.exists():
            nb = nbformat.read(p, as_version=4)
            errors = _error_outputs(nb)
            if errors:
                raise BookBuildError(f"{p}: {'; '.join(errors)}: the book is built only from runs whose cells all succeeded")
            _ensure_cell_ids(nb)
            notebooks[c["file"]] = nb
    return notebooks


_MD_LINK = re.compile(r"\]\(([a-z_]+)\.md(#[^)]*)?\)")
_BLOCK = re.compile(r"<!-- ([a-z_]+):begin -->\n.*?<!-- \1:end -->", re.S)


def _page_markdown(root: Path, name: str) -> str:
    """A book page's Markdown with its links to other pages pointing at their HTML."""
    path = root / "book" / f"{name}.md"
    text = path.read_text(encoding="utf-8") if path.exists() else f"# {name}\n\n(no {path})"
    return _MD_LINK.sub(lambda m: f"]({m.group(1)}.html{m.group(2) or ''})", text)


def _intro_html(root: Path, toc: dict, pages, run_dir: Path) -> str:
    intro = root / "book" / "intro.md"
    out = (
        _markdown(_page_markdown(root, "intro")) if intro.exists() else f"<h1>{html.escape(toc.get('title', 'ffksm-book'))}</h1>"
    )
    chapters = [(h, t) for h, t, g in pages if g == "Chapters"]
    out += "<h2>Chapters</h2><ol>" + "".join(f'<li><a href="{h}">{html.escape(t)}</a></li>' for h, t in chapters) + "</ol>"
    return out + f"<p>Built from the run folder <code>{html.escape(str(run_dir))}</code>.{_run_line(run_dir)}</p>"


def _results_html(root: Path, run_dir: Path, notebooks: dict) -> str:
    """The results page: ``book/results.md``'s prose, and the table of the run being built."""
    prose = _BLOCK.sub("", _page_markdown(root, "results"))
    return _markdown(prose) + _results_table(run_dir, {stem: claim_cells(nb) for stem, nb in notebooks.items()})


def _write_chapter(tmp: Path, out: Path, c: dict, notebooks: dict, pages, run_dir: Path, build: BookBuild) -> str:
    """Write one chapter's page (and its figures); returns the page's HTML."""
    stem, href = c["file"], f"{c['file']}.html"
    if stem in notebooks:
        page, figures, uncaptioned = _chapter_html(notebooks[stem], stem, c.get("title", stem), pages, href)
        build.uncaptioned += [f"{stem} cell {k}" for k in uncaptioned]
        for name, data in figures.items():
            path = tmp / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
            build.figures.append(out / name)
    else:
        build.missing.append(stem)
        page = _standalone(
            c.get("title", stem),
            f"<h1>{html.escape(c.get('title', stem))}</h1><p>This run ({html.escape(str(run_dir))}) "
            "has not executed this chapter: run <code>./dev book</code>.</p>",
            pages,
            href,
        )
    atomic_write_text(tmp / href, page)
    return page


def build_html_book(run_dir: str | Path, out_dir: str | Path | None = None, root: Path | None = None) -> BookBuild:
    """Build the HTML book from ``run_dir``'s executed notebooks into ``out_dir`` (default book/_build/html)."""
    from ffksm_lite.book.htmlsearch import SEARCH_PAGE, index_script, plain_text

    root = root or repository_root()
    run_dir = Path(run_dir)
    out = Path(out_dir) if out_dir else root / "book" / "_build" / "html"
    if not run_dir.is_dir():
        raise BookBuildError(f"{run_dir}: no such run folder")
    toc = load_toc(root)
    chapters, book_pages = toc["chapters"], toc.get("pages", [{"file": "results", "title": "Results"}])
    notebooks = _read_notebooks(run_dir, chapters)
    pages = (
        [("index.html", "Introduction", "")]
        + [(f"{c['file']}.html", c.get("title", c["file"]), "Chapters") for c in chapters]
        + [(f"{q['file']}.html", q.get("title", q["file"]), "The book") for q in book_pages]
        + [("search.html", "Search", "The book")]
    )
    tmp = out.with_name(out.name + ".part")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    build, written = BookBuild(out), {}
    written["index.html"] = _standalone(
        toc.get("title", "ffksm-book"), _intro_html(root, toc, pages, run_dir), pages, "index.html"
    )
    for c in chapters:
        written[f"{c['file']}.html"] = _write_chapter(tmp, out, c, notebooks, pages, run_dir, build)
    for q in book_pages:
        body = _results_html(root, run_dir, notebooks) if q["file"] == "results" else _markdown(_page_markdown(root, q["file"]))
        written[f"{q['file']}.html"] = _standalone(q.get("title", q["file"]), body, pages, f"{q['file']}.html")
    written["search.html"] = _standalone("Search", SEARCH_PAGE, pages, "search.html")
    for href, page in written.items():
        if not (tmp / href).exists():
            atomic_write_text(tmp / href, page)
    titles = {h: t for h, t, _ in pages}
    entries = [{"href": h, "title": titles[h], "text": plain_text(page)} for h, page in written.items() if h != "search.html"]
    atomic_write_text(tmp / "search_index.js", index_script(entries))
    shutil.rmtree(out, ignore_errors=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp.replace(out)
    build.pages = [out / h for h, _, _ in pages]
    if build.missing:
        log.warning("the run has not executed %s: their pages say so", ", ".join(build.missing))
    if build.uncaptioned:
        log.warning(
            "figures without a caption (a Markdown cell after them starting %s): %s", CAPTION_START, ", ".join(build.uncaptioned)
        )
    return build
