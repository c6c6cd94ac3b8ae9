"""The command line: every verb's --help, and collect / segment / export-urdf end to end."""

import json
import subprocess
import sys

import pytest

from ffksm_lite.cli.main import main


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
        "export-urdf",
        "reproduce",
        "book",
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
