"""The claims registry, the results table built on it, and the provenance that marks stale rows."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from ffksm_lite.book.claims import Claim, ClaimChecks, ClaimFloorError, claim, registry
from ffksm_lite.book.fingerprint import modules_changed
from ffksm_lite.book.results import Row, all_rows, chapter_rows, machine_name
from ffksm_lite.provenance import code_version, loaded_modules_sha256, machine_info, provenance

ROOT = Path(__file__).resolve().parents[1]


def test_every_claim_a_notebook_checks_is_registered():
    checked = set()
    for nb in sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.py")):
        ids = re.findall(r"claims\.check\(\s*\"([a-z0-9_]+)\"", nb.read_text(encoding="utf-8"))
        assert ids, f"{nb.name} checks no claim"
        checked |= set(ids)
    missing = sorted(checked - set(registry()))
    assert not missing, f"claims checked by notebooks but missing from the registry: {missing}"


def test_no_notebook_asserts_outside_the_registry():
    for nb in sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.py")):
        code = [ln for ln in nb.read_text(encoding="utf-8").splitlines() if not ln.lstrip().startswith("#")]
        asserts = [ln for ln in code if re.match(r"\s*assert\b", ln)]
        assert not asserts, f"{nb.name} asserts outside its claims: {asserts}"
        assert any("claims.assert_floors()" in ln for ln in code), f"{nb.name} never asserts its claims' floors"


def test_floor_and_target_verdicts():
    c = claim("om_over_nn")
    assert (c.floor_held(0.5), c.target_met(0.5)) == (True, False)
    assert (c.floor_held(0.6), c.target_met(0.4)) == (False, True)
    assert c.asserts() == "floor" and claim("rrt_collided").asserts() == "target" and claim("nn_mse").asserts() == "nothing"
    strict = claim("ch3_om_over_nn")
    assert strict.floor_held(0.999) and not strict.floor_held(1.0)


def test_a_floor_below_the_target_must_say_why():
    with pytest.raises(ValueError, match="floor_note"):
        Claim("x", "x", "lower", "how", target=1.0, floor=2.0)
    with pytest.raises(ValueError, match="better"):
        Claim("x", "x", "smaller", "how")


def test_checks_record_every_figure_and_fail_loudly_on_a_missed_floor():
    checks = ClaimChecks("05_test")
    checks.check("om_over_nn", 0.4, "arm2")
    checks.check("voxel_iou", 0.3, "arm1")
    checks.check("nn_mse", 0.01)  # reported only: no floor to miss
    checks.check("rrt_collided", None)  # not measured misses a floor
    assert [v.floor_held for v in checks.verdicts] == [True, False, None, False]
    with pytest.raises(ClaimFloorError, match=r"voxel_iou \[arm1\] = 0.3 misses its floor.*rrt_collided"):
        checks.assert_floors()


def test_a_book_floor_is_asserted_at_the_book_profile_only():
    c = claim("om_mse_exact")
    assert c.book_floor is not None and c.floor is None
    at_book, at_ci = ClaimChecks("05_test", "book"), ClaimChecks("05_test", "ci")
    worse = c.book_floor * 1.1  # a model a tenth worse than the book floor allows
    assert at_book.check("om_mse_exact", worse, "arm2_body").floor_held is False
    assert at_ci.check("om_mse_exact", worse, "arm2_body").floor_held is None  # ci: reported only
    with pytest.raises(ClaimFloorError, match=r"om_mse_exact \[arm2_body\] = .* misses its book floor <= 0.0025"):
        at_book.assert_floors()
    assert c.floor_at("paper") is None and c.asserts("book") == "floor" and c.asserts("ci") == "nothing"
    detected = claim("damage_detected")  # reported: its book floor was removed when a book run missed it, and says so
    assert detected.asserts("book") == "nothing" and detected.bar_changed


def test_every_book_floor_sits_near_the_figure_it_guards_and_says_how_it_was_derived():
    """A book floor within 25% of the book's recorded figure, or within its measured spread between
    book runs and a tenth more where that spread passes a quarter."""
    recorded = {}
    for f in sorted((ROOT / "book" / "results" / "book" / "metrics").glob("*.json")):
        for v in json.loads(f.read_text())["claims"]:
            recorded.setdefault(v["claim"], []).append(v["value"])
    for c in registry().values():
        if c.book_floor is None:
            continue
        assert c.book_floor_note, c.id
        for value in recorded.get(c.id, []):
            assert c.floor_held(value, "book"), f"{c.id}: the recorded {value} misses its own book floor {c.book_floor}"
            if value:
                near = max(0.25, c.book_spread + 0.1 if c.book_spread else 0.0)
                assert abs(c.book_floor - value) <= near * abs(value), f"{c.id}: book floor {c.book_floor} far from {value}"


def test_a_book_floor_needs_its_derivation_is_no_looser_than_the_ci_floor_and_a_kind_is_a_claim_or_a_check():
    with pytest.raises(ValueError, match="book_floor_note"):
        Claim("x", "x", "lower", "how", book_floor=1.0)
    with pytest.raises(ValueError, match="kind"):
        Claim("x", "x", "lower", "how", kind="guess")
    with pytest.raises(ValueError, match="looser than its ci floor"):
        Claim("x", "x", "lower", "how", floor=0.5, book_floor=0.6, book_floor_note="derived")
    with pytest.raises(ValueError, match="looser than its ci floor"):
        Claim("x", "x", "higher", "how", floor=0.5, book_floor=0.4, book_floor_note="derived")
    assert Claim("x", "x", "higher", "how", floor=0.5, book_floor=0.5, book_floor_note="derived").floor_at("book") == 0.5
    with pytest.raises(ValueError, match="book_spread"):
        Claim("x", "x", "lower", "how", book_floor=0.5, book_floor_note="derived", book_spread=0.1)  # a quarter needs none
    with pytest.raises(ValueError, match="book_spread"):
        Claim("x", "x", "lower", "how", book_spread=0.3)  # a spread without a book floor


def test_checks_are_listed_apart_from_the_claims_and_never_counted_as_claims_held(tmp_path):
    from ffksm_lite.book.reproduce import _claims_summary

    checks = ClaimChecks("01_test", "ci")
    checks.check("capture_error_deg", 0.4)  # true by construction: a check
    checks.check("ee_projection_gap_px", 0.5)
    assert [v.kind for v in checks.verdicts] == ["check", "claim"]
    assert "(check)" in checks.verdicts[0].line()
    (tmp_path / "metrics").mkdir()
    (tmp_path / "metrics" / "01_test.json").write_text(json.dumps({"claims": checks.to_list()}))
    s = _claims_summary(tmp_path, "01_test")
    assert (s["floors_asserted"], s["checks_passed"], s["checks"]) == (1, 1, 1)
    for cid in ("capture_error_deg", "test_overlap", "model_size_kb", "xprime_spread_m", "seg_ee_iou", "spiral_reached"):
        assert claim(cid).kind == "check", cid
    rows = all_rows(ROOT / "book" / "results" / "book", ROOT)
    assert {r.kind for r in rows} == {"claim", "check"}
    from ffksm_lite.book.results import rows as row_cells

    claim_texts = {r[0] for r in row_cells(ROOT / "book" / "results" / "book", ROOT)}
    assert claim("capture_error_deg").text not in claim_texts
    with pytest.raises(KeyError, match="not in the registry"):
        checks.check("made_up_claim", 1.0)


def test_a_row_of_an_unregistered_claim_is_an_error():
    with pytest.raises(KeyError, match="not in the registry"):
        Row("no_such_claim", "1", {"no_such_claim": 1.0}, "", "", "x").cells()


def test_a_missing_figure_misses_its_bars_and_a_pipe_cannot_break_the_table():
    row = Row("rrt_true_success", "(none)", {"rrt_true_success": None}, "a | b", "", "07")
    assert row.verdicts() == (False, None)
    assert "a \\| b" in row.cells()


def test_a_variant_meets_its_bars_only_if_it_meets_both():
    fast_inexact = Row("volume_query_s", "", {"volume_query_s": 0.09, "volume_query_mismatch": 407}, "", "", "b")
    slow_exact = Row("volume_query_s", "", {"volume_query_s": 0.17, "volume_query_mismatch": 0}, "", "", "b")
    both = Row("volume_query_s", "", {"volume_query_s": 0.09, "volume_query_mismatch": 0}, "", "", "b")
    assert [r.verdicts()[1] for r in (fast_inexact, slow_exact, both)] == [False, False, True]


def test_provenance_names_the_commit_the_versions_and_the_code_that_ran():
    p = provenance()
    assert set(p) == {"code", "versions", "machine"} and p["versions"]["torch"] and p["versions"]["numpy"]
    if (ROOT / ".git").exists():
        assert re.fullmatch(r"[0-9a-f]{40}", code_version()["commit"]) and isinstance(code_version()["dirty"], bool)
    mods = loaded_modules_sha256()
    assert "ffksm_lite/book/claims.py" in mods and "ffksm_lite/provenance.py" in mods
    assert all(p.startswith("ffksm_lite/") for p in mods)
    assert modules_changed({**mods, "ffksm_lite/book/claims.py": "0" * 64}) == ["ffksm_lite/book/claims.py"]
    assert modules_changed({}) and modules_changed(None)  # nothing recorded: of unknown code


def test_a_row_measured_with_other_code_is_stale(tmp_path):
    (tmp_path / "ffksm_lite" / "selfmodel").mkdir(parents=True)
    mod = tmp_path / "ffksm_lite" / "selfmodel" / "evaluate.py"
    mod.write_text("x = 1\n")
    import hashlib

    sha = hashlib.sha256(mod.read_bytes()).hexdigest()
    metrics = tmp_path / "run" / "metrics"
    metrics.mkdir(parents=True)
    record = {
        "chapter": "05_x",
        "machine": {"cpu": "cpu"},
        "date_utc": "2026-12-15T00:00:00Z",
        "metrics": {"profile": "ci"},
        "code": {"modules": {"ffksm_lite/selfmodel/evaluate.py": sha}},
        "claims": [{"claim": "voxel_iou", "value": 0.6, "label": "arm2", "scale": "ci, 8 poses"}],
    }
    (metrics / "05_x.json").write_text(json.dumps(record))
    (row,) = chapter_rows([tmp_path / "run"], ("05",), tmp_path)
    assert not row.stale and row.verdicts() == (True, False) and row.scale == "ci, 8 poses"
    mod.write_text("x = 2\n")
    (row,) = chapter_rows([tmp_path / "run"], ("05",), tmp_path)
    assert row.stale and row.cells()[3].startswith("**stale**")
    record["code"]["edited_during_run"] = ["ffksm_lite/selfmodel/evaluate.py"]  # the file changed while the measurement ran
    record["code"]["modules"]["ffksm_lite/selfmodel/evaluate.py"] = hashlib.sha256(mod.read_bytes()).hexdigest()
    (metrics / "05_x.json").write_text(json.dumps(record))
    assert chapter_rows([tmp_path / "run"], ("05",), tmp_path)[0].stale
    record.pop("code")
    (metrics / "05_x.json").write_text(json.dumps(record))
    assert chapter_rows([tmp_path / "run"], ("05",), tmp_path)[0].stale  # no code recorded: stale


def test_the_shipped_rows_are_all_registered_and_show_the_overlap():
    rows = [r for r in all_rows([ROOT / "runs" / "none"]) if r.source.startswith("data/checkpoints")]
    if not rows:
        pytest.skip("no shipped metrics in the new format")
    for r in rows:
        r.cells()  # raises for an unregistered claim
    overlaps = [r for r in rows if r.claim == "test_overlap"]
    assert overlaps and all(r.values["test_overlap"] == 0 for r in overlaps)
    assert np.isfinite([v for r in rows for v in r.values.values() if v is not None]).all()
    # a README with its own block of these rows gets a full table without them (no row twice)
    without = all_rows([ROOT / "runs" / "none"], shipped=False)
    assert not [r for r in without if r.source.startswith("data/checkpoints")]
    assert len(without) == len(all_rows([ROOT / "runs" / "none"])) - len(rows)


def test_a_cell_ending_in_a_check_shows_one_readable_line():
    from IPython.lib.pretty import pretty

    from ffksm_lite.book.claims import Verdict

    assert pretty(Verdict("om_mse_exact", 0.0031, "chapter 3 run", floor_held=True, target_met=False)) == (
        "om_mse_exact [chapter 3 run] = 0.0031: floor held, target missed"
    )
    assert pretty(Verdict("x", None)) == "x = (none): reported only"


def test_a_shipped_row_is_judged_by_the_code_that_made_it_not_by_the_command_line(tmp_path):
    import hashlib

    from ffksm_lite.book.results import _stale, shipped_code

    made_by = shipped_code(ROOT)
    assert {
        "ffksm_lite/selfmodel/ship.py",
        "ffksm_lite/selfmodel/train.py",
        "ffksm_lite/selfmodel/shipped.py",
        "ffksm_lite/selfmodel/model.py",
    } <= made_by
    assert not made_by & {
        "ffksm_lite/cli/__init__.py",
        "ffksm_lite/book/htmlbook.py",
        "ffksm_lite/rig/cli.py",
        "ffksm_lite/book/reproduce.py",
    }
    sha = {}
    for name in ("selfmodel/train.py", "cli/__init__.py"):
        (tmp_path / "ffksm_lite" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "ffksm_lite" / name).write_text(f"# {name}\n")
        sha[f"ffksm_lite/{name}"] = hashlib.sha256((tmp_path / "ffksm_lite" / name).read_bytes()).hexdigest()
    judged = {"ffksm_lite/selfmodel/train.py"}
    record = {"modules": dict(sha)}
    assert not _stale(record, tmp_path, judged) and not _stale(record, tmp_path)
    (tmp_path / "ffksm_lite" / "cli" / "__init__.py").write_text("# the command line, edited\n")
    assert not _stale(record, tmp_path, judged) and _stale(record, tmp_path)  # judged by train.py alone
    assert not _stale({**record, "edited_during_run": ["ffksm_lite/cli/__init__.py"]}, tmp_path, judged)
    assert _stale({**record, "edited_during_run": ["ffksm_lite/selfmodel/train.py"]}, tmp_path, judged)
    (tmp_path / "ffksm_lite" / "selfmodel" / "train.py").write_text("# the trainer, edited\n")
    assert _stale(record, tmp_path, judged)
    assert _stale(
        {"modules": {"ffksm_lite/cli/__init__.py": sha["ffksm_lite/cli/__init__.py"]}}, tmp_path, judged
    )  # nothing judged: unknown


def test_a_rows_machine_names_its_cpu_family_and_model_where_recorded():
    old = {"cpu": "AMD EPYC", "cores": 2}  # recorded before machine_info read the CPU's identity
    assert machine_name(old) == "AMD EPYC"
    new = {**old, "cpu_identity": {"family": 26, "model": 2, "units": ["avx512_bf16"]}}
    assert machine_name(new) == "AMD EPYC (family 26 model 2)"
    assert machine_info()["cpu_identity"]["units"] is not None
