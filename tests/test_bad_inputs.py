"""Nothing hangs, nothing crashes, no servo loses its id: bad inputs and faults a user plausibly hits
(descriptions, ingestion, the file system, the serial bus, the book run), each refused in one line
that says what is wrong and what to do, before any work and without losing what was made."""

import json
import os
import shutil
from pathlib import Path

import pytest

from ffksm_lite.cli.main import main
from ffksm_lite.robot.arms import load_robot, make_arm
from ffksm_lite.robot.urdf import RobotDescriptionError, load_urdf

ROOT = Path(__file__).resolve().parents[1]


def _one_line_error(capsys, needle: str) -> str:
    err = capsys.readouterr().err
    assert needle in err, err
    assert "Traceback" not in err, err
    return err


# --- descriptions -----------------------------------------------------------------------------
def _arm2_urdf(tmp_path: Path) -> Path:
    return make_arm("arm2").write_urdf(tmp_path / "arm2.urdf")


def test_a_description_with_two_joints_of_one_name_is_refused_before_the_simulator_sees_it(tmp_path, capsys):
    text = _arm2_urdf(tmp_path).read_text()
    joint = text[text.index('<joint name="') : text.index("</joint>") + len("</joint>")]
    name = joint.split('"')[1]
    # a second joint of the same name, to a new link of its own
    extra = joint.replace(joint.split('child link="')[1].split('"')[0], "extra_link")
    twice = text.replace("</robot>", f'<link name="extra_link"/>\n{extra}\n</robot>')
    bad = tmp_path / "twice.urdf"
    bad.write_text(twice)
    with pytest.raises(RobotDescriptionError, match=f"joint '{name}' is defined twice"):
        load_urdf(bad)
    assert main(["collect", "--urdf", str(bad), "--out", str(tmp_path / "ds"), "--samples", "4", "--no-progress"]) == 2
    _one_line_error(capsys, "is defined twice")
    assert not (tmp_path / "ds" / "manifest.json").exists()


def test_a_mesh_that_is_not_a_mesh_or_scaled_to_nothing_is_refused_when_the_description_is_read(tmp_path):
    text = _arm2_urdf(tmp_path).read_text()
    (tmp_path / "broken.stl").write_text("this is not a mesh\n")
    box = text[text.index("<box ") : text.index("/>", text.index("<box ")) + 2]
    bad = tmp_path / "bad_mesh.urdf"
    bad.write_text(text.replace(box, '<mesh filename="broken.stl"/>', 1))
    with pytest.raises(RobotDescriptionError, match="broken.stl"):
        load_urdf(bad)
    import trimesh

    trimesh.creation.box(extents=(0.01, 0.01, 0.01)).export(tmp_path / "cube.stl")
    zero = tmp_path / "zero_scale.urdf"
    zero.write_text(text.replace(box, '<mesh filename="cube.stl" scale="0 0 0"/>', 1))
    with pytest.raises(RobotDescriptionError, match="non-zero scale"):
        load_urdf(zero)


def test_a_gripper_whose_rigid_links_overlap_at_rest_is_collected(tmp_path):
    """Links joined rigidly (fixed or held joints) may interpenetrate in a published description:
    they cannot move apart, so their contact is no collision."""
    from ffksm_lite.collection.collect import collect_in_sim
    from ffksm_lite.collection.config import CollectConfig

    text = _arm2_urdf(tmp_path).read_text()
    ee = load_urdf(tmp_path / "arm2.urdf").ee_link
    bar = (
        '<link name="gripper_bar"><collision><geometry><box size="0.04 0.04 0.04"/></geometry></collision>'
        '<inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial></link>\n'
        f'<joint name="bar_fixed" type="fixed"><parent link="{ee}"/><child link="gripper_bar"/><origin xyz="0 0 0"/></joint>\n'
        '<link name="gripper_finger"><collision><geometry><box size="0.03 0.03 0.03"/></geometry></collision>'
        '<inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial></link>\n'
        '<joint name="finger_fixed" type="fixed"><parent link="gripper_bar"/><child link="gripper_finger"/>'
        '<origin xyz="0.01 0 0"/></joint>\n'
    )
    path = tmp_path / "gripper.urdf"
    path.write_text(text.replace("</robot>", bar + "</robot>"))
    ds = collect_in_sim(load_urdf(path, ee_link=ee), tmp_path / "ds", CollectConfig(n_samples=6, seed=2), progress=False)
    assert len(ds) == 6


def test_a_robot_in_collision_at_home_is_refused_naming_what_touches(tmp_path, monkeypatch):
    from ffksm_lite.collection.collect import collect_in_sim
    from ffksm_lite.collection.config import CollectConfig, CollectionError
    from ffksm_lite.robot import sim

    monkeypatch.setattr(sim.SimBackend, "in_collision", lambda self, margin_m=0.0: True)
    monkeypatch.setattr(sim.SimBackend, "self_contacts", lambda self: [("link_a", "link_b")])
    with pytest.raises(CollectionError, match="in collision at its home pose .*'link_a' and 'link_b' touch"):
        collect_in_sim(load_robot("arm2"), tmp_path / "ds", CollectConfig(n_samples=4), progress=False)
    assert not (tmp_path / "ds").exists()


# --- planning ---------------------------------------------------------------------------------
def test_planning_in_a_scene_with_no_free_pose_stops_and_says_what_it_tried(tmp_path, capsys):
    scene = tmp_path / "full.json"
    scene.write_text(json.dumps({"boxes": [{"center_m": [0, 0, 0.2], "size_m": [3, 3, 3]}]}))
    argv = ["plan", "--scene", str(scene), "--profile", "ci", "--problems", "1", "--check-configs", "2", "--max-draws", "30"]
    assert main([*argv, "--no-progress"]) == 2
    _one_line_error(capsys, "after 30 random start / goal pairs only 0 of the 1 problems")


@pytest.mark.parametrize(
    "box, why",
    [
        ('{"center_m": [0, 0, NaN], "size_m": [0.1, 0.1, 0.1]}', "finite"),
        ('{"center_m": [0, 0, 0], "size_m": [0.1, 0, 0.1]}', "positive"),
    ],
)
def test_a_scene_box_that_is_not_finite_or_has_no_size_is_refused(tmp_path, box, why):
    from ffksm_lite.tasks.rrt import load_scene

    path = tmp_path / "scene.json"
    path.write_text('{"boxes": [' + box + "]}")
    with pytest.raises(ValueError, match=why):
        load_scene(path)


@pytest.mark.parametrize("margin", ["nan", "-1"])
def test_a_margin_that_is_not_a_length_is_refused_before_any_work(margin, capsys):
    assert main(["plan", "--profile", "ci", "--margin-m", margin, "--no-progress"]) == 2
    _one_line_error(capsys, "margin_m must be >= 0")


# --- the servo bus ----------------------------------------------------------------------------
def test_set_id_refuses_an_id_another_servo_answers_and_a_broadcast_source_on_a_shared_bus(capsys):
    port = "emulated://arm2"
    assert main(["servo", "set-id", "--port", port, "--id", "1", "--new-id", "2", "--timeout-ms", "20"]) == 2
    _one_line_error(capsys, "servo 2 already answers to it")
    assert main(["servo", "set-id", "--port", port, "--id", "254", "--new-id", "5", "--timeout-ms", "20"]) == 2
    _one_line_error(capsys, "needs exactly one servo on the bus")
    assert main(["servo", "set-id", "--port", port, "--id", "4", "--new-id", "9", "--timeout-ms", "20"]) == 0
    assert "servo 4 is now servo 9 (read back)" in capsys.readouterr().out


@pytest.mark.parametrize("seed", range(8))
def test_a_scan_on_a_bus_that_loses_half_its_replies_still_finds_every_servo_and_says_how_sure(seed, capsys):
    port = f"emulated://arm2?drop=0.5&seed={seed}"
    assert main(["servo", "scan", "--port", port, "--max-id", "5", "--timeout-ms", "5"]) == 0
    out = capsys.readouterr()
    assert out.out.strip() == "1 2 3 4"
    assert "went unseen with probability" in out.err


@pytest.mark.parametrize("flags, why", [(["--retries", "-1"], "retries >= 0"), (["--timeout-ms", "0"], "reply timeout")])
def test_bus_settings_that_cannot_work_are_refused(flags, why, capsys):
    assert main(["servo", "scan", "--port", "emulated://arm2", "--max-id", "2", *flags]) == 2
    _one_line_error(capsys, why)


# --- recording and ingestion ------------------------------------------------------------------
@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    path = tmp_path_factory.mktemp("rig") / "rig.json"
    assert main(["servo", "calibrate", "--port", "emulated://arm2", "--out", str(path), "--yes"]) == 0
    return path


@pytest.fixture(scope="module")
def recording(tmp_path_factory, calibration):
    out = tmp_path_factory.mktemp("rec") / "rec"
    argv = ["record", "--port", "emulated://arm2?speed=8", "--calibration", str(calibration), "--out", str(out)]
    assert main([*argv, "--commands", "6", "--no-progress"]) == 0
    return out


def test_a_recording_is_never_overwritten(recording, calibration, capsys):
    before = (recording / "video.avi").read_bytes()
    argv = ["record", "--port", "emulated://arm2?speed=8", "--calibration", str(calibration), "--out", str(recording)]
    assert main([*argv, "--commands", "2", "--no-progress"]) == 2
    _one_line_error(capsys, "already holds a recording")
    assert (recording / "video.avi").read_bytes() == before


@pytest.mark.parametrize("flags, why", [(["--fps", "0"], "fps > 0"), (["--hold-s", "-1"], "hold_s >= 0")])
def test_record_settings_that_cannot_work_are_refused(tmp_path, calibration, flags, why, capsys):
    argv = ["record", "--port", "emulated://arm2?speed=8", "--calibration", str(calibration), "--out", str(tmp_path / "r")]
    assert main([*argv, "--commands", "2", "--no-progress", *flags]) == 2
    _one_line_error(capsys, why)


def _ingest(recording, out, *extra):
    return [
        "ingest",
        "--video",
        str(recording / "video.avi"),
        "--joints",
        str(recording / "joints.csv"),
        "--frame-times",
        str(recording / "frames.csv"),
        "--camera-model",
        str(recording / "camera.json"),
        "--out",
        str(out),
        *extra,
    ]


def test_a_joint_log_covering_part_of_the_video_is_refused_saying_how_much_aligned(recording, tmp_path, capsys):
    short = tmp_path / "short.csv"
    lines = (recording / "joints.csv").read_text().splitlines()
    short.write_text("\n".join(lines[: max(3, len(lines) // 8)]) + "\n")
    argv = _ingest(recording, tmp_path / "ds")
    argv[argv.index("--joints") + 1] = str(short)
    assert main(argv) == 2
    err = _one_line_error(capsys, "frames have a joint reading")
    assert "--min-aligned-share 0" in err
    assert not (tmp_path / "ds" / "manifest.json").exists()


@pytest.mark.parametrize("flags, why", [(["--fps", "0"], "positive number"), (["--fps", "-15"], "positive number")])
def test_ingest_refuses_a_frame_rate_that_is_no_rate(recording, tmp_path, flags, why, capsys):
    argv = [a for a in _ingest(recording, tmp_path / "ds") if a]
    i = argv.index("--frame-times")
    del argv[i : i + 2]
    assert main([*argv, *flags]) == 2
    _one_line_error(capsys, why)


def test_ingest_refuses_a_folder_as_its_video(recording, tmp_path, capsys):
    argv = _ingest(recording, tmp_path / "ds")
    argv[argv.index("--video") + 1] = str(recording)
    assert main(argv) == 2
    _one_line_error(capsys, "a folder, not a video file")


def test_ingest_into_a_folder_another_run_holds_is_refused(recording, tmp_path, capsys):
    from ffksm_lite.runlock import run_lock

    with run_lock(tmp_path / "ds", "ingest"):
        assert main(_ingest(recording, tmp_path / "ds")) == 2
    _one_line_error(capsys, "ds")


# --- the file system and outputs ----------------------------------------------------------------
@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_an_unwritable_out_is_refused_before_any_work(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["plan", "--profile", "ci", "--out", str(ro / "plan.json"), "--no-progress"]) == 2
        _one_line_error(capsys, "cannot be written")
    finally:
        ro.chmod(0o700)


def test_an_out_that_is_a_file_or_a_folder_of_the_wrong_kind_is_refused_before_any_work(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    assert main(["collect", "--robot", "arm2", "--out", str(a_file), "--samples", "4", "--no-progress"]) == 2
    _one_line_error(capsys, "a file, not a folder")
    assert main(["ik", "--profile", "ci", "--out", str(tmp_path), "--no-progress"]) == 2
    _one_line_error(capsys, "a folder, not a file")
    assert main(["ik", "--profile", "ci", "--out", str(a_file / "ik.json"), "--no-progress"]) == 2
    _one_line_error(capsys, "is a file, so nothing can be written under it")


def test_a_file_system_error_during_the_work_is_one_line(tmp_path, monkeypatch, capsys):
    def full_disk(self, path):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(type(make_arm("arm1")), "write_urdf", full_disk)
    assert main(["export-urdf", "--robot", "arm1", "--out", str(tmp_path / "arm1.urdf")]) == 2
    _one_line_error(capsys, "No space left on device")


def test_segment_into_a_dataset_another_run_holds_is_refused(small_dataset, tmp_path, capsys):
    from ffksm_lite.runlock import LOCK_NAME, run_lock

    ds = shutil.copytree(small_dataset.path, tmp_path / "ds", ignore=shutil.ignore_patterns(LOCK_NAME))
    seg = (ds / "segmentation.npz").read_bytes()
    with run_lock(ds, "segment"):
        assert main(["segment", str(ds)]) == 2
    _one_line_error(capsys, "segment")
    assert (ds / "segmentation.npz").read_bytes() == seg
    assert main(["segment", str(ds), "--ee-color", "2", "2", "2"]) == 2
    _one_line_error(capsys, "three values in [0, 1]")
    assert (ds / "segmentation.npz").read_bytes() == seg


# --- training and models ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "flags, why",
    [
        (["--device", "banana"], "device must be auto, cpu, cuda or cuda:N"),
        (["--head-widths", "0"], "whole numbers >= 1"),
        (["--head-widths", "-3"], "whole numbers >= 1"),
    ],
)
def test_training_settings_that_cannot_work_are_refused_before_a_folder_is_claimed(small_dataset, tmp_path, flags, why, capsys):
    out = tmp_path / "run"
    assert main(["train", "--dataset", str(small_dataset.path), "--out", str(out), "--steps", "2", "--no-progress", *flags]) == 2
    _one_line_error(capsys, why)
    assert not (out / "config.json").exists()


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this machine has CUDA")
def test_a_cuda_device_on_a_machine_without_one_is_refused_and_the_retry_on_the_cpu_runs(small_dataset, tmp_path, capsys):
    out = tmp_path / "run"
    base = [
        "train",
        "--dataset",
        str(small_dataset.path),
        "--out",
        str(out),
        "--steps",
        "2",
        "--eval-every",
        "2",
        "--no-progress",
    ]
    tiny = ["--images-per-batch", "2", "--rays-per-image", "8", "--samples-per-ray", "4", "--eval-images", "1", "--bf16", "off"]
    assert main([*base, *tiny, "--device", "cuda"]) == 2
    _one_line_error(capsys, "no CUDA device; use --device cpu")
    assert main([*base, *tiny, "--device", "cpu"]) == 0


def test_torchrun_settings_without_a_rank_are_refused(small_dataset, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.delenv("RANK", raising=False)
    assert main(["train", "--dataset", str(small_dataset.path), "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    _one_line_error(capsys, "RANK is not")


def test_a_whole_body_model_is_refused_as_the_spirals_end_effector(small_dataset, tmp_path, capsys):
    from ffksm_lite.selfmodel.train import train
    from ffksm_lite.selfmodel.train_config import TrainConfig

    tiny = dict(
        images_per_batch=2, rays_per_image=8, samples_per_ray=4, eval_images=1, crop_steps=0, restart_check_step=0, bf16="off"
    )
    train(small_dataset, tmp_path / "body", TrainConfig(steps=2, eval_every=2, warmup_steps=1, **tiny), progress=False)
    argv = [
        "ik",
        "--profile",
        "ci",
        "--checkpoint",
        str(tmp_path / "body"),
        "--dataset",
        str(small_dataset.path),
        "--no-progress",
    ]
    assert main(argv) == 2
    _one_line_error(capsys, "a whole-body model; the spiral needs an end-effector model")


def test_a_checkpoint_with_weights_that_are_not_finite_or_of_a_later_format_is_refused(small_dataset, tmp_path):
    import torch

    from ffksm_lite.selfmodel.checkpoint import CheckpointError, load_checkpoint, read_checkpoint, save_checkpoint
    from ffksm_lite.selfmodel.train import train
    from ffksm_lite.selfmodel.train_config import TrainConfig

    tiny = dict(
        images_per_batch=2, rays_per_image=8, samples_per_ray=4, eval_images=1, crop_steps=0, restart_check_step=0, bf16="off"
    )
    train(small_dataset, tmp_path / "run", TrainConfig(steps=2, eval_every=2, warmup_steps=1, **tiny), progress=False)
    state = read_checkpoint(tmp_path / "run" / "checkpoint.pt", required=("model",))
    assert state["format"] == 1
    name = next(iter(state["model"]))
    state["model"][name] = torch.full_like(state["model"][name], float("nan"))
    save_checkpoint(tmp_path / "nan.pt", state)
    with pytest.raises(CheckpointError, match="weights are not all finite"):
        load_checkpoint(tmp_path / "nan.pt")
    torch.save({**state, "format": 99}, tmp_path / "later.pt")
    with pytest.raises(CheckpointError, match="has format 99"):
        read_checkpoint(tmp_path / "later.pt")


def test_a_mismatch_of_image_size_is_never_allowed_and_both_spellings_of_the_allowance_parse():
    from ffksm_lite.cli.main import build_parser

    args = build_parser().parse_args(["evaluate", "--checkpoint", "c", "--dataset", "d", "--allow-mismatch", "camera,robot"])
    assert args.allow_mismatch == ["camera", "robot"]
    args = build_parser().parse_args(["evaluate", "--checkpoint", "c", "--dataset", "d", "--allow-mismatch", "robot", "camera"])
    assert args.allow_mismatch == ["camera", "robot"]
    with pytest.raises(SystemExit):
        build_parser().parse_args(["evaluate", "--checkpoint", "c", "--dataset", "d", "--allow-mismatch", "image"])


# --- the book run -------------------------------------------------------------------------------
def test_reproduce_refuses_an_only_that_names_no_chapter(tmp_path, capsys):
    assert main(["reproduce", "--profile", "ci", "--out", str(tmp_path / "run"), "--only", "99", "--no-html"]) == 2
    _one_line_error(capsys, "no chapter's name starts with that")
    assert not (tmp_path / "run").exists()


def test_reproduce_into_a_folder_another_book_run_holds_is_refused(tmp_path, capsys):
    from ffksm_lite.runlock import run_lock

    with run_lock(tmp_path / "run", "reproduce"):
        assert main(["reproduce", "--profile", "ci", "--out", str(tmp_path / "run"), "--only", "01", "--no-html"]) == 2
    _one_line_error(capsys, "run")


_INTERRUPTED_BOOK = """
import sys
from pathlib import Path
from ffksm_lite.book import hardware, reproduce
from ffksm_lite.cli.main import main

src = Path(sys.argv[1])
reproduce.notebooks_dir = lambda: src
reproduce.chapter_reads = lambda root=None: {}
hardware.speed_probe = lambda: {"cpu": {"name": "a test's CPU"}, "gemm_gflops_by_threads": {"1": 1.0}}
sys.exit(main(["reproduce", "--profile", "ci", "--out", sys.argv[2], "--jobs", sys.argv[3], "--no-html"]))
"""

_SLOW_CHAPTER = """# ---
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
import os, time
from pathlib import Path
Path(run_dir, "kernel.pid").write_text(str(os.getpid()))
time.sleep(300)
"""


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_ctrl_c_on_a_book_run_is_one_line_and_stops_its_kernels(tmp_path, jobs):
    """The terminal's Ctrl-C (SIGINT to the whole foreground process group) while a chapter's cell
    runs: one line saying what is kept, exit 130, and no kernel left running."""
    import signal
    import subprocess
    import sys
    import time

    src, run = tmp_path / "notebooks", tmp_path / "run"
    src.mkdir()
    (src / "01_slow.py").write_text(_SLOW_CHAPTER)
    proc = subprocess.Popen(
        [sys.executable, "-c", _INTERRUPTED_BOOK, str(src), str(run), jobs],
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's foreground job has
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    pid_file, deadline = run / "kernel.pid", time.monotonic() + 120
    while not pid_file.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert pid_file.exists(), "the chapter's cell never started"
    time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "never retrieved" not in err, err
    assert err.strip().splitlines()[-1].startswith("interrupted; chapters that finished are kept"), err
    time.sleep(1)
    with pytest.raises(ProcessLookupError):
        os.kill(int(pid_file.read_text()), 0)


def test_a_stuck_collection_says_once_that_what_was_collected_is_kept(tmp_path, monkeypatch, capsys):
    from ffksm_lite.collection import collect as collect_module
    from ffksm_lite.collection.config import CollectionError

    def stuck(*a, **k):
        raise CollectionError("x: collection failed (worker 0: stuck); what was collected is kept, run again to resume")

    monkeypatch.setattr(collect_module, "collect_in_sim", stuck)
    import ffksm_lite.cli.data as data_verbs

    monkeypatch.setattr(data_verbs, "collect_in_sim", stuck, raising=False)
    assert main(["collect", "--robot", "arm2", "--out", str(tmp_path / "ds"), "--samples", "4", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("kept") == 1, err


def test_every_fault_above_keeps_its_promise_in_the_decisions_page():
    text = (ROOT / "book" / "decisions.md").read_text()
    for verb in ("ingest", "record", "segment", "reproduce"):
        assert f"`{verb}`" in text, f"book/decisions.md does not say what {verb} promises about concurrent runs"
