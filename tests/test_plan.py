"""Planning: scene files, the self-model collision test on a known body, RRT, and verification in pybullet."""

import json

import numpy as np
import pytest
import torch

from ffksm_lite.selfmodel.model import FFKSM, ModelConfig
from ffksm_lite.selfmodel.query import EndEffectorConfig, EndEffectorModel
from ffksm_lite.selfmodel.view import SelfModel, ViewGeometry
from ffksm_lite.tasks.rrt import (
    Box,
    CollisionChecker,
    PlannerConfig,
    Scene,
    load_scene,
    path_length_deg,
    plan_rrt,
    verify_on_robot,
)

BALL_VIRTUAL = torch.tensor([0.0, 0.0, 0.25])  # a 4 cm ball 25 cm above J, in X'


def _ball_body(small_dataset, centre=BALL_VIRTUAL):
    sm = SelfModel(FFKSM(ModelConfig().for_robot(small_dataset.robot)), ViewGeometry.from_dataset(small_dataset))

    def points(X_virtual, image_bias):
        inside = ((X_virtual - centre).norm(dim=-1) < 0.04).float()
        return inside, torch.where(inside > 0, torch.tensor(30.0), torch.tensor(-1.0))

    sm.model.points = points
    return sm


def test_scene_file_and_its_errors(tmp_path):
    p = tmp_path / "s.json"
    p.write_text(json.dumps({"boxes": [{"center_m": [0.1, 0, 0.1], "size_m": [0.1, 0.1, 0.2]}]}))
    s = load_scene(p)
    assert s.boxes[0].contains(np.array([0.1, 0.0, 0.19])) and not s.boxes[0].contains(np.array([0.1, 0.0, 0.21]))
    assert s.boxes[0].contains(np.array([0.1, 0.0, 0.21]), margin_m=0.02)
    p.write_text(json.dumps({"boxes": [{"center_m": [0.1, 0], "size_m": [0.1, 0.1, 0.2]}]}))
    with pytest.raises(ValueError, match="s.json"):
        load_scene(p)


def test_collision_test_on_a_known_body(small_dataset):
    sm = _ball_body(small_dataset)
    J = np.asarray(sm.geometry.J_world)
    box = Box(tuple(J + [0.0, 0.0, 0.25]), (0.04, 0.04, 0.04))  # exactly where the ball is at A0 = A1 = 0
    checker = CollisionChecker(sm, Scene((box,)), threshold=0.5, margin_m=0.01, bf16="off")
    hit = checker.collides(np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 60.0, 0.0, 0.0], [45.0, 0.0, 30.0, 30.0]]))
    assert hit.tolist() == [True, False, True]  # pitching moves the ball away; yaw turns it about its own axis


def test_rrt_plans_around_an_obstacle_and_reaches_the_goal(small_dataset):
    centre = torch.tensor([0.12, 0.0, 0.2])  # off the yaw axis, so that yawing moves the ball around
    sm = _ball_body(small_dataset, centre)
    J = np.asarray(sm.geometry.J_world)
    # block the straight pitch path from A1 = -40 to +40 at A0 = 0; yawing goes around the box
    box = Box(tuple(J + centre.numpy()), (0.06, 0.06, 0.06))
    checker = CollisionChecker(sm, Scene((box,)), threshold=0.5, margin_m=0.01, bf16="off")
    ee = EndEffectorModel(sm, EndEffectorConfig(threshold=0.3))

    def centre(a23):  # an end-effector field that A2 moves
        return torch.stack([0.25 * torch.sin(a23[0]), torch.zeros(()), 0.25 * torch.cos(a23[0])])

    ee._features = lambda X: X
    ee._occupancy = lambda X, a23: torch.exp(-((X - centre(a23)) ** 2).sum(-1) / 0.02**2)
    ee.coarse_features, ee.fine = ee.coarse, None
    start = np.array([0.0, -40.0, 0.0, 0.0])
    goal = ee.world_np([0.0, 40.0, 0.0, 0.0])
    plan = plan_rrt(checker, ee, start, goal, PlannerConfig(seed=1, time_limit_s=60))
    assert plan.success, plan.reason
    assert not checker.collides(plan.path_deg).any()
    np.testing.assert_allclose(plan.path_deg[0], start)
    assert np.linalg.norm(ee.world_np(plan.path_deg[-1]) - goal) < 0.011
    rough = plan_rrt(checker, ee, start, goal, PlannerConfig(seed=1, time_limit_s=60, smooth_passes=0))
    assert path_length_deg(plan.path_deg) <= path_length_deg(rough.path_deg) + 1e-9  # corner cutting never lengthens


def test_verification_finds_contact_with_an_obstacle(arm2):
    from ffksm_lite.robot.sim import SimBackend

    with SimBackend(arm2) as sim:
        sim.add_box((0.0, 0.0, 0.40), (0.08, 0.08, 0.04))  # where the upright arm's tip is
        ok, why = verify_on_robot(sim, np.array([[0.0, 90.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]))
        assert not ok and "contact" in why
        ok, _ = verify_on_robot(sim, np.array([[0.0, 90.0, 0.0, 0.0], [0.0, 60.0, 0.0, 0.0]]))
        assert ok
