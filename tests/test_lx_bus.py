"""The LX driver against the emulated bus (real protocol bytes through pyserial), faults included,
the calibration, and the servo arm backend under the book's feedback loop."""

import numpy as np
import pytest

from ffksm_lite.collection.babble import move_with_feedback
from ffksm_lite.rig.arm import ServoArmBackend
from ffksm_lite.rig.bus import BusConfig, LXBus, ServoBusError
from ffksm_lite.rig.calibration import JointCalibration, RigCalibration, load_calibration, paper_calibration
from ffksm_lite.rig.cameras import EmulatorCamera
from ffksm_lite.rig.emulator import Mounting
from ffksm_lite.rig.protocol import Command, encode
from ffksm_lite.robot.arms import load_robot

QUICK = BusConfig(timeout_s=0.02, retries=3)


def _rig_calibration():
    """The calibration that matches the emulator's default mounting."""
    m = Mounting()
    names = load_robot("arm2").joint_names
    return RigCalibration(
        tuple(JointCalibration(n, k + 1, m.center_ticks[k], m.sign[k], 1000 / 240) for k, n in enumerate(names))
    )


def test_scan_read_and_identify_on_the_emulated_bus():
    with LXBus("emulated://arm2", QUICK) as bus:
        assert bus.scan(range(0, 8)) == [1, 2, 3, 4]
        assert bus.read_temperature_c(2) == 34 and bus.read_voltage_v(2) == pytest.approx(7.4)
        assert abs(bus.read_position(1) - 500) <= 1  # the arm stands at zero; servo 1's centre is 500
        bus.write_angle_limits(3, 100, 900)
        assert bus.read_angle_limits(3) == (100, 900)
        bus.write_id(4, 9)
        assert bus.scan(range(0, 12)) == [1, 2, 3, 9]


def test_a_move_takes_time_and_reaches_its_position():
    with LXBus("emulated://arm2?speed=4", QUICK) as bus:
        start = bus.read_position(1)
        bus.move(1, start + 100, 400)
        emulator = bus.port.emulator
        mid = bus.read_position(1)
        t_end = emulator.emulated_s() + 1.5
        while emulator.emulated_s() < t_end:
            pos = bus.read_position(1)
        assert start <= mid < start + 100  # finite speed: not there at once
        assert abs(pos - (start + 100)) <= 2
        with pytest.raises(ValueError, match="outside 0..1000"):
            bus.move(1, 1200, 100)


def test_echoing_adapter_and_lost_or_corrupt_replies_are_retried():
    # a try fails with probability 1 - 0.9 * 0.9 = 0.19; six tries all fail with 5e-5
    with LXBus("emulated://arm2?echo=1&drop=0.1&corrupt=0.1&seed=1", BusConfig(timeout_s=0.02, retries=5)) as bus:
        reads = [bus.read_position(2) for _ in range(30)]
        assert all(abs(r - reads[0]) <= 2 for r in reads)
        assert bus.stats["echo_packets"] > 0 and bus.stats["retries"] > 0 and bus.stats["bad_packets"] > 0


def test_a_dead_servo_gets_one_clear_error_after_bounded_retries():
    with LXBus("emulated://arm2?dead=3", QUICK) as bus:
        with pytest.raises(ServoBusError, match=r"servo 3, command POS_READ \(28\): no reply within 20 ms, after 4 tries"):
            bus.read_position(3)
        assert bus.read_position(2) is not None


def test_bad_ports_and_urls_say_what_is_wrong():
    with pytest.raises(ServoBusError, match="cannot open port"):
        LXBus("emulated://arm2?frobnicate=1", QUICK)
    with pytest.raises(ServoBusError, match="cannot open port"):
        LXBus("/dev/does-not-exist-ffksm", QUICK)


def test_calibration_maps_the_paper_range_refuses_limits_and_round_trips(tmp_path):
    cal = paper_calibration(load_robot("arm2").joint_names)
    j = cal.joints[1]
    assert j.to_ticks(90.0) == 500 - 380 and j.to_ticks(-90.0) == 500 + 380  # flipped joint
    assert j.to_deg(j.to_ticks(33.3)) == pytest.approx(33.3, abs=0.12)
    with pytest.raises(ValueError, match="outside its limits"):
        j.to_ticks(91.0)
    with pytest.raises(ValueError, match="not finite"):
        j.to_ticks(float("nan"))
    path = cal.save(tmp_path / "rig.json")
    assert load_calibration(path) == cal
    path.write_text('{"format": "ffksm-lx-calibration/1", "joints": [{"joint": "a", "servo_id": 300}]}')
    with pytest.raises(ValueError, match="joint entry 0: joint a: servo id 300"):
        load_calibration(path)


def test_the_feedback_loop_drives_the_emulated_arm_and_releases_torque_on_exit():
    cal = _rig_calibration()
    with ServoArmBackend("emulated://arm2?speed=2", cal) as arm:
        emulator = arm.bus.port.emulator
        target = np.array([20.0, -15.0, 30.0, 10.0])
        res = move_with_feedback(arm, target, tol_deg=0.5, timeout_s=3.0, poll_s=0.01)
        assert res.reached, res
        np.testing.assert_allclose(emulator.sim.read_joints_deg(), target, atol=0.6)  # the true joints, not just the readings
        frame = EmulatorCamera(arm).read()
        assert frame.dtype == np.uint8 and frame.ndim == 3
        with pytest.raises(ValueError, match="outside its limits"):
            arm.command_joints_deg([0.0, 0.0, 95.0, 0.0])
        bus = arm.bus
    assert not bus.port.is_open
    sent = [data for d, data in emulator.log if d == "rx"]
    assert all(encode(k, Command.LOAD_OR_UNLOAD_WRITE, b"\x00") in sent for k in (1, 2, 3, 4))


def test_servo_cli_scans_reads_and_calibrates_the_emulated_rig(tmp_path, capsys):
    from ffksm_lite.cli.main import main

    port = "emulated://arm2"
    assert main(["servo", "scan", "--port", port, "--max-id", "6", "--timeout-ms", "20"]) == 0
    assert capsys.readouterr().out.strip() == "1 2 3 4"
    out = tmp_path / "rig.json"
    assert main(["servo", "calibrate", "--port", port, "--out", str(out), "--yes"]) == 0
    cal = load_calibration(out)
    m = Mounting()
    assert all(abs(j.center_ticks - c) <= 1 for j, c in zip(cal.joints, m.center_ticks, strict=True))
    assert main(["servo", "read", "--port", port, "--calibration", str(out)]) == 0
    assert "servo 2:" in capsys.readouterr().out
    assert main(["servo", "move", "--port", port, "--id", "1", "--deg", "120", "--calibration", str(out)]) == 2
    assert "outside its limits" in capsys.readouterr().err
    assert main(["servo", "read", "--port", "emulated://arm2?dead=2", "--id", "2", "--timeout-ms", "10", "--retries", "1"]) == 2
    assert "servo 2, command POS_READ (28): no reply within 10 ms, after 2 tries" in capsys.readouterr().err
