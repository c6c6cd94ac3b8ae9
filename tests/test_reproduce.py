"""`reproduce`: content hashes skip unchanged notebooks, a failure stops the run and keeps what came before."""

import json

import pytest

from ffksm_lite.book import lanes, reproduce, runtimes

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


PROBED = {"cpu": {"name": "a test's CPU"}, "gemm_gflops_by_threads": {"1": 1.0}}


@pytest.fixture(autouse=True)
def quick_speed_probe(monkeypatch):
    """The machine's speed probe takes about a second; these tests check only that its record lands
    in the summary (tests/test_hardware.py measures it)."""
    from ffksm_lite.book import hardware

    monkeypatch.setattr(hardware, "speed_probe", lambda: PROBED)


@pytest.fixture()
def book(tmp_path, monkeypatch):
    src = tmp_path / "notebooks"
    src.mkdir()
    (src / "01_first.py").write_text(
        HEAD + 'from ffksm_lite.book.chapter import headless\nassert headless()\nPath(run_dir, "first.txt").write_text(profile)\n'
    )
    (src / "02_second.py").write_text(HEAD + 'assert Path(run_dir, "first.txt").read_text() == profile\n')
    monkeypatch.setattr(reproduce, "notebooks_dir", lambda: src)
    return src, tmp_path / "run"


def _ran(summary):
    return {n["notebook"]: n["ran_now"] for n in summary["notebooks"]}


READS = {"02_second": ["01_first"]}


def test_unchanged_notebooks_are_skipped_and_changes_rerun_what_reads_them(book):
    src, out = book
    s = reproduce.run_book("ci", out, reads=READS)
    assert s["ok"] and _ran(s) == {"01_first": True, "02_second": True} and s["fresh_folder"]
    assert runtimes.book_minutes(s) == (s["wall_seconds"] / 60, "wall clock")
    again = reproduce.run_book("ci", out, reads=READS)
    assert _ran(again) == {"01_first": False, "02_second": False} and not again["fresh_folder"]
    (src / "02_second.py").write_text((src / "02_second.py").read_text() + "x = 1\n")
    assert _ran(reproduce.run_book("ci", out, reads=READS)) == {"01_first": False, "02_second": True}
    (src / "01_first.py").write_text((src / "01_first.py").read_text() + "y = 2\n")
    assert _ran(reproduce.run_book("ci", out, reads=READS)) == {
        "01_first": True,
        "02_second": True,
    }  # the chain: 02 reads 01's output
    forced = reproduce.run_book("ci", out, force=True, reads=READS)
    assert _ran(forced) == {"01_first": True, "02_second": True}
    # every chapter ran, but in a folder that held their outputs: a book time only in a fresh folder
    assert runtimes.book_minutes(forced) == (forced["wall_seconds"] / 60, runtimes.USED_FOLDER)
    assert _ran(reproduce.run_book("ci", out, only=["02"], reads=READS)) == {"01_first": False, "02_second": False}
    summary = json.loads((out / "summary.json").read_text())
    assert [n["notebook"] for n in summary["notebooks"]] == ["01_first", "02_second"] and summary["seconds_total"] > 0
    assert summary["speed"] == PROBED  # the machine's speed, measured by run_book before any chapter
    with pytest.raises(ValueError, match="profile 'ci'"):
        reproduce.run_book("book", out)
    assert _ran(reproduce.run_book("ci", out, reads={})) == {"01_first": False, "02_second": True}  # its inputs changed
    (src / "01_first.py").write_text((src / "01_first.py").read_text() + "w = 4\n")
    assert _ran(reproduce.run_book("ci", out, reads={})) == {"01_first": True, "02_second": False}  # 02 reads nothing now


def test_a_failing_notebook_stops_the_run_with_its_cell_and_keeps_the_earlier_ones(book):
    src, out = book
    (src / "02_second.py").write_text(HEAD + 'raise RuntimeError("the claim does not hold")\n')
    s = reproduce.run_book("ci", out, reads=READS)
    assert not s["ok"] and s["failure"]["notebook"] == "02_second"
    assert "the claim does not hold" in s["failure"]["error"] and "raise RuntimeError" in s["failure"]["error"]
    assert [n["notebook"] for n in s["notebooks"]] == ["01_first"] and (out / "first.txt").exists()
    (src / "02_second.py").write_text(HEAD + "z = 3\n")
    assert _ran(reproduce.run_book("ci", out, reads=READS)) == {"01_first": False, "02_second": True}


def test_a_prose_change_reruns_nothing_and_reaches_the_executed_notebook(book):
    import nbformat

    src, out = book
    reproduce.run_book("ci", out, reads=READS)
    first = src / "01_first.py"
    first.write_text(
        first.read_text().replace("# %%\nfrom pathlib", "# %% [markdown]\n# New prose, $x^2$.\n\n# %%\nfrom pathlib", 1)
    )
    assert _ran(reproduce.run_book("ci", out, reads=READS)) == {"01_first": False, "02_second": False}  # a new prose cell
    first.write_text(first.read_text().replace("New prose", "Edited prose"))
    assert _ran(reproduce.run_book("ci", out, reads=READS)) == {"01_first": False, "02_second": False}
    cells = nbformat.read(out / "01_first.ipynb", as_version=4).cells
    assert [c.cell_type for c in cells] == ["code", "code", "markdown", "code"]  # parameters, injected, prose, code
    assert "Edited prose" in cells[2].source and "injected-parameters" in cells[1].metadata["tags"]
    assert cells[3].execution_count is not None and "write_text(profile)" in cells[3].source
    first.write_text(first.read_text() + "v = 5\n")
    assert _ran(reproduce.run_book("ci", out, reads=READS)) == {"01_first": True, "02_second": True}  # code: re-run


def test_a_module_the_chapter_does_not_import_changes_nothing(tmp_path):
    from ffksm_lite.book.fingerprint import chapter_key, imported_modules
    from ffksm_lite.paths import repository_root

    root = repository_root()
    nb = root / "notebooks" / "03_self_model.py"
    mods = imported_modules(nb, root)
    assert {
        "ffksm_lite/__init__.py",
        "ffksm_lite/selfmodel/train.py",
        "ffksm_lite/selfmodel/model.py",
        "ffksm_lite/files.py",
    } <= set(mods)
    assert (
        "ffksm_lite/book/htmlbook.py" not in mods
        and "ffksm_lite/cli/__init__.py" not in mods
        and "ffksm_lite/book/reproduce.py" not in mods
    )
    fake = tmp_path / "repo"
    (fake / "notebooks").mkdir(parents=True)
    (fake / "notebooks" / "03_self_model.py").write_bytes(nb.read_bytes())
    for rel in mods + ["ffksm_lite/book/htmlbook.py"]:
        (fake / rel).parent.mkdir(parents=True, exist_ok=True)
        (fake / rel).write_bytes((root / rel).read_bytes())
    src = fake / "notebooks" / "03_self_model.py"
    key = chapter_key(src, "ci", fake)
    (fake / "ffksm_lite" / "book" / "htmlbook.py").write_text("# the builder changed\n")
    assert chapter_key(src, "ci", fake) == key
    (fake / "ffksm_lite" / "selfmodel" / "train.py").write_text(
        (fake / "ffksm_lite" / "selfmodel" / "train.py").read_text() + "\n# changed\n"
    )
    assert chapter_key(src, "ci", fake) != key
    assert chapter_key(src, "book", fake) != chapter_key(src, "ci", fake)
    assert chapter_key(src, "ci", fake, ["a"]) != chapter_key(src, "ci", fake, ["b"])


def test_a_run_folder_of_another_version_or_profile_is_refused_in_one_line(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "state.json").write_text(json.dumps({"profile": "ci", "notebooks": {}}))
    with pytest.raises(reproduce.RunFolderError, match=r"another version of the book .*format 1.*--out DIR\) or delete"):
        reproduce.run_book("ci", out)
    with pytest.raises(ValueError, match="unknown profile 'nonsense'"):
        reproduce.run_book("nonsense", tmp_path / "other")
    assert not (tmp_path / "other").exists()


def test_the_chapters_reads_name_earlier_chapters_and_every_reader_of_the_shared_dataset():
    reads = reproduce.chapter_reads()
    stems = [p.stem for p in reproduce.list_notebooks()]
    for stem, rs in reads.items():
        assert all(stems.index(r) < stems.index(stem) for r in rs), stem
    for p in reproduce.list_notebooks()[1:]:
        if 'simulated_dataset("arm2", P.data.samples' in p.read_text():
            assert "01_data_collection" in reads[p.stem], (
                f"{p.stem} reads chapter 1's dataset: add it to its reads in book/toc.yml"
            )


def test_the_command_line_names_a_failed_chapter_says_how_to_resume_and_refuses_an_unknown_profile(book, capsys, monkeypatch):
    from ffksm_lite.cli import main as cli

    src, out = book
    (src / "02_second.py").write_text(HEAD + 'raise RuntimeError("the claim does not hold")\n')
    monkeypatch.setattr(reproduce, "chapter_reads", lambda root=None: READS)
    assert cli.main(["reproduce", "--profile", "ci", "--out", str(out), "--no-html"]) == 1
    err = capsys.readouterr().err
    assert "FAILED 02_second" in err and "the chapters before it are kept (01_first)" in err
    assert "run the same command again: it resumes at 02_second" in err
    with pytest.raises(SystemExit) as exit_:
        cli.main(["reproduce", "--profile", "nonsense"])
    assert exit_.value.code == 2 and "invalid choice: 'nonsense' (choose from 'ci', 'book', 'paper')" in capsys.readouterr().err


def test_a_figure_goes_stale_when_its_chapters_code_changes_not_its_prose(tmp_path):
    from ffksm_lite.book.fingerprint import code_sha256, modules_changed

    nb = tmp_path / "notebooks" / "03_x.py"
    nb.parent.mkdir()
    nb.write_text(HEAD + "# %% [markdown]\n# Prose.\n\n# %%\nx = 1\n")
    recorded = {"notebooks/03_x.py#code": code_sha256(nb)}
    assert modules_changed(recorded, tmp_path) == []
    nb.write_text(nb.read_text().replace("Prose.", "Better prose, $x = 1$."))
    assert modules_changed(recorded, tmp_path) == []
    nb.write_text(nb.read_text().replace("x = 1\n", "x = 2\n"))
    assert modules_changed(recorded, tmp_path) == ["notebooks/03_x.py#code"]
    nb.unlink()
    assert modules_changed(recorded, tmp_path) == ["notebooks/03_x.py#code"]


def test_editing_another_profile_reruns_nothing_and_leaves_its_figures_current(tmp_path, monkeypatch):
    from ffksm_lite.book.chapter import CODE_SHA_ENV, PROFILE_ENV, save_metrics
    from ffksm_lite.book.fingerprint import (
        PROFILE_TAG,
        PROFILES_MODULE,
        chapter_key,
        imported_modules,
        modules_changed,
        profile_sha256,
    )
    from ffksm_lite.book.profiles import get_profile
    from ffksm_lite.paths import repository_root

    root = repository_root()
    nb = root / "notebooks" / "03_self_model.py"
    fake = tmp_path / "repo"
    (fake / "notebooks").mkdir(parents=True)
    (fake / "notebooks" / nb.name).write_bytes(nb.read_bytes())
    mods = imported_modules(nb, root)
    assert PROFILES_MODULE in mods
    for rel in mods:
        (fake / rel).parent.mkdir(parents=True, exist_ok=True)
        (fake / rel).write_bytes((root / rel).read_bytes())
    src, profiles = fake / "notebooks" / nb.name, fake / PROFILES_MODULE
    keys = {p: chapter_key(src, p, fake) for p in ("ci", "book")}
    tagged = f"{PROFILES_MODULE}{PROFILE_TAG}book"
    recorded = {tagged: profile_sha256(fake, "book")}
    assert modules_changed(recorded, fake) == []
    no_profile = f"{PROFILES_MODULE}{PROFILE_TAG}"  # a measurement that reads no profile (the shipped models)
    unprofiled = {no_profile: profile_sha256(fake, "")}

    # an edit of the ci values of the same size, at once (a stale bytecode cache would hide it)
    ci_steps = get_profile("ci").training.steps
    ci_edit = profiles.read_text().replace(
        f"training=TrainingScale(steps={ci_steps},", f"training=TrainingScale(steps={ci_steps + 1},", 1
    )
    assert ci_edit != profiles.read_text()
    profiles.write_text(ci_edit)
    assert chapter_key(src, "book", fake) == keys["book"] and chapter_key(src, "ci", fake) != keys["ci"]
    assert modules_changed(recorded, fake) == []  # the book's figures stay current
    book_steps = f"training=TrainingScale(steps={get_profile('book').training.steps},"
    text = profiles.read_text()
    assert text.count(book_steps) == 1  # the book's value is unique in the table, so the edit below hits it
    profiles.write_text(text.replace(book_steps, "training=TrainingScale(steps=7.5,", 1))
    assert chapter_key(src, "book", fake) != keys["book"]
    assert modules_changed(recorded, fake) == [tagged]
    assert modules_changed(unprofiled, fake) == []  # no value of any profile makes it stale
    # code outside the table (here get_profile) counts for every profile
    profiles.write_text(profiles.read_text().replace("training=TrainingScale(steps=7.5,", book_steps, 1))
    assert chapter_key(src, "book", fake) == keys["book"] and modules_changed(recorded, fake) == []
    profiles.write_text(profiles.read_text().replace("raise ValueError(", "raise KeyError(", 1))
    assert chapter_key(src, "book", fake) != keys["book"] and modules_changed(recorded, fake) == [tagged]
    assert modules_changed(unprofiled, fake) == [no_profile]  # the module's code does
    profiles.write_text("PROFILES = {\n")  # a file that does not run now: of other code, not a crash
    assert modules_changed(recorded, fake) == [tagged]
    assert modules_changed({f"ffksm_lite/files.py{PROFILE_TAG}book": "0" * 64}, fake) == [f"ffksm_lite/files.py{PROFILE_TAG}book"]

    # what a chapter records: the profile's part when its executor gave it (with its code hash),
    # the whole file when run by hand, whatever FFKSM_PROFILE says
    monkeypatch.setenv(PROFILE_ENV, "ci")
    monkeypatch.setenv(CODE_SHA_ENV, "03_self_model=" + "0" * 64)
    modules = json.loads(save_metrics(tmp_path / "run", "03_self_model", {}).read_text())["code"]["modules"]
    assert f"{PROFILES_MODULE}{PROFILE_TAG}ci" in modules and PROFILES_MODULE not in modules
    assert modules_changed({k: v for k, v in modules.items() if not k.endswith("#code")}, root) == []
    monkeypatch.delenv(CODE_SHA_ENV)
    modules = json.loads(save_metrics(tmp_path / "run", "03_self_model", {}).read_text())["code"]["modules"]
    assert PROFILES_MODULE in modules and not any(PROFILE_TAG in k for k in modules)
    # a measurement that reads no profile: the module less its table; the shipped models' figures
    # are judged by the code that makes them, which reads no profile at all
    from ffksm_lite.book.fingerprint import tag_profile
    from ffksm_lite.book.results import shipped_code
    from ffksm_lite.provenance import provenance

    modules = tag_profile(provenance()["code"]["modules"], "", root)
    assert no_profile in modules and PROFILES_MODULE not in modules
    assert modules_changed({no_profile: modules[no_profile]}, root) == []
    assert PROFILES_MODULE not in shipped_code(root)


def test_the_executed_chapter_is_told_its_profile(tmp_path):
    src = tmp_path / "01_env.py"
    src.write_text(HEAD + 'import os\nPath(run_dir, "env.txt").write_text(os.environ.get("FFKSM_PROFILE", "unset"))\n')
    reproduce.execute_notebook(src, tmp_path / "out.ipynb", {"profile": "ci", "run_dir": str(tmp_path)}, cwd=tmp_path)
    assert (tmp_path / "env.txt").read_text() == "ci"


def test_lanes_run_independent_chapters_at_once_after_what_they_read(book):
    """Two lanes: 02 starts only once 01 (which it reads) is done; 03 reads nothing and runs beside
    them; each kernel gets cores // 2 threads; a rerun skips all three."""
    src, out = book
    (src / "03_third.py").write_text(HEAD + 'import os\nPath(run_dir, "threads.txt").write_text(os.environ["OMP_NUM_THREADS"])\n')
    s = reproduce.run_book("ci", out, reads=READS, jobs=2)
    assert s["ok"] and s["jobs"] == 2 and _ran(s) == {"01_first": True, "02_second": True, "03_third": True}
    assert (out / "threads.txt").read_text() == str(max(1, lanes.cores() // 2))
    assert s["wall_seconds"] > 0 and not list(out.glob(".*.result.json"))
    assert _ran(reproduce.run_book("ci", out, reads=READS, jobs=2)) == {"01_first": False, "02_second": False, "03_third": False}


def test_a_failing_chapter_in_a_lane_starts_nothing_new_and_keeps_what_finished(book):
    src, out = book
    (src / "03_third.py").write_text(HEAD + "x = 1\n")
    assert reproduce.run_book("ci", out, reads=READS, jobs=2)["ok"]
    (src / "01_first.py").write_text(HEAD + 'raise RuntimeError("the claim does not hold")\n')
    s = reproduce.run_book("ci", out, reads=READS, force=True, jobs=2)
    assert not s["ok"] and s["failure"]["notebook"] == "01_first" and "the claim does not hold" in s["failure"]["error"]
    assert _ran(s)["02_second"] is False  # it reads the failed chapter: never started, its last record kept
    assert _ran(s)["03_third"] is True  # started beside 01 in the other lane, finished and kept
