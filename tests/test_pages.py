"""The front door and the book's pages: generated blocks that match the records, a README a newcomer
finishes, and no word of how the book was made anywhere in the tracked tree."""

import re
import subprocess
from pathlib import Path

import pytest

from ffksm_lite.book import pages

ROOT = Path(__file__).resolve().parents[1]

#: words about the book's own making, which no reader can follow (domain words stay: a filmed
#: session of the rig, a Jupyter session, a training run). Each word is written with its first
#: letter in brackets, so that this file, which must name them, does not read as using them.
PROCESS_WORDS = re.compile(
    r"\b(first|second|third|fourth|fifth|sixth|seventh|eighth|ninth|tenth|eleventh|twelfth|thirteenth|fourteenth|"
    r"fifteenth|sixteenth|seventeenth|eighteenth|nineteenth|twentieth|this|that|earlier|last|next|previous|"
    r"later|each|every|one|\d+(st|nd|rd|th)) (work )?[s]essions?\b"
    r"|\b[s]essions? (\d+|of (this|the) book)\b"
    r"|\b[i]ssues? #?\d+\b"
    r"|\b[r]eviewers?\b|\bfound by (a )?[r]eview\b|\b[r]ounds? of work\b|\b[s]ubagents?\b|\b[m]oonshot\b",
    re.I,
)
#: tracked files that are records of measurements, not the book's words
RECORDS = ("data/checkpoints/", "benchmarks/results/", "book/results/")


def _tracked_text_files() -> list[Path]:
    out = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True, check=True).stdout.split()
    files = []
    for rel in out:
        p = ROOT / rel
        if rel.startswith(RECORDS) or not p.is_file() or p.suffix in (".png", ".pt", ".npz", ".jpg"):
            continue
        files.append(p)
    return files


def test_no_tracked_file_speaks_of_how_the_book_was_made():
    hits = []
    for p in _tracked_text_files():
        try:
            lines = p.read_text(encoding="utf-8").splitlines()
        except UnicodeDecodeError:
            continue
        hits += [f"{p.relative_to(ROOT)}:{k}: {ln.strip()[:120]}" for k, ln in enumerate(lines, 1) if PROCESS_WORDS.search(ln)]
    assert not hits, "say it in the book's own terms (the paper, a measured anchor, the book's goal):\n" + "\n".join(hits)


#: lines that speak of the making, each with its process word spelled apart ("+" joins it)
CAUGHT = ["in the eighteenth s+ession's CI", "I+ssue 17's target", "set in s+ession 5", "found by r+eview"]


@pytest.mark.parametrize("line", CAUGHT)
def test_the_process_words_are_caught(line):
    assert PROCESS_WORDS.search(line.replace("+", ""))


@pytest.mark.parametrize(
    "line", ["a filmed session of the rig", "a Jupyter session", "record_session(backend)", "issues a command"]
)
def test_domain_words_stay(line):
    assert not PROCESS_WORDS.search(line)


def test_every_generated_block_matches_the_records():
    from ffksm_lite.cli.main import build_parser
    from ffksm_lite.cli.reference import generated_blocks

    differ = pages.update(ROOT, check=True, blocks=generated_blocks(build_parser()))
    assert not differ, (
        f"{', '.join(str(p.relative_to(ROOT)) for p in differ)}: a generated block differs from what the records give; "
        "run `./dev run python -m ffksm_lite pages` (after a book run: `pages --record runs/book`)"
    )


def test_every_page_has_its_blocks_and_every_block_a_renderer():
    from ffksm_lite.cli.main import build_parser
    from ffksm_lite.cli.reference import generated_blocks

    blocks = generated_blocks(build_parser())
    found = {}
    for p in pages.pages(ROOT):
        for name in re.findall(r"<!-- ([a-z_]+):begin -->", p.read_text(encoding="utf-8")):
            assert name in blocks, f"{p.name}: no renderer for the block {name!r}"
            found.setdefault(name, []).append(p.name)
    assert set(found) == set(blocks), f"blocks no page holds: {sorted(set(blocks) - set(found))}"
    assert {"headline", "times"} <= {n for n, where in found.items() if "README.md" in where}


def test_the_readme_is_a_front_door():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 250
    for heading in ("## Two commands", "## Open a chapter in JupyterLab", "## Layout", "## Citing"):
        assert heading in readme
    assert "./dev book" in readme and "./dev test" in readme
    for link in re.findall(r"\]\(([^)#]+)\)", readme):
        if not link.startswith("http"):
            assert (ROOT / link).exists(), f"README.md links to {link}, which is not in the tree"


def test_the_book_pages_of_the_toc_exist():
    from ffksm_lite.book.htmlbook import load_toc

    for q in load_toc(ROOT).get("pages", []):
        assert (ROOT / "book" / f"{q['file']}.md").exists(), (
            f"book/toc.yml lists the page {q['file']}, which has no book/{q['file']}.md"
        )


def test_a_recorded_run_keeps_its_metrics_summary_and_figure(tmp_path):
    import json

    import nbformat

    run = tmp_path / "run"
    (run / "metrics").mkdir(parents=True)
    (run / "metrics" / "01_x.json").write_text("{}")
    (run / "summary.json").write_text(json.dumps({"ok": True, "profile": "ci"}))
    nb = nbformat.v4.new_notebook()
    png = nbformat.v4.new_output("display_data", data={"image/png": "iVBORw0KGgo="})
    nb.cells = [nbformat.v4.new_code_cell("plot()", outputs=[png]), nbformat.v4.new_markdown_cell("**Figure 5.4.** The viewer.")]
    nbformat.write(nb, run / "05_morphology_and_evaluation.ipynb")
    (tmp_path / "book").mkdir()
    (tmp_path / "book" / "toc.yml").write_text(
        "title: t\nfigure: {chapter: 05_morphology_and_evaluation, caption: 'Figure 5.4.'}\nchapters:\n  - file: 01_x\n"
    )
    out = pages.record_run(run, tmp_path)
    assert out == tmp_path / "book" / "results" / "ci"
    assert (out / "metrics" / "01_x.json").exists() and (out / "summary.json").exists()
    assert (out / "figure.png").read_bytes().startswith(b"\x89PNG")
    (run / "summary.json").write_text(json.dumps({"ok": False, "profile": "ci", "failure": {"notebook": "01_x"}}))
    with pytest.raises(ValueError, match="record a run that passed"):
        pages.record_run(run, tmp_path)
