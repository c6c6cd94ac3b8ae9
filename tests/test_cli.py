"""The command line: every verb's --help, and collect / segment / export-urdf end to end."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ffksm_lite.cli.main import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "verb",
    [
        "collect",
        "record",
        "ingest",
        "segment",
        "train",
        "evaluate",
        "ship",
        "ik",
        "plan",
        "damage",
        "diagnose",
        "export-urdf",
        "reproduce",
        "book",
        "pages",
        "servo",
    ],
)
def test_help_explains_every_option(verb, capsys):
    from ffksm_lite.cli.main import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "verb").choices[verb]
    for action in sub._actions:
        assert action.help and action.help.strip(), f"{verb} {action.option_strings or action.dest} has no help"
    with pytest.raises(SystemExit) as exit_:
        main([verb, "--help"])
    assert exit_.value.code == 0 and "usage:" in capsys.readouterr().out


def test_collect_then_segment(tmp_path, capsys):
    out = tmp_path / "ds"
    assert (
        main(
            [
                "collect",
                "--robot",
                "arm3",
                "--out",
                str(out),
                "--samples",
                "12",
                "--width",
                "64",
                "--height",
                "48",
                "--no-progress",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["samples"] == 12
    man = json.loads((out / "manifest.json").read_text())
    assert man["image"] == {"height": 48, "width": 64} and man["robot"]["name"] == "arm3"
    assert main(["segment", str(out), "--background", "median"]) == 0
    seg = json.loads(capsys.readouterr().out)
    assert seg["segmentation"]["background"] == "median" and 0 < seg["body_iou_mean"] <= 1


def test_segment_refuses_a_folder_that_is_no_dataset(tmp_path, capsys):
    assert main(["segment", str(tmp_path)]) == 2
    assert "manifest.json: missing" in capsys.readouterr().err


def test_export_urdf(tmp_path):
    path = tmp_path / "arm1.urdf"
    assert main(["export-urdf", "--robot", "arm1", "--out", str(path)]) == 0
    from ffksm_lite.robot.urdf import load_urdf

    assert load_urdf(path).joint_names == ("A0_yaw", "A1_pitch", "A2", "A3")


def test_python_dash_m_entry_point():
    r = subprocess.run([sys.executable, "-m", "ffksm_lite", "--version"], capture_output=True, text=True, check=True)
    assert r.stdout.startswith("ffksm_lite ")


def test_ship_prints_the_fields_of_its_typed_metrics(monkeypatch, capsys):
    """`ship NAME --rescore` prints what score_shipped returns (a ShippedMetrics); the scoring itself
    takes minutes and is exercised by `python -m ffksm_lite ship NAME --rescore`, not here."""
    from ffksm_lite.paths import shipped_dir
    from ffksm_lite.selfmodel import ship
    from ffksm_lite.selfmodel.shipped import ShippedMetrics

    metrics = ShippedMetrics.read(shipped_dir() / "arm2_ee" / "metrics.json")
    monkeypatch.setattr(ship, "score_shipped", lambda *a, **k: metrics)
    assert main(["ship", "arm2_ee", "--rescore", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["name"] == "arm2_ee" and out["OM"]["mean"] == metrics.mse.OM.mean and out["ee_error_mm"]["median"] > 0


def _verb_parser(name):
    import argparse

    from ffksm_lite.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return parser, sub.choices[name]


@pytest.mark.parametrize(
    "verb",
    [
        "collect",
        "ingest",
        "segment",
        "train",
        "evaluate",
        "ship",
        "ik",
        "plan",
        "damage",
        "diagnose",
        "reproduce",
        "book",
        "pages",
    ],
)
def test_every_option_says_its_default(verb):
    import argparse

    _, sub = _verb_parser(verb)
    for action in sub._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)) or not action.option_strings or action.required:
            continue
        assert "default" in action.help, f"{verb} {action.option_strings[0]}: its help does not say its default"


EXPERIMENTS = {
    "ik": ("SpiralConfig", "spiral", "06_ik_spiral", "spiral_experiment(P.spiral)"),
    "plan": ("PlanningConfig", "planning", "07_rrt_planning", "planning_experiment(P.planning)"),
    "damage": ("DamageConfig", "damage", "08_damage_recovery", 'damage_experiment(run / "damage", P.damage)'),
    "damage:repair": (
        "RepairConfig",
        "repair",
        "08_damage_recovery",
        'repair_experiment(run / "damage", P.damage, res, P.repair',
    ),
    "diagnose": (
        "DiagnosisConfig",
        "diagnosis",
        "08_damage_recovery",
        'diagnose_family(before_sm, arm2, run / "damage" / "family", P.diagnosis)',
    ),
}


@pytest.mark.parametrize("profile", ["ci", "book", "paper"])
@pytest.mark.parametrize("entry", sorted(EXPERIMENTS))
def test_an_experiment_verb_at_a_profile_runs_its_chapter_at_that_profile(entry, profile):
    """`VERB --profile P` builds the very config its chapter passes at P, and the chapter passes it whole."""
    from ffksm_lite.book.profiles import get_profile
    from ffksm_lite.cli.main import VERBS
    from ffksm_lite.cli.verbs import configs_of

    verb = entry.split(":")[0]
    key, section, chapter, call = EXPERIMENTS[entry]
    parser, _ = _verb_parser(verb)
    args = parser.parse_args([verb, "--profile", profile])
    verb_table = next(v for v in VERBS if v.name == verb)
    assert configs_of(verb_table, args)[key] == getattr(get_profile(profile), section)
    source = (ROOT / "notebooks" / f"{chapter}.py").read_text(encoding="utf-8")
    assert call in source, f"{chapter} does not run its experiment as `{call}`: the verb and the chapter could drift"


def test_an_option_replaces_one_field_of_the_profile_and_the_own_arm_spiral_is_chapter_10s():
    import dataclasses

    from ffksm_lite.book.profiles import get_profile
    from ffksm_lite.cli.main import VERBS
    from ffksm_lite.cli.verbs import configs_of

    damage = next(v for v in VERBS if v.name == "damage")
    parser, _ = _verb_parser("damage")
    built = configs_of(damage, parser.parse_args(["damage", "--profile", "ci", "--steps", "7", "--sizes", "5", "9"]))
    assert built["DamageConfig"] == dataclasses.replace(get_profile("ci").damage, steps=7, sizes=(5, 9))
    ik = next(v for v in VERBS if v.name == "ik")
    parser, _ = _verb_parser("ik")
    own = configs_of(ik, parser.parse_args(["ik", "--profile", "book", "--checkpoint", "c", "--dataset", "d", "--ik.lr", "0.01"]))
    assert own["SpiralConfig"] == dataclasses.replace(
        get_profile("book").own_arm.spiral, ik=dataclasses.replace(get_profile("book").own_arm.spiral.ik, lr=0.01)
    )
    assert "spiral_experiment_own(ee_dir, ds, P.own_arm.spiral" in (ROOT / "notebooks" / "10_your_own_arm.py").read_text()
    damage_parser, _ = _verb_parser("damage")
    with pytest.raises(ValueError, match="damaged_samples=10"):  # checked before any work
        configs_of(damage, damage_parser.parse_args(["damage", "--profile", "ci", "--damaged-samples", "10"]))
