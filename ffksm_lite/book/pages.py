"""The generated blocks of the README and the book's own pages: no measured figure is typed by hand.

A page marks a block ``<!-- NAME:begin -->`` ... ``<!-- NAME:end -->``; :func:`update` rewrites
every block of ``README.md`` and ``book/*.md`` from the recorded results, and with ``check=True``
only says which files differ (``tests/test_pages.py`` fails on any). The blocks:

* ``headline`` (README): the shipped models and each chapter's main claim (``headline`` and each
  chapter's ``claim`` in ``book/toc.yml``): the paper's figure, the target, the book's figure and
  whether it meets the target;
* ``times`` (README): how long the book's two commands take, the sentences the benchmarks' records
  of a book run and a CI run carry (``headline``);
* ``results`` (``book/results.md``): the full results table (:mod:`ffksm_lite.book.results`);
* ``measurements`` (``book/measurements.md``): every table the benchmarks' records carry;
* ``cli`` (``book/cli.md``): every verb of the command line and its options, from the parser (its
  renderer lives with the command line, :func:`ffksm_lite.cli.reference.generated_blocks`, which
  adds it to these);
* ``package`` (``book/package.md``): every layer and module of the package, from their docstrings.

The book's published run is recorded in ``book/results/<profile>/`` (the chapters' metrics and the
run's summary, copied by :func:`record_run`, ``python -m ffksm_lite pages --record runs/book``):
the results the README and the pages show, which a clean clone regenerates to the byte.

No chapter explains it; the book's pages are its output.
"""

from __future__ import annotations

import ast
import re
import shutil
from pathlib import Path

from ffksm_lite.files import atomic_write_text, read_json
from ffksm_lite.paths import book_dir, measurements_dir, repository_root

__all__ = ["BLOCKS", "recorded_run", "record_run", "render", "update"]

_MARK = re.compile(r"(<!-- ([a-z_]+):begin -->\n)(.*?)(<!-- \2:end -->)", re.S)


def recorded_run(root: Path | None = None, profile: str = "book") -> Path:
    """The folder of the book's recorded run at ``profile``: ``book/results/<profile>``."""
    return book_dir(root) / "results" / profile


def _figure_png(executed: Path, caption: str) -> bytes | None:
    """The first PNG drawn by the cell whose caption (the Markdown cell after it) starts ``**<caption>``."""
    import base64

    import nbformat

    cells = nbformat.read(executed, as_version=4).cells
    for k, c in enumerate(cells[:-1]):
        after = cells[k + 1]
        if c.cell_type == "code" and after.cell_type == "markdown" and after.source.lstrip().startswith(f"**{caption}"):
            for o in c.get("outputs", []):
                if "image/png" in o.get("data", {}):
                    return base64.b64decode(o["data"]["image/png"])
    return None


def record_run(run_dir: str | Path, root: Path | None = None) -> Path:
    """Copy a run folder's chapter metrics and summary into the recorded run of its profile (the
    previous record replaced whole), and the README's figure (``figure`` in ``book/toc.yml``: a
    chapter and a caption) drawn by that run; returns that folder."""
    from ffksm_lite.book.htmlbook import load_toc

    run_dir = Path(run_dir)
    summary = read_json(run_dir / "summary.json")
    if not summary.get("ok"):
        raise ValueError(
            f"{run_dir}: its last run failed ({summary.get('failure', {}).get('notebook')}); record a run that passed"
        )
    out = recorded_run(root, summary["profile"])
    tmp = out.with_name(out.name + ".part")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "metrics").mkdir(parents=True)
    for f in sorted((run_dir / "metrics").glob("*.json")):
        shutil.copyfile(f, tmp / "metrics" / f.name)
    shutil.copyfile(run_dir / "summary.json", tmp / "summary.json")
    figure = load_toc(root or repository_root()).get("figure")
    if figure and (run_dir / f"{figure['chapter']}.ipynb").exists():
        png = _figure_png(run_dir / f"{figure['chapter']}.ipynb", figure["caption"])
        if png is None:
            raise ValueError(f"{run_dir / figure['chapter']}.ipynb: no cell draws the figure captioned {figure['caption']!r}")
        (tmp / "figure.png").write_bytes(png)
    shutil.rmtree(out, ignore_errors=True)
    tmp.replace(out)
    return out


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def table_markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(_cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows])


def _verdict(met) -> str:
    return "" if met is None else ("yes" if met else "**no**")


def headline_block(root: Path) -> str:
    """The shipped models' and each chapter's main claim, one row each."""
    from ffksm_lite.book.claims import claim
    from ffksm_lite.book.htmlbook import load_toc
    from ffksm_lite.book.results import all_rows

    toc = load_toc(root)
    rows = all_rows(recorded_run(root), root)
    picked = [("shipped model " + h.get("label", ""), h["claim"], h.get("label", "")) for h in toc.get("headline", [])]
    picked += [(c["title"], c["claim"], c.get("claim_label", "")) for c in toc["chapters"] if c.get("claim")]
    out = []
    for where, cid, label in picked:
        c = claim(cid)
        row = next((r for r in rows if r.claim == cid and r.label == label), None)
        target = f"{c.op} {c.target:g}" if c.target is not None else "reported only"
        book = "(not recorded)" if row is None else ("**stale** " if row.stale else "") + row.text
        met = None if row is None else row.verdicts()[1]
        out.append([where, c.text, c.paper, target, book, _verdict(met)])
    return table_markdown(["where", "claim", "paper", "target", "this book", "target met?"], out)


def times_block(root: Path) -> str:
    """The sentences the benchmarks' records carry on how long the book's commands take."""
    lines = []
    for path in sorted(measurements_dir(root).glob("*.json")):
        record = read_json(path)
        if isinstance(record, dict) and record.get("headline"):
            lines.append(f"- {record['headline']}")
    return "\n".join(lines) or "- (no book or CI run recorded yet)"


def results_block(root: Path) -> str:
    """The full results table of the recorded book run, the shipped models and the benchmarks: the claims."""
    from ffksm_lite.book.results import table

    return table(recorded_run(root), root)


def checks_block(root: Path) -> str:
    """The checks of the same records: figures true by construction, which guard the pipeline."""
    from ffksm_lite.book.results import table

    return table(recorded_run(root), root, kind="check")


def measurements_block(root: Path) -> str:
    """Every table of the benchmarks' records, each under its title, with its note."""
    parts = []
    for path in sorted(measurements_dir(root).glob("*.json")):
        record = read_json(path)
        for t in record.get("tables", []) if isinstance(record, dict) else []:
            note = f"\n\n{t['note']} (`benchmarks/{record.get('benchmark', path.stem)}.py`)" if t.get("note") else ""
            if t["rows"]:
                parts.append(f"### {t['title']}\n\n{table_markdown(t['header'], t['rows'])}{note}")
    return "\n\n".join(parts) or "(no measurements recorded yet)"


_ROLE = re.compile(r":[a-z]+:`~?([^`]+)`")


def _first_sentence(path: Path) -> str:
    """The first sentence of a module's docstring, its reST roles and double backquotes as Markdown code."""
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    text = " ".join(doc.split("\n\n")[0].split())
    text = _ROLE.sub(lambda m: f"`{m.group(1).split('.')[-1]}`", text).replace("``", "`")
    return text.split(". ")[0].rstrip(".") + "."


def package_block(root: Path) -> str:
    """Every layer (a folder) and module of the package with the first sentence of its docstring."""
    pkg = root / "ffksm_lite"
    rows = [["(base)", f"`{p.stem}`", _first_sentence(p)] for p in sorted(pkg.glob("*.py")) if p.stem not in ("__init__",)]
    for folder in sorted((d for d in pkg.iterdir() if (d / "__init__.py").exists()), key=lambda d: d.name):
        rows.append([f"`{folder.name}/`", "", _first_sentence(folder / "__init__.py")])
        rows += [["", f"`{p.stem}`", _first_sentence(p)] for p in sorted(folder.glob("*.py")) if p.stem != "__init__"]
    return table_markdown(["layer", "module", "what it holds"], rows)


BLOCKS = {
    "headline": headline_block,
    "times": times_block,
    "results": results_block,
    "checks": checks_block,
    "measurements": measurements_block,
    "package": package_block,
}


def render(name: str, root: Path | None = None, blocks: dict | None = None) -> str:
    """The text of block ``name`` (``blocks``: the renderers, default :data:`BLOCKS`)."""
    blocks = BLOCKS if blocks is None else blocks
    if name not in blocks:
        raise ValueError(f"unknown generated block {name!r}; the blocks are {', '.join(blocks)}")
    return blocks[name](root or repository_root()).rstrip("\n")


def pages(root: Path) -> list[Path]:
    """The files whose blocks are generated: the README and the book's own pages."""
    return [root / "README.md", *sorted(book_dir(root).glob("*.md"))]


def update(root: Path | None = None, check: bool = False, blocks: dict | None = None) -> list[Path]:
    """Regenerate every block of every page that ``blocks`` renders (default :data:`BLOCKS`; the
    others are left as they are); ``check``: write nothing. The files that differ(ed)."""
    root = root or repository_root()
    blocks = BLOCKS if blocks is None else blocks
    cache: dict[str, str] = {}
    changed = []
    for path in pages(root):
        text = path.read_text(encoding="utf-8")

        def fill(m: re.Match) -> str:
            name = m.group(2)
            if name not in blocks:
                return m.group(0)
            if name not in cache:
                cache[name] = render(name, root, blocks)
            return f"{m.group(1)}{cache[name]}\n{m.group(4)}"

        new = _MARK.sub(fill, text)
        if new != text:
            changed.append(path)
            if not check:
                atomic_write_text(path, new)
    return changed
