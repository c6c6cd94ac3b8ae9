"""The real-rig path against the emulator: collection with the feedback loop, faults, video ingestion."""

import numpy as np
import pytest

from ffksm_lite.collection.collect import collect
from ffksm_lite.collection.config import CollectConfig
from ffksm_lite.collection.records import KIND_SAMPLE, RecordLayout, scan
from ffksm_lite.collection.segment import mask_iou
from ffksm_lite.rig.arm import ServoArmBackend
from ffksm_lite.rig.bus import ServoBusError
from ffksm_lite.rig.calibration import load_calibration
from ffksm_lite.rig.cameras import Camera, CameraBase, CameraError, EmulatorCamera
from ffksm_lite.rig.collect import RigSetup, collect_on_rig, open_rig, simulator_truth
from ffksm_lite.rig.video import IngestConfig, JointLog, ingest_video, read_joint_log, record_session, still_frames
from ffksm_lite.robot.arms import load_robot

ROOM = "emulated://arm2?speed=4&clutter=1&lighting=0.05"


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    """The rig's calibration, made the way a rig owner makes it (``servo calibrate`` at the zero pose)."""
    from ffksm_lite.cli.main import main

    path = tmp_path_factory.mktemp("rig") / "rig.json"
    assert main(["servo", "calibrate", "--port", "emulated://arm2", "--out", str(path), "--yes"]) == 0
    return load_calibration(path)


def _logged(out):
    import json

    head = json.loads((out / "collection" / "collect.json").read_text())
    return scan(out / "collection" / "samples.rec", RecordLayout(**head["layout"]))[0]


def test_rig_collection_on_the_emulator_segments_like_the_simulators_truth(tmp_path, calibration):
    robot = load_robot("arm2")
    ds = collect_on_rig(RigSetup(ROOM, calibration), robot, tmp_path / "ds", CollectConfig(n_samples=30, seed=3), progress=False)
    assert len(ds) == 30 and ds.gt_body is None  # a rig has no ground truth ...
    assert ds.manifest["scene"]["kind"] == "rig" and ds.manifest["camera"]["width"] == 100
    body, ee = simulator_truth(robot, ds.angles_deg)  # ... the emulator's simulator has
    assert mask_iou(ds.body_mask, body).mean() >= 0.9  # clutter, lighting drift and noise removed by the median
    assert mask_iou(ds.ee_mask, ee).mean() >= 0.9
    np.testing.assert_allclose(ds.angles_deg, ds.angles_cmd_deg, atol=0.5)  # captured within the tolerance


def test_a_servo_dying_mid_collection_stops_cleanly_and_the_run_resumes(tmp_path, calibration):
    robot, out = load_robot("arm2"), tmp_path / "ds"
    cfg = CollectConfig(n_samples=16, seed=4)
    with pytest.raises(ServoBusError, match="servo 3"):
        collect_on_rig(RigSetup("emulated://arm2?speed=4&kill=3:1500", calibration), robot, out, cfg, progress=False)
    before = [r for r in _logged(out) if r.kind == KIND_SAMPLE]
    assert 0 < len(before) < 16
    ds = collect_on_rig(RigSetup("emulated://arm2?speed=4", calibration), robot, out, cfg, progress=False)
    assert len(ds) == 16
    np.testing.assert_array_equal(ds.rgb[: len(before)], np.stack([r.rgb for r in before]))  # nothing lost or changed
    np.testing.assert_array_equal(ds.angles_deg[: len(before)], np.stack([r.reached_deg for r in before]))


class _FailingCamera(CameraBase):
    """The emulated camera, until it stops giving frames after ``frames`` reads."""

    def __init__(self, backend, frames):
        self.camera, self.left = EmulatorCamera(backend, fail=0.0), frames

    def read(self):
        self.left -= 1
        if self.left < 0:
            raise CameraError("test camera: no frame after 3 tries")
        return self.camera.read()


def test_a_camera_without_frames_stops_collection_with_the_samples_intact(tmp_path, calibration):
    robot, out = load_robot("arm2"), tmp_path / "ds"
    cfg = CollectConfig(n_samples=10, seed=5)
    with ServoArmBackend("emulated://arm2?speed=4", calibration) as arm:
        arm.camera = _FailingCamera(arm, frames=6)
        assert isinstance(arm.camera, Camera)
        cam = arm.bus.port.emulator.sim.camera.to_dict()
        with pytest.raises(CameraError, match="no frame"):
            collect(arm, robot, out, cfg, cam, {"kind": "rig"}, progress=False)
        bus = arm.bus
    assert not bus.port.is_open  # the backend closed the port on the way out
    assert len([r for r in _logged(out) if r.kind == KIND_SAMPLE]) == 5  # the first grab sizes the layout, 5 samples kept
    with ServoArmBackend("emulated://arm2?speed=4", calibration) as arm:
        arm.camera = EmulatorCamera(arm)
        ds = collect(arm, robot, out, cfg, cam, {"kind": "rig"}, progress=False)
    assert len(ds) == 10


def test_still_frames_drops_motion_gaps_and_keeps_one_frame_per_pose():
    t_log = np.arange(0.0, 3.0, 0.05)
    q = np.zeros((len(t_log), 4))
    q[t_log >= 1.0, 1] = np.clip((t_log[t_log >= 1.0] - 1.0) * 30.0, 0, 9.0)  # moves 9 deg over 1.0..1.3 s
    joints = JointLog(t_log, q)
    frames = np.arange(0.0, 3.4, 0.1)  # the last 4 (3.0 s on) come after the log ends (2.95 s)
    keep, period, stats = still_frames(frames, joints, IngestConfig(per_still=1))
    assert stats["still_periods"] == 2 and len(keep) == 2 and list(period) == [0, 1]
    assert stats["unaligned"] == 4 and stats["moving"] >= 3
    assert 0.3 < frames[keep[0]] < 0.7 and 1.8 < frames[keep[1]] < 2.6  # the middle of each still period
    keep3, _, _ = still_frames(frames, joints, IngestConfig(per_still=3))
    assert len(keep3) == 6


def test_joint_logs_with_errors_name_the_file_and_line(tmp_path):
    p = tmp_path / "joints.csv"
    p.write_text("time_s,a0_deg,a1_deg,a2_deg,a3_deg\n0.0,1,2,3,4\n0.1,1,2,x,4\n")
    with pytest.raises(ValueError, match=r"joints.csv:3: not numbers"):
        read_joint_log(p)
    p.write_text("time_s,a0_deg,a1_deg,a2_deg,a3_deg\n0.2,1,2,3,4\n0.1,1,2,3,4\n")
    with pytest.raises(ValueError, match=r"joints.csv:3: time 0.1 s does not increase"):
        read_joint_log(p)
    p.write_text("t,a,b,c,d\n")
    with pytest.raises(ValueError, match=r"joints.csv:1: a joint log starts with the header"):
        read_joint_log(p)


def test_a_recorded_video_and_joint_log_become_a_dataset_that_matches_the_truth(tmp_path, calibration):
    from ffksm_lite.collection.babble import BabbleSchedule
    from ffksm_lite.robot.camera import PinholeCamera

    robot = load_robot("arm2")
    schedule = BabbleSchedule(robot.limits_deg, 9.0, seed=6)
    setup = RigSetup(ROOM, calibration)
    with open_rig(setup) as arm:
        camera = arm.camera.emulator().sim.camera
        rec = record_session(arm, [schedule.command(k) for k in range(12)], tmp_path / "rec", fps=15, progress=False)
    assert rec.frames > 12 * 4
    ds = ingest_video(rec.video, rec.joint_log, camera, robot, tmp_path / "ds", frame_times=rec.frame_times)
    stats = ds.manifest["collection"]["ingest_stats"]
    assert len(ds) == stats["still_periods"] >= 10 and stats["moving"] > 0
    body, ee = simulator_truth(robot, ds.angles_deg)
    assert mask_iou(ds.body_mask, body).mean() >= 0.9
    again = ingest_video(rec.video, rec.joint_log, camera, robot, tmp_path / "ds", frame_times=rec.frame_times)
    np.testing.assert_array_equal(again.angles_deg, ds.angles_deg)
    with pytest.raises(ValueError, match="made from other inputs"):
        ingest_video(rec.video, rec.joint_log, camera, robot, tmp_path / "ds", fps=15)
    small = PinholeCamera(**{**camera.__dict__, "width": 50, "height": 50})
    with pytest.raises(ValueError, match="frame 0 is 100x100 after the transform, the camera model is 50x50"):
        ingest_video(rec.video, rec.joint_log, small, robot, tmp_path / "ds_small", fps=15)


def test_collection_rides_through_dropped_and_corrupted_replies(tmp_path, calibration):
    robot = load_robot("arm2")
    with ServoArmBackend("emulated://arm2?speed=4&drop=0.05&corrupt=0.05&seed=2", calibration) as arm:
        arm.camera = EmulatorCamera(arm)
        cam = arm.bus.port.emulator.sim.camera.to_dict()
        ds = collect(arm, robot, tmp_path / "ds", CollectConfig(n_samples=8, seed=7), cam, {"kind": "rig"}, progress=False)
        stats = dict(arm.bus.stats)
    assert len(ds) == 8 and stats["retries"] > 0 and stats["bad_packets"] > 0  # bounded retries absorbed every fault
    np.testing.assert_allclose(ds.angles_deg, ds.angles_cmd_deg, atol=0.5)


def test_the_emulators_clutter_stands_out_of_every_arms_reach():
    from ffksm_lite.rig.emulator import CLUTTER

    for (dx, dy), size, _ in CLUTTER:
        nearest = np.hypot(max(abs(dx) - size[0] / 2, 0.0), max(abs(dy) - size[1] / 2, 0.0))
        assert nearest > 0.45  # the arms reach 0.34 m from J (the self-model's ball is 0.36 m)


def test_a_full_range_free_move_on_a_real_time_bus_is_not_a_collision(calibration):
    """At the emulator's real-time speed, a 180 degree move ramps for 1 s: the paper's 1 s from the
    command would drop it as a collision; the rig's timeout counts 1 s after the ramp."""
    from ffksm_lite.collection.babble import move_with_feedback
    from ffksm_lite.rig.arm import ServoArmConfig
    from ffksm_lite.rig.collect import rig_feedback_timeout_s

    limits = np.array([[-90.0, 90.0]] * 4)
    timeout_s = rig_feedback_timeout_s(1.0, limits, ServoArmConfig())
    assert timeout_s == pytest.approx(2.0)
    left, right = np.array([-90.0, 0, 0, 0]), np.array([90.0, 0, 0, 0])
    with ServoArmBackend("emulated://arm2?speed=1", calibration) as arm:
        assert move_with_feedback(arm, left, 0.5, timeout_s).reached
        assert not move_with_feedback(arm, right, 0.5, 1.0).reached  # the paper's 1 s counted from the command
        assert move_with_feedback(arm, left, 0.5, timeout_s).reached
        res = move_with_feedback(arm, right, 0.5, timeout_s)
    assert res.reached and 0.9 <= res.elapsed_s < timeout_s


def test_a_fast_emulated_rig_keeps_the_rigs_seconds(calibration):
    """At speed=8 the host reads the emulator's clock: a 90 degree move still ramps for 0.5 s of the
    rig's time (a wall clock would see 0.06 s), and the rig's timeout is counted in those seconds."""
    from ffksm_lite.collection.babble import move_with_feedback
    from ffksm_lite.rig.arm import ServoArmConfig
    from ffksm_lite.rig.collect import rig_feedback_timeout_s

    timeout_s = rig_feedback_timeout_s(1.0, np.array([[-90.0, 90.0]] * 4), ServoArmConfig())
    with ServoArmBackend("emulated://arm2?speed=8", calibration) as arm:
        emulator = arm.bus.port.emulator
        res = move_with_feedback(arm, np.array([-90.0, 0, 0, 0]), 0.5, timeout_s)
        assert arm.last_move_s == pytest.approx(0.5)
        assert abs(emulator.now_s() - arm.now_s()) < 0.1  # one clock (the wall clock's reading is hours)
    assert res.reached and 0.45 <= res.elapsed_s < timeout_s


def test_a_recording_waits_out_a_long_ramp_before_its_timeout(tmp_path, calibration):
    """A 180 degree free move ramps for 1 s; the recording's 0.5 s timeout counts after the ramp,
    so the arm is filmed arriving at the command instead of being left mid-move."""
    with ServoArmBackend("emulated://arm2?speed=8", calibration) as arm:
        arm.camera = EmulatorCamera(arm)
        commands = [[-90.0, 0, 0, 0], [90.0, 0, 0, 0]]
        rec = record_session(arm, commands, tmp_path / "rec", fps=15, hold_s=0.2, timeout_s=0.5, progress=False)
    log = read_joint_log(rec.joint_log)
    assert np.abs(log.angles_deg[-1] - commands[-1]).max() <= 0.5
