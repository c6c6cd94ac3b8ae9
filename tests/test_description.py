"""Published robot descriptions (xacro, package://, grippers) read into the book's four-joint arm,
and every refusal in one line naming the file."""

import json
import shutil

import numpy as np
import pytest

from ffksm_lite.robot.description import DescriptionOptions, load_description, parse_assignments
from ffksm_lite.robot.desk_arm import PACKAGE_NAME, write_desk_arm_package
from ffksm_lite.robot.sim import SimBackend
from ffksm_lite.robot.transforms import matrix_to_rpy, rpy_to_matrix
from ffksm_lite.robot.urdf import RobotDescriptionError


@pytest.fixture(scope="module")
def desk_xacro(tmp_path_factory):
    return write_desk_arm_package(tmp_path_factory.mktemp("ws") / "src")


@pytest.fixture(scope="module")
def desk_urdf(desk_xacro, tmp_path_factory):
    """The desk arm expanded to a plain URDF (package:// paths kept), beside the package's urdf/ files."""
    robot = load_description(desk_xacro, DescriptionOptions(paint="keep"))
    path = desk_xacro.parent / "desk_arm.urdf"
    path.write_text(robot.expanded_urdf)
    return path


def _refused(path, match, **options):
    with pytest.raises(RobotDescriptionError, match=match) as err:
        load_description(path, DescriptionOptions(**options))
    msg = str(err.value)
    assert str(path) in msg and "\n" not in msg
    return msg


def test_the_desk_arm_reads_as_published(desk_xacro):
    robot = load_description(desk_xacro)
    assert robot.joint_names == ("shoulder_pan", "shoulder_lift", "elbow", "wrist_pitch")
    assert robot.ee_link == "palm"  # the deepest link with geometry the wrist carries rigidly (not tool0)
    np.testing.assert_allclose(robot.J_world, [0.0, 0.0, 0.1], atol=1e-9)
    # the continuous yaw joint takes the paper's range; the others (+-120) are intersected with it
    np.testing.assert_allclose(robot.limits_deg, [[-90.0, 90.0]] * 4, atol=1e-9)
    d = robot.description
    assert d["arm_joint_types"]["shoulder_pan"] == "continuous"
    assert d["held"] == {
        "finger_left_joint": {"type": "prismatic", "value": 0.0, "unit": "m"},
        "finger_right_joint": {"type": "prismatic", "value": 0.0, "unit": "m"},
    }
    assert d["packages"] == {PACKAGE_NAME: str(desk_xacro.parent.parent.resolve())}
    assert d["xacro"] and robot.expanded_urdf.count("<link") == 9
    assert "package://" not in robot.urdf_text and 'type="prismatic"' not in robot.urdf_text


def test_reach_is_the_farthest_moving_geometry_plus_five_percent(desk_xacro):
    robot = load_description(desk_xacro)
    # straight up: upper arm to the elbow 0.15 m, forearm 0.13 m, wrist to palm 0.062 m, fingers 0.06 m
    # above the palm: the fingertips 0.402 m from J, their corners a little farther
    assert 0.402 <= robot.farthest_from_J_m() < 0.41
    assert robot.reach_ball_m() == 0.43  # 0.403 m plus 5%, to the cm
    longer = load_description(desk_xacro, DescriptionOptions(xacro_args=(("forearm_length", "0.18"),)))
    assert longer.farthest_from_J_m() == pytest.approx(robot.farthest_from_J_m() + 0.05, abs=1e-3)
    assert longer.description["xacro_args"] == {"forearm_length": "0.18"}


def test_the_book_arms_keep_their_reach():
    from ffksm_lite.robot.arms import load_robot

    assert [load_robot(n).reach_ball_m() for n in ("arm1", "arm2", "arm3")] == [0.36, 0.36, 0.36]


def test_held_joints_and_kinematics_agree_with_pybullet(desk_xacro):
    robot = load_description(desk_xacro, DescriptionOptions(hold=(("finger_left_joint", 0.01), ("finger_right_joint", 0.005))))
    rng = np.random.default_rng(0)
    with SimBackend(robot) as sim:
        for q_deg in rng.uniform(-80, 80, (4, 4)):
            sim.set_joints_deg(q_deg)
            poses = robot.link_poses(np.radians(q_deg))
            for link in ("palm", "finger_left", "finger_right", "tool0"):
                np.testing.assert_allclose(sim.link_world_pose(link), poses[link], atol=1e-6)
    palm = robot.link_poses(np.zeros(4))
    gap = palm["finger_left"][:3, 3] - palm["finger_right"][:3, 3]
    np.testing.assert_allclose(gap, [0.0, 0.054 - 0.015, 0.0], atol=1e-9)  # held 10 mm and 5 mm closed
    # the right finger mimics the left: holding the left one alone closes both
    mimic = load_description(desk_xacro, DescriptionOptions(hold=(("finger_left_joint", 0.01),))).link_poses(np.zeros(4))
    gap = mimic["finger_left"][:3, 3] - mimic["finger_right"][:3, 3]
    np.testing.assert_allclose(gap, [0.0, 0.054 - 0.02, 0.0], atol=1e-9)


def test_paper_paint_and_kept_colours(desk_xacro):
    painted = load_description(desk_xacro)
    rgba = {link: {g.rgba for g in shapes} for link, shapes in painted.links.items() if shapes}
    assert rgba["base_link"] == rgba["turntable"] == {(0.55, 0.55, 0.55, 1.0)}
    assert rgba["upper_arm"] == rgba["forearm"] == rgba["finger_left"] == {(0.06, 0.06, 0.06, 1.0)}
    assert rgba["palm"] == {(0.05, 0.15, 1.0, 1.0)}
    from ffksm_lite.robot.arms import COLORS_RGBA
    from ffksm_lite.robot.description import _PAPER_COLORS

    assert _PAPER_COLORS == {"static": COLORS_RGBA["grey"], "moving": COLORS_RGBA["black"], "ee": COLORS_RGBA["blue"]}
    kept = load_description(desk_xacro, DescriptionOptions(paint="keep"))
    assert {g.rgba for g in kept.links["upper_arm"]} == {(1.0, 0.45, 0.05, 0.8)}


def test_a_plain_urdf_with_package_paths(desk_urdf, tmp_path):
    assert load_description(desk_urdf).joint_names[0] == "shoulder_pan"  # found from the enclosing package
    moved = tmp_path / "elsewhere" / "desk_arm.urdf"
    moved.parent.mkdir()
    shutil.copy(desk_urdf, moved)
    msg = _refused(moved, f"unknown package '{PACKAGE_NAME}'", ros_package_path="")
    assert str(moved.parent) in msg and "--package-path" in msg
    workspace = desk_urdf.parent.parent.parent  # src/, which holds the package
    assert load_description(moved, DescriptionOptions(package_paths=(str(workspace),), ros_package_path="")).joint_names
    assert load_description(moved, DescriptionOptions(ros_package_path=str(workspace))).joint_names


def test_file_and_relative_mesh_paths(desk_urdf, tmp_path):
    text = desk_urdf.read_text()
    meshes = desk_urdf.parent.parent / "meshes"
    relative = text.replace(f"package://{PACKAGE_NAME}/meshes/", "../meshes/")
    absolute = text.replace(f"package://{PACKAGE_NAME}/meshes/", f"file://{meshes}/")
    for name, t in (("relative.urdf", relative), ("absolute.urdf", absolute)):
        (desk_urdf.parent / name).write_text(t)
        assert load_description(desk_urdf.parent / name).description["meshes"] == 14


def test_dae_and_obj_meshes_with_their_scale(desk_urdf):
    """Meshes as trimesh reads them (DAE through pycollada): the simulator and the exact body see them."""
    import trimesh

    from ffksm_lite.robot.shapes import shape_mesh

    meshes = desk_urdf.parent.parent / "meshes"
    palm = trimesh.load(meshes / "palm.stl", force="mesh")
    (meshes / "palm.dae").write_bytes(trimesh.exchange.dae.export_collada(palm))
    palm.export(meshes / "finger.obj")  # a palm-sized finger, as OBJ: another mesh, read the same way
    other = desk_urdf.parent / "other_formats.urdf"
    other.write_text(desk_urdf.read_text().replace("palm.stl", "palm.dae").replace("finger.stl", "finger.obj"))
    robot = load_description(other)
    assert {g.mesh_path.rsplit(".", 1)[1] for g in robot.links["palm"] + robot.links["finger_left"]} == {"dae", "obj"}
    np.testing.assert_allclose(shape_mesh(robot.links["palm"][0]).extents, [0.036, 0.070, 0.018], atol=1e-9)
    with SimBackend(robot) as sim:
        sim.set_joints_deg([0.0, 0.0, 0.0, 0.0])
        assert sim.capture().ground_truth.ee_mask.any()  # the blue DAE palm is rendered


def test_the_arm_joints_checked_and_named(desk_urdf):
    msg = _refused(desk_urdf, "are not one chain", joints=("shoulder_lift", "elbow", "wrist_pitch", "shoulder_pan"))
    assert "--joints" in msg
    msg = _refused(
        desk_urdf, "prismatic joint 'finger_left_joint'", joints=("shoulder_pan", "shoulder_lift", "elbow", "finger_left_joint")
    )
    assert "--joints" in msg
    tilted = desk_urdf.parent / "tilted.urdf"
    tilted.write_text(desk_urdf.read_text().replace('<axis xyz="0 0 1"', '<axis xyz="1 0 0"', 1))
    msg = _refused(tilted, r"'shoulder_pan' is not a yaw joint: its axis \[1.0, 0.0, 0.0\]")
    assert "the arm's joints looked at: ['shoulder_pan', 'shoulder_lift', 'elbow', 'wrist_pitch']" in msg and "--joints" in msg


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda t: t.replace('type="continuous"', 'type="floating"'), "type 'floating'"),
        (lambda t: t.replace("base.stl", "base_missing.stl"), "base_missing.stl' not found: package 'desk_arm_description' is"),
        (lambda t: t.replace("package://desk_arm_description/", "package://no_such_pkg/", 1), "unknown package 'no_such_pkg'"),
        (lambda t: t.replace('type="revolute"', 'type="fixed"'), "the arm needs 4 movable joints, the description has 3"),
        (lambda t: t[: len(t) // 2], r"malformed XML \(line \d+"),
        (lambda t: t.replace("base.stl", "base.ply"), "the book reads STL, OBJ and DAE"),
    ],
)
def test_bad_descriptions(desk_urdf, edit, match):
    (desk_urdf.parent.parent / "meshes" / "base.ply").write_text("ply\n")  # a mesh the book does not read
    bad = desk_urdf.parent / "bad.urdf"
    bad.write_text(edit(desk_urdf.read_text()))
    _refused(bad, match, ros_package_path="")


def test_bad_options(desk_urdf):
    _refused(desk_urdf, r"--hold finger_left_joint=0.05: outside its limits \[0, 0.018\] m", hold=(("finger_left_joint", 0.05),))
    _refused(desk_urdf, "--hold elbow: 'elbow' is one of the arm's joints", hold=(("elbow", 1.0),))
    _refused(desk_urdf, "--hold gripper: no movable joint of that name", hold=(("gripper", 1.0),))
    _refused(
        desk_urdf,
        r"joint 'shoulder_lift': its limits \[-120, 120\] deg and the babbling range \[130, 170\]",
        limits_deg=(130, 170),
    )
    _refused(desk_urdf, "--joints names", joints=("a", "b", "c", "d"))
    _refused(desk_urdf, "end-effector link 'base_link' is not carried", ee_link="base_link")
    with pytest.raises(ValueError, match="expected NAME=VALUE"):
        parse_assignments(["finger"], "--hold", as_float=True)
    with pytest.raises(ValueError, match="is not a number"):
        parse_assignments(["finger=wide"], "--hold", as_float=True)
    with pytest.raises(ValueError, match="paint must be one of"):
        DescriptionOptions(paint="pink")


def test_xacro_errors_name_the_file(desk_xacro, desk_urdf):
    bad = desk_xacro.parent / "broken.urdf.xacro"
    bad.write_text(desk_xacro.read_text().replace("${forearm - 0.024}", "${forearm_typo - 0.024}"))
    _refused(bad, "xacro error: .*forearm_typo")
    _refused(desk_urdf, "not a xacro file", xacro_args=(("prefix", "x_"),))
    prefixed = load_description(desk_xacro, DescriptionOptions(xacro_args=(("prefix", "left_"),)))
    assert prefixed.joint_names[0] == "left_shoulder_pan" and prefixed.ee_link == "left_palm"


def test_matrix_to_rpy_inverts_rpy_to_matrix():
    rng = np.random.default_rng(1)
    for rpy in [*rng.uniform(-3, 3, (20, 3)) * [1, 0.5, 1], (0.3, np.pi / 2, 0.2), (0.0, -np.pi / 2, 1.0)]:
        np.testing.assert_allclose(rpy_to_matrix(matrix_to_rpy(rpy_to_matrix(rpy))), rpy_to_matrix(rpy), atol=1e-12)


def test_cli_refuses_before_writing_and_the_dataset_records_the_description(desk_xacro, tmp_path, capsys):
    from ffksm_lite.cli.main import main
    from ffksm_lite.collection.dataset import load_dataset

    out = tmp_path / "ds"
    argv = ["collect", "--urdf", str(desk_xacro), "--out", str(out), "--no-progress"]
    assert main([*argv, "--samples", "6", "--hold", "finger_left_joint=0.5"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "outside its limits" in err and not out.exists()
    assert main(["collect", "--robot", "arm2", "--hold", "x=1", "--out", str(out)]) == 2
    assert "describe a --urdf of your own" in capsys.readouterr().err and not out.exists()
    assert main([*argv, "--samples", "6", "--workers", "1", "--xacro-arg", "forearm_length=0.12"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["checks"]["body_iou"] > 0.9 and summary["checks"]["reach_m"] == pytest.approx(0.42)
    assert summary["checks"]["ee_painted"]
    ds = load_dataset(out)
    assert ds.manifest["robot"]["description"]["xacro_args"] == {"forearm_length": "0.12"}
    assert "xacro:" not in (out / "robot_expanded.urdf").read_text() and "package://" in (out / "robot_expanded.urdf").read_text()
    assert ds.robot.description["held"]["finger_left_joint"]["value"] == 0.0
    assert "package://" not in (out / "robot.urdf").read_text() and (out / "meshes").is_dir()
