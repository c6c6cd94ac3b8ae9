"""Nothing lost, nothing silently wrong, no code from a file: one test per finding of the reliability
issue (crafted checkpoints, concurrent and orphaned collections, interrupted training, settings
checked before the work, a noisy servo bus, mismatched cameras, descriptions that are no tree,
portable datasets, damaged inputs, calibrated tick moves, bad counts and angles)."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from ffksm_lite.cli.main import main
from ffksm_lite.collection.collect import collect_in_sim
from ffksm_lite.collection.config import CollectConfig, CollectionMismatchError
from ffksm_lite.collection.dataset import load_dataset
from ffksm_lite.collection.records import CorruptFileError
from ffksm_lite.runlock import LOCK_NAME, RunFolderBusyError, run_lock
from ffksm_lite.selfmodel.checkpoint import CheckpointError, load_checkpoint, read_checkpoint
from ffksm_lite.selfmodel.train import TrainingDiverged, TrainingInterrupted, train
from ffksm_lite.selfmodel.train_config import TrainConfig

TINY = dict(
    images_per_batch=4,
    rays_per_image=16,
    samples_per_ray=8,
    eval_images=2,
    crop_steps=0,
    restart_check_step=0,
    warmup_steps=2,
    bf16="off",
)


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory, small_dataset):
    """A 4-step model of the small dataset (the setup every mismatch is measured against)."""
    run = tmp_path_factory.mktemp("tiny") / "run"
    train(small_dataset, run, TrainConfig(steps=4, eval_every=4, **TINY), progress=False)
    return run


def _copy(ds, dst: Path) -> Path:
    shutil.copytree(ds.path, dst, ignore=shutil.ignore_patterns(LOCK_NAME))
    return dst


def _rewrite_manifest(folder: Path, edit) -> None:
    m = json.loads((folder / "manifest.json").read_text())
    edit(m)
    (folder / "manifest.json").write_text(json.dumps(m))


# 1. A checkpoint file can run code -------------------------------------------------------------
class _Exploit:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_crafted_checkpoint_runs_no_code_anywhere(tmp_path, small_dataset, tiny_model, capsys):
    marker = tmp_path / "pwned"
    state = torch.load(tiny_model / "checkpoint.pt", weights_only=True)
    state["history"] = [_Exploit(marker)]
    evil = tmp_path / "evil.pt"
    torch.save(state, evil)
    torch.load(evil, weights_only=False)  # the probe is real: a full unpickle runs the command
    assert marker.exists()
    marker.unlink()

    with pytest.raises(CheckpointError, match=r"evil\.pt: holds objects other than tensors and plain data"):
        load_checkpoint(evil)
    assert main(["evaluate", "--checkpoint", str(evil), "--dataset", str(small_dataset.path), "--split", "val"]) == 2
    assert (
        main(
            [
                "train",
                "--dataset",
                str(small_dataset.path),
                "--out",
                str(tmp_path / "ft"),
                "--init-from",
                str(evil),
                "--steps",
                "2",
                "--no-progress",
            ]
        )
        == 2
    )
    resumed = tmp_path / "resume"
    resumed.mkdir()
    shutil.copy(evil, resumed / "checkpoint.pt")
    with pytest.raises(CheckpointError, match="holds objects other than tensors"):
        train(small_dataset, resumed, TrainConfig(steps=4, eval_every=4, **TINY), progress=False)
    assert "holds objects other than tensors and plain data" in capsys.readouterr().err
    assert not marker.exists()


def test_the_books_checkpoints_load_as_plain_data(tiny_model):
    from ffksm_lite.paths import shipped_dir
    from ffksm_lite.selfmodel.shipped import RECIPES, load_shipped

    read_checkpoint(tiny_model / "checkpoint.pt", required=("model", "optimizer", "rng", "trained_on"))
    for name in RECIPES:
        if (shipped_dir() / name / "model.pt").exists():
            sm, _ = load_shipped(name)
            assert sm.trained_on["robot"]["name"] in ("arm1", "arm2")


# 2. Two collections in one folder ----------------------------------------------------------------
def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d.name))
    return out


def _gone(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return True
    return state in ("Z", "X")  # a zombie has stopped; only its exit status is left to reap


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find the worker processes")
def test_a_second_collection_is_refused_and_orphaned_workers_stop(tmp_path, arm2, capsys, collection_in_another_process):
    cfg = CollectConfig(n_samples=240, seed=4, workers=2)
    out = tmp_path / "ds"
    proc = collection_in_another_process(out, 240, 4, records=5)
    try:
        workers = [p for p in _children(proc.pid) if not _gone(p)]
        assert len(workers) >= 2, "the collection's workers did not start"
        with pytest.raises(RunFolderBusyError, match=rf"being written by `collect` \(pid {proc.pid} on "):
            collect_in_sim(arm2, out, cfg, progress=False)
        assert main(["collect", "--out", str(out), "--samples", "240", "--seed", "4", "--no-progress"]) == 2
        assert f"pid {proc.pid}" in capsys.readouterr().err
        os.kill(proc.pid, signal.SIGKILL)  # the main process only: its workers must notice and stop
        proc.wait()
        deadline = time.time() + 20
        while time.time() < deadline and not all(_gone(w) for w in workers):
            time.sleep(0.1)
        assert all(_gone(w) for w in workers), "worker processes outlived their parent"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert not (out / "manifest.json").exists(), "the collection finished before it could be interrupted"
    ds = collect_in_sim(arm2, out, cfg, progress=False)
    assert len(ds) == 240 and len(np.unique(ds.command_index)) == 240


def test_a_stale_lock_is_taken_over_and_a_live_one_refused(tmp_path, caplog):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / LOCK_NAME).write_text(json.dumps({"pid": 999999999, "host": "elsewhere", "verb": "train"}))
    with caplog.at_level("INFO"), run_lock(folder, "train"):
        assert "which is no longer running" in caplog.text
        holder = subprocess.run(
            [sys.executable, "-c", f"from ffksm_lite.runlock import run_lock\nwith run_lock({str(folder)!r}, 'collect'): pass\n"],
            capture_output=True,
            text=True,
        )
        assert holder.returncode != 0 and f"being written by `train` (pid {os.getpid()}" in holder.stderr
    with run_lock(folder, "collect"):  # released at the end of the block
        pass


# 3. Ctrl-C during training -------------------------------------------------------------------------
def test_ctrl_c_at_step_26_of_300_saves_and_resumes_at_26(tmp_path, small_dataset, caplog):
    cfg = TrainConfig(steps=300, eval_every=100, checkpoint_every=1000, **TINY)
    full = train(small_dataset, tmp_path / "full", cfg, progress=False)

    def ctrl_c(step, loss):
        if step == 26:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(TrainingInterrupted, match="interrupted by SIGINT at step 26 of 300") as exc:
        train(small_dataset, tmp_path / "run", cfg, progress=False, callback=ctrl_c)
    assert exc.value.step == 26 and read_checkpoint(tmp_path / "run" / "checkpoint.pt", required=("step",))["step"] == 26
    with caplog.at_level("INFO"):
        resumed = train(small_dataset, tmp_path / "run", cfg, progress=False)
    assert "resuming at step 26" in caplog.text
    for a, b in zip(full.model.state_dict().values(), resumed.model.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)


def test_a_nan_loss_stops_with_its_step_and_keeps_the_last_good_checkpoint(tmp_path, small_dataset, monkeypatch):
    from ffksm_lite.selfmodel.distributed import BatchRenderer

    cfg = TrainConfig(steps=40, eval_every=1000, checkpoint_every=10, **TINY)
    plain_forward = BatchRenderer.forward
    calls = {"n": 0}

    def nan_at_step_25(self, *args):
        calls["n"] += 1
        pix = plain_forward(self, *args)
        return pix * float("nan") if calls["n"] == 25 else pix

    monkeypatch.setattr(BatchRenderer, "forward", nan_at_step_25)
    with pytest.raises(TrainingDiverged, match="diverged at step 25: the loss is nan; the checkpoint of step 20") as exc:
        train(small_dataset, tmp_path / "run", cfg, progress=False)
    assert exc.value.saved_step == 20
    state = read_checkpoint(tmp_path / "run" / "checkpoint.pt", required=("step", "model"))
    assert state["step"] == 20 and all(torch.isfinite(v).all() for v in state["model"].values())
    assert "--init-from" in str(exc.value)


def test_an_end_effector_recipe_on_data_without_end_effector_pixels_says_so(tmp_path, small_dataset):
    import dataclasses

    unpainted = dataclasses.replace(small_dataset, ee_mask=np.zeros_like(small_dataset.ee_mask))
    with pytest.raises(ValueError, match="not one end-effector pixel .* painted blue"):
        train(unpainted, tmp_path / "run", TrainConfig(steps=5, target="ee", **TINY), progress=False)
    assert not (tmp_path / "run" / "checkpoint.pt").exists()
    assert not (tmp_path / "run" / "config.json").exists()  # a rerun after repainting is not "another dataset"


def test_checkpoints_come_by_wall_time_too(tmp_path, small_dataset):
    seen = {}

    def look(step, loss):
        if step == 20:
            seen["step"] = read_checkpoint(tmp_path / "run" / "checkpoint.pt", required=("step",))["step"]

    cfg = TrainConfig(steps=30, eval_every=1000, checkpoint_every=1000, checkpoint_every_s=1e-6, **TINY)
    train(small_dataset, tmp_path / "run", cfg, progress=False, callback=look)
    assert seen["step"] == 19  # saved after every step by time, the step-20 one right after this callback


def test_sigterm_to_the_train_command_saves_and_says_how_to_resume(tmp_path, small_dataset):
    run = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "ffksm_lite",
        "train",
        "--dataset",
        str(small_dataset.path),
        "--out",
        str(run),
        "--steps",
        "100000",
        "--images-per-batch",
        "4",
        "--rays-per-image",
        "16",
        "--samples-per-ray",
        "8",
        "--eval-every",
        "100000",
        "--checkpoint-every",
        "100000",
        "--restart-check-step",
        "0",
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (run / "config.json").exists():
        time.sleep(0.1)
    time.sleep(3.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    step = read_checkpoint(run / "checkpoint.pt", required=("step",))["step"]
    assert step > 0 and f"interrupted by SIGTERM at step {step} of 100000" in err and "run the same command again" in err


# 4. Settings checked before the work ---------------------------------------------------------------
def test_bad_settings_are_refused_before_any_babbling(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["collect", "--out", str(out), "--samples", "20", "--test-fraction", "1.5", "--no-progress"]) == 2
    assert "test_fraction and val_fraction must be in [0, 1)" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(ValueError, match="leave no training sample"):
        CollectConfig(n_samples=4, test_fraction=0.5, val_fraction=0.9)
    with pytest.raises(ValueError, match="eval_every must be >= 1"):
        TrainConfig(eval_every=0)
    assert main(["train", "--dataset", "x", "--out", "y", "--eval-every", "0"]) == 2  # refused before the dataset is read
    assert "eval_every must be >= 1, got 0" in capsys.readouterr().err


def test_other_settings_are_named_and_other_splits_resplit_a_finished_collection(tmp_path, arm2, small_dataset, tiny_model):
    out = tmp_path / "ds"
    cfg = CollectConfig(n_samples=12, seed=5)
    ds = collect_in_sim(arm2, out, cfg, progress=False)
    with pytest.raises(CollectionMismatchError, match=r"config\.seed: 5 there, 6 asked"):
        collect_in_sim(arm2, out, CollectConfig(n_samples=12, seed=6), progress=False)
    again = collect_in_sim(arm2, out, CollectConfig(n_samples=12, seed=5, test_fraction=0.5, val_fraction=0.0), progress=False)
    np.testing.assert_array_equal(again.angles_deg, ds.angles_deg)
    assert again.manifest["splits"]["test"] == 6 and again.manifest["splits"]["val"] == 0
    assert again.manifest["collection"]["config"]["test_fraction"] == 0.5
    assert load_dataset(out).manifest["splits"] == again.manifest["splits"]  # checksums agree with the new arrays
    with pytest.raises(ValueError, match=r"train_config\.steps: 4 there, 5 asked"):
        train(small_dataset, tiny_model, TrainConfig(steps=5, eval_every=4, **TINY), progress=False)


# 5. servo scan on a noisy bus ----------------------------------------------------------------------
def test_scan_retries_a_noisy_bus_and_fails_loudly_on_bad_replies(capsys):
    from ffksm_lite.rig.bus import BusConfig, LXBus

    def single_try(seed):
        with LXBus(f"emulated://arm2?drop=0.3&seed={seed}", BusConfig(timeout_s=0.01, retries=0)) as bus:
            return bus.scan_report(range(0, 6), max_tries=1).found

    assert any(len(single_try(seed)) < 4 for seed in range(5))  # a single try misses servos on such a bus
    noisy = "emulated://arm2?drop=0.3&seed=2"
    assert main(["servo", "scan", "--port", noisy, "--max-id", "5", "--timeout-ms", "10", "--retries", "4"]) == 0
    out = capsys.readouterr()
    assert out.out.strip() == "1 2 3 4" and "4 answered, 0 bad replies" in out.err
    assert "went unseen with probability 0.0009" in out.err  # silent ids asked again until the default 0.001
    assert main(["servo", "scan", "--port", "emulated://arm2?corrupt=0.9&seed=1", "--max-id", "5", "--timeout-ms", "10"]) == 1
    err = capsys.readouterr().err
    assert "bad replies" in err and "error: the bus gave bad replies" in err


# 6. The camera, image size and robot must match -----------------------------------------------------
@pytest.fixture(scope="module")
def other_setups(tmp_path_factory, arm2):
    from ffksm_lite.robot.arms import load_robot
    from ffksm_lite.robot.sim import SceneConfig

    root = tmp_path_factory.mktemp("setups")
    cfg = CollectConfig(n_samples=12, seed=3)
    return {
        "camera": collect_in_sim(arm2, root / "far", cfg, SceneConfig(camera_distance_m=1.2), progress=False),
        "image": collect_in_sim(arm2, root / "small", cfg, SceneConfig(width=64, height=64), progress=False),
        "robot": collect_in_sim(load_robot("arm1"), root / "arm1", cfg, progress=False),
    }


@pytest.mark.parametrize(
    "what, says",
    [
        ("camera", "T_world_cam"),
        ("image", "images of 100x100 in training, 64x64 here"),
        ("robot", "trained on 'arm2', this is 'arm1'"),
    ],
)
def test_a_dataset_from_another_setup_is_refused_or_warned(
    tmp_path, small_dataset, tiny_model, other_setups, what, says, capsys, caplog
):
    from ffksm_lite.selfmodel.evaluate import evaluate_model
    from ffksm_lite.selfmodel.view import SetupMismatchError

    sm, other = load_checkpoint(tiny_model), other_setups[what]
    with pytest.raises(SetupMismatchError, match=says):
        evaluate_model(sm, small_dataset, other, split=None, allow_overlap=True)
    with pytest.raises(SetupMismatchError, match=f"--init-from .*{says}"):
        train(other, tmp_path / "ft", TrainConfig(steps=2, eval_every=2, **TINY), init_from=tiny_model, progress=False)
    assert (
        main(["evaluate", "--checkpoint", str(tiny_model), "--dataset", str(other.path), "--split", "all", "--allow-overlap"])
        == 2
    )
    err = capsys.readouterr().err
    # a camera or robot change can be allowed; a model cannot render another image size at all
    assert ("use data of the model's image size" if what == "image" else f"--allow-mismatch {what}") in err, err
    if what != "image":
        with caplog.at_level("WARNING"):
            evaluate_model(sm, small_dataset, other, split=None, allow_overlap=True, allow_mismatch=(what,))
        assert f"{what} differs from the model's training data (allowed)" in caplog.text


# 7. A description that is no tree ---------------------------------------------------------------------
def test_a_link_with_two_parents_or_a_cycle_is_refused_at_once(arm2):
    from ffksm_lite.robot.urdf import RobotDescriptionError, parse_urdf

    text = arm2.urdf_text
    pitch = next(j for j in arm2.joints if j.name == arm2.joint_names[1])
    extra = f'<joint name="loop" type="fixed"><parent link="{arm2.ee_link}"/><child link="{pitch.child}"/></joint>'
    t0 = time.perf_counter()
    with pytest.raises(RobotDescriptionError, match=rf"link '{pitch.child}' is the child of 2 joints"):
        parse_urdf(text.replace("</robot>", extra + "</robot>"))
    assert time.perf_counter() - t0 < 5
    loop = (
        '<link name="a"/><link name="b"/><joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>'
        '<joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>'
    )
    with pytest.raises(RobotDescriptionError, match=r"links \['a', 'b'\] are not reachable from the root link"):
        parse_urdf(text.replace("</robot>", loop + "</robot>"))


# 8. Datasets are self-contained ----------------------------------------------------------------------
def test_a_dataset_of_a_meshed_robot_loads_from_another_folder(tmp_path):
    import trimesh

    from ffksm_lite.robot.arms import make_arm
    from ffksm_lite.robot.sim import SimBackend
    from ffksm_lite.robot.urdf import load_urdf

    src = tmp_path / "description"
    (src / "meshes").mkdir(parents=True)
    trimesh.creation.box(extents=(0.039, 0.039, 0.039)).export(src / "meshes" / "ee.stl")
    text = make_arm("arm2").to_urdf().replace('<box size="0.039 0.039 0.039"/>', '<mesh filename="meshes/ee.stl"/>')
    (src / "arm.urdf").write_text(text)
    robot = load_urdf(src / "arm.urdf", ee_link="end_effector")
    collect_in_sim(robot, tmp_path / "ds", CollectConfig(n_samples=6, seed=1), progress=False)
    moved = tmp_path / "elsewhere" / "ds"
    shutil.move(tmp_path / "ds", moved)
    shutil.rmtree(src)  # the original description is gone
    ds = load_dataset(moved)
    assert ds.manifest["robot"]["urdf_sha256"] == robot.urdf_sha256  # the identity is the description as given
    assert any(f.startswith("meshes/") for f in ds.manifest["files"])
    with SimBackend(ds.robot) as sim:
        assert sim.capture().ground_truth.ee_mask.sum() > 0
    next((moved / "meshes").iterdir()).unlink()
    with pytest.raises(CorruptFileError, match=r"meshes/00_ee\.stl: listed in the manifest but missing"):
        load_dataset(moved)


# 9. One line instead of a traceback ------------------------------------------------------------------
@pytest.mark.parametrize("key", ["image", "camera", "robot", "collection"])
def test_a_manifest_without_an_entry_is_refused_naming_it(tmp_path, small_dataset, key):
    ds_dir = _copy(small_dataset, tmp_path / "ds")
    _rewrite_manifest(ds_dir, lambda m: m.pop(key))
    with pytest.raises(CorruptFileError, match=rf"manifest\.json: lacks the entry '{key}'"):
        load_dataset(ds_dir)


def test_a_manifest_without_a_checksum_is_refused(tmp_path, small_dataset):
    ds_dir = _copy(small_dataset, tmp_path / "ds")
    _rewrite_manifest(ds_dir, lambda m: m["files"].pop("arrays.npz"))
    with pytest.raises(CorruptFileError, match=r"lacks the checksum of files\.arrays\.npz"):
        load_dataset(ds_dir)


def _rewrite_arrays(ds_dir: Path, edit) -> None:
    from ffksm_lite.collection.dataset import _npz_bytes
    from ffksm_lite.files import sha256_file

    with np.load(ds_dir / "arrays.npz") as z:
        a = {k: z[k] for k in z.files}
    edit(a)
    (ds_dir / "arrays.npz").write_bytes(_npz_bytes(a))
    sha = sha256_file(ds_dir / "arrays.npz")
    _rewrite_manifest(ds_dir, lambda m: m["files"].update({"arrays.npz": sha}))


def test_unknown_split_codes_and_impossible_angles_are_refused(tmp_path, small_dataset):
    codes = _copy(small_dataset, tmp_path / "codes")
    _rewrite_arrays(codes, lambda a: a.update(split=np.full_like(a["split"], 7)))
    with pytest.raises(CorruptFileError, match=r"split holds codes \[7\]"):
        load_dataset(codes)
    angles = _copy(small_dataset, tmp_path / "angles")
    _rewrite_arrays(angles, lambda a: a["angles_deg"].__setitem__((3, 2), 1e6))
    with pytest.raises(CorruptFileError, match="1 samples hold angles outside the robot's limits plus 0.5 deg"):
        load_dataset(angles)


def test_damaged_checkpoints_are_refused_naming_the_file(tmp_path, small_dataset, tiny_model):
    run = tmp_path / "run"
    shutil.copytree(tiny_model, run, ignore=shutil.ignore_patterns(LOCK_NAME))
    ckpt = run / "checkpoint.pt"
    data = ckpt.read_bytes()
    ckpt.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=r"checkpoint\.pt: not a readable checkpoint, perhaps truncated"):
        train(small_dataset, run, TrainConfig(steps=4, eval_every=4, **TINY), progress=False)
    state = torch.load(tiny_model / "checkpoint.pt", weights_only=True)
    state.pop("model_config")
    torch.save(state, tmp_path / "no_config.pt")
    with pytest.raises(CheckpointError, match=r"no_config\.pt: lacks 'model_config'"):
        load_checkpoint(tmp_path / "no_config.pt")


# 10. servo move --ticks with a calibration ----------------------------------------------------------
def test_a_tick_move_outside_the_calibrated_limits_is_refused(tmp_path, capsys):
    cal = tmp_path / "rig.json"
    assert main(["servo", "calibrate", "--port", "emulated://arm2", "--out", str(cal), "--yes"]) == 0
    capsys.readouterr()
    assert main(["servo", "move", "--port", "emulated://arm2", "--id", "2", "--ticks", "10", "--calibration", str(cal)]) == 2
    err = capsys.readouterr().err
    assert "--ticks 10: joint" in err and "outside its limits [-90, 90] deg" in err
    from ffksm_lite.rig.calibration import load_calibration

    edge = str(load_calibration(cal).joints[1].to_ticks(90.0))
    assert (
        main(
            [
                "servo",
                "move",
                "--port",
                "emulated://arm2",
                "--id",
                "2",
                "--ticks",
                edge,
                "--calibration",
                str(cal),
                "--time-ms",
                "100",
            ]
        )
        == 0
    )  # the tick --deg 90 sends is accepted as ticks too


# 11. Counts ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", ["0", "-1"])
def test_evaluate_refuses_no_images(n, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["evaluate", "--checkpoint", "c", "--dataset", "d", "--images", n])
    assert exit_.value.code == 2 and "expected a whole number >= 1" in capsys.readouterr().err


# The cases around the fixes above ------------------------------------------------------------------
def test_an_interrupted_resplit_leaves_a_consistent_dataset(tmp_path, small_dataset, caplog):
    from ffksm_lite.collection.dataset import PENDING, resplit_dataset

    ds_dir = _copy(small_dataset, tmp_path / "ds")
    before = load_dataset(ds_dir)
    resplit_dataset(ds_dir, 0.5, 0.0)
    after = load_dataset(ds_dir)
    assert after.manifest["splits"]["test"] == 30 and not (ds_dir / PENDING).exists()
    # a crash after the pending manifest was written, before the file: dropped, the dataset as it was
    (ds_dir / PENDING).write_text(json.dumps({**after.manifest, "files": {**after.manifest["files"], "arrays.npz": "0" * 64}}))
    with caplog.at_level("WARNING"):
        np.testing.assert_array_equal(load_dataset(ds_dir).split, after.split)
    assert "dropped an interrupted update" in caplog.text and not (ds_dir / PENDING).exists()
    assert len(before) == len(after)


def test_dropping_a_setting_on_the_rerun_is_named(tmp_path, small_dataset):
    cfg = TrainConfig(steps=2, eval_every=2, **TINY)
    train(small_dataset, tmp_path / "run", cfg, progress=False, train_images=10)
    with pytest.raises(ValueError, match=r"train_images: 10 there, None asked"):
        train(small_dataset, tmp_path / "run", cfg, progress=False)


def test_fine_tuning_uses_the_datasets_geometry_and_resumes_without_its_init_file(tmp_path, tiny_model, other_setups):
    far = other_setups["camera"]
    init = tmp_path / "init.pt"
    shutil.copy(tiny_model / "checkpoint.pt", init)
    cfg = TrainConfig(steps=4, eval_every=2, checkpoint_every=2, **TINY)

    def stop(step, loss):
        if step == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(far, tmp_path / "ft", cfg, init_from=init, progress=False, allow_mismatch=("camera",), callback=stop)
    init.unlink()  # a resumed run needs only its own checkpoint
    sm = train(far, tmp_path / "ft", cfg, init_from=init, progress=False, allow_mismatch=("camera",))
    assert sm.geometry.camera.to_dict() == far.camera.to_dict()  # rays from the camera that took the images
    assert load_checkpoint(tmp_path / "ft").trained_on["camera"] == far.manifest["camera"]


def test_numpy_scalars_in_a_checkpoint_become_plain_numbers(tmp_path):
    from ffksm_lite.selfmodel.checkpoint import save_checkpoint

    save_checkpoint(tmp_path / "c.pt", {"model": {}, "model_config": {}, "loss": np.float64(0.5), "n": np.int64(3)})
    state = read_checkpoint(tmp_path / "c.pt")
    assert type(state["loss"]) is float and type(state["n"]) is int


def test_a_missing_collision_mesh_is_refused_when_the_description_is_read(tmp_path):
    from ffksm_lite.robot.arms import make_arm
    from ffksm_lite.robot.urdf import RobotDescriptionError, load_urdf

    text = make_arm("arm2").to_urdf()
    marker = '<box size="0.039 0.039 0.039"/>'
    i = text.index(marker, text.index(marker) + 1)  # the second: the end effector's collision shape
    (tmp_path / "arm.urdf").write_text(text[:i] + '<mesh filename="gone.stl"/>' + text[i + len(marker) :])
    with pytest.raises(RobotDescriptionError, match=r"mesh file 'gone.stl' not found"):
        load_urdf(tmp_path / "arm.urdf", ee_link="end_effector")


def test_a_dataset_has_no_manifest_until_every_file_it_lists_is_written(tmp_path, small_dataset, monkeypatch):
    from ffksm_lite.collection import dataset as dataset_mod
    from ffksm_lite.collection.dataset import DatasetNotFinishedError, finish_dataset
    from ffksm_lite.collection.segment import SegmentConfig

    with np.load(small_dataset.path / "arrays.npz") as z:
        arrays = {k: z[k] for k in z.files}
    manifest = {k: small_dataset.manifest[k] for k in ("camera", "scene", "collection", "splits_seed")}
    written = []
    real = dataset_mod.atomic_write_bytes

    def crash_after_arrays(path, data):
        written.append(Path(path).name)
        if Path(path).name == "segmentation.npz":
            raise KeyboardInterrupt  # interrupted after arrays.npz, before the segmentation and the manifest
        return real(path, data)

    monkeypatch.setattr(dataset_mod, "atomic_write_bytes", crash_after_arrays)
    with pytest.raises(KeyboardInterrupt):
        finish_dataset(tmp_path / "ds", manifest, small_dataset.robot, arrays, SegmentConfig())
    assert written == ["arrays.npz", "segmentation.npz"]
    with pytest.raises(DatasetNotFinishedError):
        load_dataset(tmp_path / "ds")


def test_a_capture_read_outside_the_limits_is_dropped_not_kept(tmp_path, arm2, caplog):
    from ffksm_lite.collection.collect import collect
    from ffksm_lite.robot.sim import SimBackend

    class Drifting(SimBackend):
        """The simulator, whose reading taken with the 3rd frame lies 5 deg past a joint limit."""

        frames = 0

        def capture(self):
            cap = super().capture()
            Drifting.frames += 1
            if Drifting.frames == 4:  # the first capture sizes the layout
                angles = cap.angles_deg.copy()
                angles[0] = arm2.limits_deg[0, 1] + 5.0
                cap = type(cap)(cap.rgb, angles, cap.time_s, cap.ground_truth)
            return cap

    cfg = CollectConfig(n_samples=8, seed=2)
    with Drifting(arm2) as sim, caplog.at_level("WARNING"):
        ds = collect(sim, arm2, tmp_path / "ds", cfg, sim.camera.to_dict(), sim.scene.to_dict(), progress=False)
    assert len(ds) == 8 and "lie outside the limits; dropped" in caplog.text
    assert np.all(ds.angles_deg <= arm2.limits_deg[:, 1] + cfg.tol_deg)
