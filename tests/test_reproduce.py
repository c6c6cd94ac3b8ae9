"""`reproduce`: content hashes skip unchanged notebooks, a failure stops the run and keeps what came before."""

import json

import pytest

from ffksm_lite import notebooks

HEAD = """# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% tags=["parameters"]
profile = "book"
run_dir = "."

# %%
from pathlib import Path
"""


@pytest.fixture()
def book(tmp_path, monkeypatch):
    src = tmp_path / "notebooks"
    src.mkdir()
    (src / "01_first.py").write_text(
        HEAD + 'from ffksm_lite.notebooks import headless\nassert headless()\nPath(run_dir, "first.txt").write_text(profile)\n'
    )
    (src / "02_second.py").write_text(HEAD + 'assert Path(run_dir, "first.txt").read_text() == profile\n')
    monkeypatch.setattr(notebooks, "notebooks_dir", lambda: src)
    return src, tmp_path / "run"


def _ran(summary):
    return {n["notebook"]: n["ran_now"] for n in summary["notebooks"]}


def test_unchanged_notebooks_are_skipped_and_changes_rerun_what_follows(book):
    src, out = book
    s = notebooks.run_book("ci", out)
    assert s["ok"] and _ran(s) == {"01_first": True, "02_second": True}
    assert _ran(notebooks.run_book("ci", out)) == {"01_first": False, "02_second": False}
    (src / "02_second.py").write_text((src / "02_second.py").read_text() + "x = 1\n")
    assert _ran(notebooks.run_book("ci", out)) == {"01_first": False, "02_second": True}
    (src / "01_first.py").write_text((src / "01_first.py").read_text() + "y = 2\n")
    assert _ran(notebooks.run_book("ci", out)) == {"01_first": True, "02_second": True}  # the chain: 02 reads 01's output
    assert _ran(notebooks.run_book("ci", out, force=True)) == {"01_first": True, "02_second": True}
    assert _ran(notebooks.run_book("ci", out, only=["02"])) == {"01_first": False, "02_second": False}
    summary = json.loads((out / "summary.json").read_text())
    assert [n["notebook"] for n in summary["notebooks"]] == ["01_first", "02_second"] and summary["seconds_total"] > 0
    with pytest.raises(ValueError, match="profile 'ci'"):
        notebooks.run_book("book", out)


def test_a_failing_notebook_stops_the_run_with_its_cell_and_keeps_the_earlier_ones(book):
    src, out = book
    (src / "02_second.py").write_text(HEAD + 'raise RuntimeError("the claim does not hold")\n')
    s = notebooks.run_book("ci", out)
    assert not s["ok"] and s["failure"]["notebook"] == "02_second"
    assert "the claim does not hold" in s["failure"]["error"] and "raise RuntimeError" in s["failure"]["error"]
    assert [n["notebook"] for n in s["notebooks"]] == ["01_first"] and (out / "first.txt").exists()
    (src / "02_second.py").write_text(HEAD + "z = 3\n")
    assert _ran(notebooks.run_book("ci", out)) == {"01_first": False, "02_second": True}
