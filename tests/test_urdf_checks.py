"""Robot descriptions that do not fit get one clear error naming the file and the reason."""

import re

import pytest

from ffksm_lite.robot.arms import make_arm
from ffksm_lite.robot.sim import SimBackend
from ffksm_lite.robot.urdf import RobotDescriptionError, load_urdf


@pytest.fixture
def arm2_text():
    return make_arm("arm2").to_urdf()


def _write(tmp_path, text, name="robot.urdf"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _expect(path, match, **kw):
    with pytest.raises(RobotDescriptionError, match=match) as err:
        load_urdf(path, **kw)
    assert str(path) in str(err.value)
    assert "\n" not in str(err.value)


def test_file_not_found(tmp_path):
    _expect(tmp_path / "missing.urdf", "file not found")


def test_malformed_xml(tmp_path, arm2_text):
    _expect(_write(tmp_path, arm2_text[:-30]), "malformed XML")


def test_wrong_joint_count(tmp_path, arm2_text):
    text = re.sub(r'<joint name="A3" type="revolute">', '<joint name="A3" type="fixed">', arm2_text)
    _expect(_write(tmp_path, text), "expected exactly 4 revolute joints .* found 3")


def test_unsupported_joint_type(tmp_path, arm2_text):
    _expect(_write(tmp_path, arm2_text.replace('name="A2" type="revolute"', 'name="A2" type="prismatic"')), "prismatic")


def test_missing_limits(tmp_path, arm2_text):
    text = re.sub(r'(<joint name="A2".*?)<limit [^>]*/>', r"\1", arm2_text, flags=re.S)
    _expect(_write(tmp_path, text), "'A2' has no <limit")


def test_axes_that_do_not_intersect(tmp_path, arm2_text):
    text = arm2_text.replace('<origin xyz="0 0 0.03" rpy="0 0 0"/>', '<origin xyz="0.05 0 0.03" rpy="0 0 0"/>', 1)
    assert text != arm2_text
    _expect(_write(tmp_path, text), r"do not intersect: they pass 50.0 mm apart")


def test_first_joint_must_be_yaw(tmp_path, arm2_text):
    text = re.sub(r'(<joint name="A0_yaw".*?<axis xyz=")0 0 1', r"\g<1>1 0 0", arm2_text, flags=re.S)
    _expect(_write(tmp_path, text), "not a yaw joint")


def test_unknown_end_effector_link(tmp_path, arm2_text):
    _expect(_write(tmp_path, arm2_text), "end-effector link 'gripper' not found", ee_link="gripper")


def test_missing_mesh_file(tmp_path, arm2_text):
    text = arm2_text.replace('<box size="0.039 0.039 0.039"/>', '<mesh filename="package://meshes/ee.stl"/>', 1)
    _expect(_write(tmp_path, text), "mesh file 'package://meshes/ee.stl' not found")


def test_an_external_urdf_that_fits_runs_in_the_simulator(tmp_path, arm2_text):
    robot = load_urdf(_write(tmp_path, arm2_text.replace('robot name="arm2"', 'robot name="my_arm"')), ee_link="end_effector")
    assert robot.name == "my_arm" and robot.ee_link == "end_effector"
    with SimBackend(robot) as sim:
        cap = sim.capture()
        assert cap.ground_truth.ee_mask.any()


def test_cli_reports_a_bad_urdf_in_one_line(tmp_path, arm2_text, capsys):
    from ffksm_lite.cli.main import main

    bad = _write(tmp_path, arm2_text.replace('name="A2" type="revolute"', 'name="A2" type="floating"'))
    assert main(["collect", "--urdf", str(bad), "--out", str(tmp_path / "ds"), "--samples", "5", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and str(bad) in err and "floating" in err and "\n" not in err
    assert not (tmp_path / "ds").exists()
