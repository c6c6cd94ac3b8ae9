"""The paper's feedback rule: capture within 0.5 degree, not reached in 1 s = collision, dropped."""

import numpy as np
import pytest

from ffksm_lite.collection.babble import move_with_feedback
from ffksm_lite.collection.collect import collect
from ffksm_lite.collection.config import CollectConfig
from ffksm_lite.robot.arms import ArmDimensions, make_arm
from ffksm_lite.robot.sim import SimBackend
from ffksm_lite.robot.urdf import parse_urdf


def test_a_free_command_is_reached_within_half_a_degree(arm2):
    with SimBackend(arm2) as sim:
        res = move_with_feedback(sim, np.array([30.0, -45.0, 60.0, -20.0]))
        assert res.reached and res.elapsed_s < 1.0
        assert np.abs(res.angles_deg - [30, -45, 60, -20]).max() <= 0.5


def test_a_commanded_ground_collision_times_out_after_one_second(arm2):
    with SimBackend(arm2) as sim:
        res = move_with_feedback(sim, np.array([0.0, 90.0, 90.0, 0.0]))  # forearm driven into the floor
        assert not res.reached and res.elapsed_s >= 1.0
        assert sim.in_collision()


def test_a_commanded_self_collision_is_detected_and_dropped(tmp_path):
    """An arm with a short forearm folds its wrist into its upper arm at A2 = A3 = 90 degrees."""
    folding = parse_urdf(make_arm("arm2", ArmDimensions(forearm_length_m=0.03)).to_urdf(), source="folding_arm")
    with SimBackend(folding) as sim:
        res = move_with_feedback(sim, np.array([0.0, 0.0, 90.0, 90.0]))
        assert not res.reached
        sim.client.performCollisionDetection()
        self_contacts = [c for c in sim.client.getContactPoints(bodyA=sim.robot_id, bodyB=sim.robot_id) if c[8] < 1e-3]
        assert self_contacts, "the arm should be touching itself"

    class Schedule:
        """Free, colliding, free, free: the second command must be logged and dropped."""

        commands = [np.array(c, float) for c in ([0, 0, 45, 0], [0, 0, 90, 90], [0, 0, 0, 45], [0, 0, -45, 0])]

        def __len__(self):
            return len(self.commands)

        def command(self, k):
            return self.commands[k]

    with SimBackend(folding) as sim:
        ds = collect(
            sim,
            folding,
            tmp_path / "ds",
            CollectConfig(n_samples=3, test_fraction=0.0, val_fraction=0.0),
            sim.camera.to_dict(),
            sim.scene.to_dict(),
            progress=False,
            schedule=Schedule(),
        )
    np.testing.assert_allclose(ds.angles_cmd_deg, [Schedule.commands[i] for i in (0, 2, 3)])
    np.testing.assert_allclose(ds.collisions_cmd_deg, [[0, 0, 90, 90]])
    assert ds.manifest["collection"]["n_collisions"] == 1
    assert list(ds.command_index) == [0, 2, 3]


def test_collected_angles_are_within_tolerance_of_their_commands(small_dataset):
    assert np.abs(small_dataset.angles_deg - small_dataset.angles_cmd_deg).max() <= 0.5


@pytest.mark.parametrize(
    "bad, match",
    [([0, np.nan, 0, 0], "A1_pitch .* not a finite angle"), ([0, 0, 95, 0], "outside its limits"), ([0, 0], "needs 4 angles")],
)
def test_bad_commands_are_refused_before_anything_moves(arm2, bad, match):
    with SimBackend(arm2) as sim:
        with pytest.raises(ValueError, match=match):
            sim.command_joints_deg(bad)
