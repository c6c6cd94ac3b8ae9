"""The family of damaged arms against closed forms and pybullet: each damage moves one joint mount
and everything beyond it rigidly, and nothing before it."""

import math

import numpy as np
import pytest

from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.damage_family import Damage, FamilyConfig, damage_family, damageable_links, damaged_robot
from ffksm_lite.robot.sim import SimBackend
from ffksm_lite.robot.transforms import make_T, rot_axis


@pytest.fixture(scope="module")
def arm2():
    return load_robot("arm2")


def _beyond(robot, joint):
    """The links the mount of ``joint`` carries."""
    child = next(j.child for j in robot.joints if j.name == joint)
    out, todo = set(), [child]
    while todo:
        link = todo.pop()
        out.add(link)
        todo += [j.child for j in robot.joints if j.parent == link]
    return out


def test_the_family_holds_every_painted_link_and_the_control(arm2):
    assert damageable_links(arm2) == [("upper_arm", "A2"), ("forearm", "A3"), ("wrist", "ee_mount")]
    family = damage_family(arm2)
    names = [d.name for d in family]
    assert len(family) == 1 + 3 * (2 * 2 * 3 + 2) >= 30 and len(set(names)) == len(names)
    assert family[0].kind == "none" and family[0].damaged_link == "none"
    assert "forearm_bend_out_of_plane+20deg" in names and "wrist_shorten10mm" in names
    assert {d.damaged_link for d in family} == {"none", "upper_arm", "forearm", "wrist"}


def test_a_bend_turns_everything_beyond_the_mount_about_it_and_nothing_before(arm2, rng):
    for damage in (Damage("bend_out_of_plane", "forearm", "A3", 20.0), Damage("bend_in_plane", "upper_arm", "A2", -10.0)):
        bent = damaged_robot(arm2, damage)
        beyond = _beyond(arm2, damage.joint)
        carried = next(j for j in arm2.joints if j.name == damage.joint)
        moved_by = next(j for j in arm2.joints if j.child == damage.link)
        t = carried.T_parent_joint[:3, 3]
        axis = moved_by.axis if damage.kind == "bend_in_plane" else np.cross(moved_by.axis, t)
        for _ in range(5):
            q = np.radians(rng.uniform(-90, 90, 4))
            before, after = arm2.link_poses(q), bent.link_poses(q)
            pivot = before[damage.link] @ make_T(t=t)  # the mount, turned by the bend in the link's frame
            turn = pivot @ make_T(rot_axis(axis, math.radians(damage.amount))) @ np.linalg.inv(pivot)
            for link, T in before.items():
                expected = turn @ T if link in beyond else T
                np.testing.assert_allclose(after[link], expected, atol=1e-9, err_msg=f"{damage.name} {link}")


def test_an_in_plane_bend_at_a_parallel_joint_is_an_offset_of_its_zero(arm2):
    bent = damaged_robot(arm2, Damage("bend_in_plane", "forearm", "A3", 15.0))
    q_deg = np.array([10.0, 20.0, -30.0, 40.0])
    np.testing.assert_allclose(
        bent.ee_position_world(np.radians(q_deg)), arm2.ee_position_world(np.radians(q_deg + [0, 0, 0, 15])), atol=1e-9
    )


def test_a_shortening_slides_the_far_body_back_along_the_link(arm2, rng):
    short = damaged_robot(arm2, Damage("shorten", "forearm", "A3", 0.02))
    for _ in range(5):
        q = np.radians(rng.uniform(-90, 90, 4))
        before, after = arm2.link_poses(q), short.link_poses(q)
        along = before["wrist"][:3, 3] - before["forearm"][:3, 3]
        shift = -0.02 * along / np.linalg.norm(along)
        for link in ("wrist", "end_effector"):
            np.testing.assert_allclose(after[link][:3, 3], before[link][:3, 3] + shift, atol=1e-9)
            np.testing.assert_allclose(after[link][:3, :3], before[link][:3, :3], atol=1e-9)
        for link in ("upper_arm", "forearm"):
            np.testing.assert_allclose(after[link], before[link], atol=1e-12)


def test_pybullet_renders_the_damaged_arm_the_kinematics_describe(arm2, rng):
    bent = damaged_robot(arm2, Damage("bend_out_of_plane", "wrist", "ee_mount", -30.0))
    with SimBackend(bent) as sim:
        for _ in range(5):
            q_deg = rng.uniform(-90, 90, 4)
            sim.set_joints_deg(q_deg)
            for link, T in bent.link_poses(np.radians(q_deg)).items():
                np.testing.assert_allclose(sim.link_world_pose(link), T, atol=1e-6, err_msg=link)
    assert bent.name == "arm2_wrist_bend_out_of_plane-30deg" and bent.description["damage"]["amount"] == -30.0
    assert damaged_robot(arm2, Damage()) is arm2


def test_a_users_arm_gets_the_same_family(tmp_path):
    from ffksm_lite.robot.description import load_description
    from ffksm_lite.robot.desk_arm import write_desk_arm_package

    desk = load_description(write_desk_arm_package(tmp_path / "ws"))
    family = damage_family(desk, FamilyConfig(bends_deg=(20.0,), shortenings_m=(0.01,)))
    assert len(family) == 1 + len(damageable_links(desk)) * 5 and len(damageable_links(desk)) >= 2
    for damage in family[1:6]:
        d = damaged_robot(desk, damage)
        assert not np.allclose(d.ee_position_world(np.zeros(4)), desk.ee_position_world(np.zeros(4)), atol=1e-4), damage.name


def test_bad_damages_are_refused_in_one_line(arm2):
    for kwargs, match in (
        ({"kind": "none", "amount": 3.0}, "control"),
        ({"kind": "crushed", "link": "forearm", "joint": "A3", "amount": 1.0}, "kind"),
        ({"kind": "bend_in_plane", "link": "forearm", "joint": "A3", "amount": float("nan")}, "finite"),
        ({"kind": "shorten", "link": "forearm", "joint": "A3", "amount": -0.01}, "positive"),
        ({"kind": "bend_in_plane", "link": "forearm", "amount": 5.0}, "names the damaged link"),
    ):
        with pytest.raises(ValueError, match=match):
            Damage(**kwargs)
    with pytest.raises(ValueError, match="damageable links"):
        damaged_robot(arm2, Damage("bend_in_plane", "forearm", "A2", 5.0))
    with pytest.raises(ValueError, match="bends must lie"):
        FamilyConfig(bends_deg=(95.0,))


def test_a_link_carrying_several_joints_is_bent_towards_the_end_effector(tmp_path):
    from ffksm_lite.robot.description import DescriptionOptions, load_description
    from ffksm_lite.robot.desk_arm import write_desk_arm_package

    robot = load_description(write_desk_arm_package(tmp_path), DescriptionOptions())
    pairs = damageable_links(robot)
    assert len({link for link, _ in pairs}) == len(pairs)  # one mount per link
    for damage in damage_family(robot, FamilyConfig(bends_deg=(30.0,), shortenings_m=())):
        damaged_robot(robot, damage)  # every case of the family is a description the parser takes
