"""Bring your own arm, end to end: a ROS description package (xacro, package:// STL meshes in mm,
a continuous yaw joint, a two-finger gripper), built here with trimesh, through collect, segment,
a short train, evaluate and IK, on the command line as a researcher would run them."""

import json

import numpy as np
import pytest

from ffksm_lite.cli.main import main
from ffksm_lite.robot.desk_arm import write_desk_arm_package


def _run(capsys, *argv) -> dict:
    assert main([str(a) for a in argv]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def desk_xacro(tmp_path_factory):
    return write_desk_arm_package(tmp_path_factory.mktemp("ws"))


def test_the_field_of_view_report_and_its_advice(desk_xacro, tmp_path, capsys):
    near = _run(capsys, "collect", "--urdf", desk_xacro, "--out", tmp_path / "near", "--samples", 60, "--no-progress")
    checks = near["checks"]
    assert checks["border_share"] > 0 and checks["camera_distance_m"] == pytest.approx(1.0)
    assert any("touches the image border" in w for w in near["warnings"])
    advised = round(checks["distance_to_frame_m"] + 0.005, 2)
    far = _run(
        capsys,
        *("collect", "--urdf", desk_xacro, "--out", tmp_path / "far", "--samples", 60, "--no-progress"),
        *("--distance-m", advised),
    )
    assert far["checks"]["border_share"] == 0.0 and far["warnings"] == []  # target: in view at the advised distance


def test_kept_colours_are_warned_about(desk_xacro, tmp_path, capsys):
    kept = _run(
        capsys, "collect", "--urdf", desk_xacro, "--paint", "keep", "--out", tmp_path / "kept", "--samples", 30, "--no-progress"
    )
    assert kept["checks"]["ee_iou"] < 0.9 and not kept["checks"]["ee_painted"]
    assert any("not painted blue" in w for w in kept["warnings"])


def test_collect_segment_train_evaluate_ik(desk_xacro, tmp_path, capsys):
    from ffksm_lite.collection.dataset import load_dataset
    from ffksm_lite.selfmodel.checkpoint import load_checkpoint
    from ffksm_lite.tasks.ik import IKConfig
    from ffksm_lite.tasks.spiral import SpiralConfig, spiral_experiment_own

    ds_dir, body_run, ee_run = tmp_path / "ds", tmp_path / "body", tmp_path / "ee"
    collected = _run(
        capsys,
        *("collect", "--urdf", desk_xacro, "--out", ds_dir, "--samples", 120, "--no-progress"),
        *("--distance-m", 1.21, "--xacro-arg", "forearm_length=0.12", "--hold", "finger_left_joint=0.005"),
    )
    assert collected["samples"] == 120 and collected["checks"]["body_iou"] >= 0.9  # the paint's target
    seg = _run(capsys, "segment", ds_dir)
    assert seg["body_iou_mean"] >= 0.9 and seg["ee_iou_mean"] >= 0.5
    # the command line's path is under test here, not learning: a short run on half the batch with
    # the restart check off (chapter 10 trains this arm with the whole recipe at ci and asserts that
    # it learns, better than all black and than the nearest neighbour, on fresh off-grid poses)
    small = ["--images-per-batch", 16, "--restart-check-step", 0, "--no-progress"]
    body = ["train", "--dataset", ds_dir, "--out", body_run, "--steps", 80, "--eval-every", 40, *small]
    assert main([str(a) for a in body]) == 0
    ee = ["train", "--dataset", ds_dir, "--out", ee_run, "--target", "ee", "--init-from", body_run, "--steps", 30]
    assert main([str(a) for a in [*ee, "--eval-every", 30, *small]]) == 0
    history = json.loads((body_run / "metrics.json").read_text())["history"]
    assert [h["step"] for h in history] == [40, 80] and all(np.isfinite(h["val_mse"]) for h in history)
    capsys.readouterr()
    sm = load_checkpoint(body_run)
    assert sm.model.config.reach_m == 0.42  # the robot's reach (0.36 m would cut off its gripper)
    assert (
        main(
            [
                "evaluate",
                "--checkpoint",
                str(body_run),
                "--dataset",
                str(ds_dir),
                "--images",
                "6",
                "--out",
                str(tmp_path / "ev.json"),
            ]
        )
        == 0
    )
    ev = json.loads((tmp_path / "ev.json").read_text())
    assert all(np.isfinite(ev[k]["mean"]) for k in ("OM", "NN", "black")) and ev["OM"]["n"] == 6
    res = spiral_experiment_own(
        ee_run,
        load_dataset(ds_dir),
        SpiralConfig(points=3, threshold_poses=2, ik=IKConfig(max_iterations=30, first_starts=1, retry_starts=0)),
        progress=False,
    )
    assert res.to_dict()["robot"] == "desk_arm" and np.isfinite(res.to_dict()["true_error_mm"]["median"])
