"""The end effector's position supervised directly: the known positions in the model's frame, the
loss against a pose-by-pose reference of the read, and training with it."""

import numpy as np
import pytest
import torch

from ffksm_lite.selfmodel.ee_position import CUBE_HALF_WIDTH_M, CUBE_SPACING_M, ee_position_loss_mm2, ee_positions_virtual
from ffksm_lite.selfmodel.model import FFKSM, ModelConfig, occupancy_from_heads
from ffksm_lite.selfmodel.rays import first_two_joints_rotation
from ffksm_lite.selfmodel.train import train
from ffksm_lite.selfmodel.train_config import TrainConfig, config_differences
from ffksm_lite.selfmodel.view import ViewGeometry


def _geometry(ds):
    g = ViewGeometry.from_dataset(ds)
    return (torch.as_tensor(v, dtype=torch.float32) for v in (g.J_world, g.yaw_axis_world, g.pitch_axis_world))


def test_the_known_positions_in_x_prime_map_back_onto_forward_kinematics(small_dataset):
    J, yaw, pitch = _geometry(small_dataset)
    frames = np.arange(10)
    v = ee_positions_virtual(small_dataset, frames, J, yaw, pitch)
    angles = torch.as_tensor(np.radians(small_dataset.angles_deg[frames]), dtype=torch.float32)
    world = J + torch.einsum("bij,bj->bi", first_two_joints_rotation(angles, yaw, pitch), v)
    robot = small_dataset.robot
    fk = np.stack([robot.ee_position_world(np.radians(a)) for a in small_dataset.angles_deg[frames]])
    np.testing.assert_allclose(world.numpy(), fk, atol=1e-6)


def _reference_loss_mm2(model, true_v, a23):
    """The read pose by pose: the occupancy-weighted mean of a 19^3 cube around the known position."""
    n = int(round(2 * CUBE_HALF_WIDTH_M / CUBE_SPACING_M)) + 1
    a = torch.linspace(-CUBE_HALF_WIDTH_M, CUBE_HALF_WIDTH_M, n)
    cube = torch.stack(torch.meshgrid(a, a, a, indexing="ij"), -1).reshape(-1, 3)
    out = []
    for c, q in zip(true_v, a23):
        X = cube + c
        w = occupancy_from_heads(*model.heads(model.coordinate_features(X) + model.image_bias(q.reshape(1, 2))))
        est = (w[:, None] * X).sum(0) / w.sum()
        out.append(((est - c) ** 2).sum())
    return 1e6 * torch.stack(out).mean()


def test_the_batched_loss_is_the_pose_by_pose_read_and_has_a_finite_gradient():
    torch.manual_seed(0)
    model = FFKSM(ModelConfig(reach_m=0.4))
    true_v = torch.tensor([[0.10, 0.02, 0.15], [-0.05, 0.08, 0.20], [0.0, -0.1, 0.05]])
    a23 = torch.tensor([[0.3, -0.2], [1.0, 0.5], [-0.7, 0.1]])
    loss = ee_position_loss_mm2(model, true_v, a23)
    assert loss.item() == pytest.approx(_reference_loss_mm2(model, true_v, a23).item(), rel=1e-4)
    assert 0 < loss.item() < 3 * (1000 * CUBE_HALF_WIDTH_M) ** 2  # inside the cube: below its corner's distance squared
    loss.backward()
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads) and any(g.abs().sum() > 0 for g in grads)


class _Faint(torch.nn.Module):
    """A stand-in field with one raw density everywhere and full visibility."""

    def __init__(self, raw: float):
        super().__init__()
        self.raw = torch.nn.Parameter(torch.tensor(raw))

    def image_bias(self, a23_rad):
        return torch.zeros(a23_rad.shape[0], 1)

    def points(self, X, bias):
        return torch.ones(X.shape[:2]), self.raw.expand(X.shape[:2])


def test_a_pose_where_the_model_sees_nothing_costs_the_cube_half_width_squared_and_pulls_occupancy_in():
    true_v = torch.tensor([[0.10, 0.02, 0.15], [0.0, -0.1, 0.05]])
    a23 = torch.zeros(2, 2)
    lost_mm2 = (1000 * CUBE_HALF_WIDTH_M) ** 2
    empty = _Faint(-1.0)  # no density anywhere: nothing to read, nothing to follow
    assert ee_position_loss_mm2(empty, true_v, a23).item() == pytest.approx(lost_mm2, rel=1e-6)
    faint = _Faint(1e-12)  # a density too faint to read (float32 occupancy 0) whose gradient is alive
    loss = ee_position_loss_mm2(faint, true_v, a23)
    assert loss.item() == pytest.approx(lost_mm2, rel=1e-6)
    loss.backward()
    assert faint.raw.grad is not None and faint.raw.grad.item() < 0  # a descent step raises the occupancy


def test_the_weight_supervises_only_an_end_effector_model_and_must_be_a_number_at_or_above_zero():
    with pytest.raises(ValueError, match="target='ee'"):
        TrainConfig(ee_position_weight=1e-3, target="body")
    for bad in (-1e-3, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="ee_position_weight"):
            TrainConfig(ee_position_weight=bad, target="ee")
    with pytest.raises(ValueError, match="ee_position_poses"):
        TrainConfig(ee_position_poses=0, target="ee")


def test_a_run_folder_from_before_the_setting_existed_is_a_run_without_it():
    old = {"train_config": {k: v for k, v in TrainConfig(target="ee").to_dict().items() if not k.startswith("ee_position")}}
    assert config_differences(old, {"train_config": TrainConfig(target="ee").to_dict()}) == []
    diffs = config_differences(old, {"train_config": TrainConfig(target="ee", ee_position_weight=1e-3).to_dict()})
    assert diffs == ["train_config.ee_position_weight: 0.0 there, 0.001 asked"]


def test_training_with_the_position_loss_runs_and_a_rerun_with_another_weight_is_refused(small_dataset, tmp_path):
    tiny = dict(steps=3, eval_every=3, warmup_steps=1, images_per_batch=4, rays_per_image=8, eval_images=2, target="ee")
    sm = train(small_dataset, tmp_path / "run", TrainConfig(ee_position_weight=1e-3, ee_position_poses=2, **tiny), progress=False)
    assert all(torch.isfinite(p).all() for p in sm.model.parameters())
    with pytest.raises(ValueError, match="ee_position_weight"):
        train(small_dataset, tmp_path / "run", TrainConfig(ee_position_weight=2e-3, ee_position_poses=2, **tiny), progress=False)
