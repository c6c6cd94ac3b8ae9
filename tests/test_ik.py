"""The spiral (closed form, shipped data, reachable by the true arm) and gradient IK on a known end-effector field."""

from pathlib import Path

import numpy as np
import torch
from scipy.optimize import least_squares

from ffksm_lite.selfmodel.model import FFKSM, ModelConfig
from ffksm_lite.selfmodel.query import EndEffectorConfig, EndEffectorModel
from ffksm_lite.selfmodel.view import SelfModel, ViewGeometry
from ffksm_lite.tasks.ik import IKConfig, map_starts, solve_ik, solve_trajectory, spiral_paper_frame, spiral_world

DATA = Path(__file__).resolve().parents[1] / "data" / "scenes" / "spiral_paper_frame.csv"


def test_spiral_closed_form_and_shipped_copy():
    s = spiral_paper_frame(1000)
    np.testing.assert_allclose(s[0], [0.02, 0.0, 0.08])
    np.testing.assert_allclose(s[-1], [0.02 + 0.04 * np.pi, 0.0, 0.08 + 0.032 * np.pi], atol=1e-12)
    np.testing.assert_allclose(np.loadtxt(DATA, delimiter=","), s, atol=1e-9)


def test_placed_spiral_is_reachable_by_the_true_arm(arm2):
    lo, hi = np.radians(-90), np.radians(90)
    f = lambda q, p: arm2.ee_position_world(q) - p  # noqa: E731
    targets = spiral_world(1000)[::10]
    starts = np.random.default_rng(0).uniform(lo, hi, (10, 4))
    q = min((least_squares(f, s, args=(targets[0],), bounds=(lo, hi)) for s in starts), key=lambda o: o.cost).x
    worst = 0.0
    for p in targets:
        o = least_squares(f, q, args=(p,), bounds=(lo, hi))
        q = o.x
        worst = max(worst, float(np.linalg.norm(o.fun)))
    assert worst < 1e-4  # every point reached to 0.1 mm within the joint limits


def _blob_field(small_dataset):
    """An end-effector field with a known centre c(A2, A3) in X' (as in tests/test_query.py)."""
    sm = SelfModel(FFKSM(ModelConfig().for_robot(small_dataset.robot)), ViewGeometry.from_dataset(small_dataset))
    ee = EndEffectorModel(sm, EndEffectorConfig(threshold=0.3))

    def centre(a23):
        return torch.stack([0.2 * torch.cos(a23[0]), 0.05 * torch.sin(a23[1]), 0.1 + 0.1 * torch.sin(a23[0])])

    ee._features = lambda X: X
    ee._occupancy = lambda X, a23: torch.exp(-((X - centre(a23)) ** 2).sum(-1) / 0.02**2)
    ee.coarse_features, ee.fine = ee.coarse, None
    return ee


def test_gradient_ik_reaches_a_target_of_a_known_field(small_dataset):
    ee = _blob_field(small_dataset)
    goal = np.array([25.0, -30.0, 40.0, 20.0])
    target = ee.world_np(goal)
    res = solve_ik(ee, target, [0.0, 0.0, 0.0, 0.0], IKConfig())
    assert res.converged and res.loss_m2 < 1e-5
    assert np.linalg.norm(ee.world_np(res.angles_deg) - target) < 0.0035
    assert np.all(np.abs(res.angles_deg) <= 90.0)


def test_trajectory_warm_starts_and_stays_near_the_previous_solution(small_dataset):
    ee = _blob_field(small_dataset)
    path = np.array([[20.0 + k, -30.0, 40.0 - k, 10.0] for k in range(0, 20, 2)])
    targets = np.stack([ee.world_np(q) for q in path])
    out = solve_trajectory(ee, targets, path[0], IKConfig(first_starts=2), progress=False)
    assert out["converged"].all()
    steps = np.abs(np.diff(out["angles_deg"], axis=0)).max()
    assert steps < 10.0  # no jumps to another branch between neighbouring targets
    cold = [solve_ik(ee, t, [0.0, 0.0, 0.0, 0.0]).iterations for t in targets[1:4]]
    assert out["iterations"][1:4].mean() < np.mean(cold)  # the warm start saves work


def test_map_starts_put_the_model_end_effector_near_the_target_in_separate_basins(small_dataset):
    ee = _blob_field(small_dataset)
    target = ee.world_np([25.0, -30.0, 40.0, 20.0])
    cfg = IKConfig(map_step_deg=15.0)
    starts = map_starts(ee, target, 5, cfg, min_separation_deg=30.0)
    assert starts.shape == (5, 4) and np.all(np.abs(starts) <= 90.0)
    dist = [np.linalg.norm(ee.world_np(q) - target) for q in starts]
    assert dist[0] < 0.03  # a 15 deg grid lands within a few cm of any reachable target
    assert dist[0] <= min(dist) + 0.01  # best first, up to the coarse table's own error
    sep = [np.abs(a - b).max() for i, a in enumerate(starts) for b in starts[:i]]
    assert min(sep) >= 30.0
    res = solve_ik(ee, target, starts[0], IKConfig())
    assert res.converged


def test_patience_stops_a_solve_that_cannot_improve(small_dataset):
    ee = _blob_field(small_dataset)
    unreachable = ee.sm.J.numpy() + np.array([0.0, 0.0, 1.0])  # a metre above J: beyond any blob centre
    slow = solve_ik(ee, unreachable, [0.0, 0.0, 0.0, 0.0], IKConfig(max_iterations=1000, patience=None))
    quick = solve_ik(ee, unreachable, [0.0, 0.0, 0.0, 0.0], IKConfig(max_iterations=1000, patience=100))
    assert not quick.converged and slow.iterations == 1000 and quick.iterations < 1000
    assert quick.loss_m2 <= 1.02 * slow.loss_m2  # stopping early gave up (almost) nothing
