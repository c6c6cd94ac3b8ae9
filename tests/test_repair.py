"""The correction: a rigid motion of the body beyond a cut of one link, applied to the shipped
self-model, checked against the description's kinematics, and fitted back from frames it rendered
itself (a synthetic damage it can represent exactly)."""

import math

import numpy as np
import pytest
import torch

from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.transforms import make_T, rot_axis
from ffksm_lite.selfmodel.correction import (
    WEIGHT_FLOOR,
    CorrectedEndEffector,
    CorrectedSelfModel,
    axis_angle_matrix,
    link_pose_torch,
)
from ffksm_lite.tasks.repair import CorrectionDidNotConverge, FitConfig, fit_correction


@pytest.fixture(scope="module")
def shipped():
    from ffksm_lite.selfmodel.shipped import load_shipped

    sm, _ = load_shipped("arm2_body")
    return sm, load_robot("arm2")


def test_axis_angle_matches_rodrigues_and_is_smooth_at_zero():
    w = torch.tensor([0.3, -0.2, 0.5], dtype=torch.float64)
    np.testing.assert_allclose(axis_angle_matrix(w).numpy(), rot_axis(w.numpy(), float(w.norm())), atol=1e-12)
    zero = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    axis_angle_matrix(zero)[1, 0].backward()  # d R[1,0] / d omega_z = 1 at zero
    np.testing.assert_allclose(zero.grad.numpy(), [0, 0, 1], atol=1e-12)


def test_a_zero_correction_is_the_self_model_and_a_bend_moves_only_the_far_body(shipped):
    sm, arm2 = shipped
    c = CorrectedSelfModel(sm, arm2, "forearm", "A3")
    q_deg = np.array([[10.0, 20.0, -30.0, 40.0]])
    idx = torch.nonzero(sm.grid.hits).squeeze(1)[None, ::7]
    angles = torch.as_tensor(np.radians(q_deg), dtype=torch.float32)
    with torch.no_grad():
        # exact but for the blend's terms left out where they weigh under WEIGHT_FLOOR
        np.testing.assert_allclose(c.render_rays(angles, idx, 48), sm.render_rays(angles, idx, 48), atol=WEIGHT_FLOOR)
        c.omega.copy_(torch.as_tensor(math.radians(25.0) * c.out_of_plane_axis, dtype=torch.float32))
        T = arm2.link_poses(np.radians(q_deg[0]))
        mount = T["forearm"] @ make_T(t=c.t_cut_m)
        turn = mount @ make_T(rot_axis(c.out_of_plane_axis, math.radians(25.0))) @ np.linalg.inv(mount)
        as_points = lambda *X: torch.as_tensor(np.stack(X), dtype=torch.float32)[None]  # noqa: E731
        upper_mid = (T["upper_arm"][:3, 3] + T["forearm"][:3, 3]) / 2  # 6 cm before the forearm's joint
        ee = T["end_effector"][:3, 3]
        # before the mount nothing moves; beyond it, the body is the old one carried by the bend (the
        # soft cut still lets 1 - sigmoid(5) = 0.7% of the old body through 5 cm past the mount)
        np.testing.assert_allclose(
            c.occupancy(as_points(upper_mid), angles), sm.occupancy(as_points(upper_mid), angles), atol=1e-4
        )
        np.testing.assert_allclose(
            c.occupancy(as_points((turn @ [*ee, 1.0])[:3]), angles), sm.occupancy(as_points(ee), angles), atol=1e-2
        )
        assert float(sm.occupancy(as_points(ee), angles)) > 0.1  # the end effector's centre is body
    assert c.reading()["bend_out_of_plane_deg"] == pytest.approx(25.0, abs=1e-4) and abs(c.reading()["bend_in_plane_deg"]) < 1e-4


def test_the_torch_kinematics_are_the_descriptions_and_differentiable():
    arm2 = load_robot("arm2")
    q = np.radians([[10.0, -25.0, 40.0, -70.0], [0.0, 0.0, 0.0, 0.0]])
    for link in arm2.moving_links:
        T = link_pose_torch(arm2, link, torch.as_tensor(q, dtype=torch.float64)).numpy()
        np.testing.assert_allclose(T, np.stack([arm2.link_poses(qb)[link] for qb in q]), atol=1e-12)
    a = torch.as_tensor(q[:1], dtype=torch.float64).requires_grad_(True)
    link_pose_torch(arm2, "wrist", a)[0, :3, 3].sum().backward()
    h, fd = 1e-6, np.zeros(4)
    for i in range(4):
        dq = np.zeros(4)
        dq[i] = h
        fd[i] = (arm2.link_poses(q[0] + dq)["wrist"][:3, 3].sum() - arm2.link_poses(q[0] - dq)["wrist"][:3, 3].sum()) / (2 * h)
    np.testing.assert_allclose(a.grad.numpy()[0], fd, atol=1e-7)


def test_the_corrected_end_effector_is_the_old_one_carried_by_the_correction():
    from ffksm_lite.selfmodel.ee_read import shipped_ee_threshold
    from ffksm_lite.selfmodel.query import EndEffectorConfig, EndEffectorModel
    from ffksm_lite.selfmodel.shipped import load_shipped

    ee_sm, meta = load_shipped("arm2_ee")
    arm2 = load_robot("arm2")
    ee = EndEffectorModel(ee_sm, EndEffectorConfig(shipped_ee_threshold(meta)))
    c = CorrectedSelfModel(ee_sm, arm2, "forearm", "A3", cut_fraction=0.5)
    q_deg = np.array([15.0, 30.0, -20.0, 35.0])
    np.testing.assert_allclose(CorrectedEndEffector(ee, c).world_np(q_deg), ee.world_np(q_deg), atol=1e-6)
    with torch.no_grad():
        c.omega.copy_(torch.as_tensor(math.radians(20.0) * c.in_plane_axis, dtype=torch.float32))
        c.delta_m.copy_(torch.tensor([0.0, 0.0, -0.01]))
    cut = arm2.link_poses(np.radians(q_deg))["forearm"] @ make_T(t=c.t_cut_m)
    C = make_T(rot_axis(c.in_plane_axis, math.radians(20.0)), [0.0, 0.0, -0.01])
    expected = (cut @ C @ np.linalg.inv(cut) @ [*ee.world_np(q_deg), 1.0])[:3]
    corrected = CorrectedEndEffector(ee, c)
    np.testing.assert_allclose(corrected.world_np(q_deg), expected, atol=1e-5)
    a = torch.as_tensor(np.radians(q_deg), dtype=torch.float32).requires_grad_(True)
    corrected.world(a).sum().backward()  # gradient IK needs all four angles
    assert torch.all(a.grad != 0)
    a23, moved = corrected.virtual_table(30.0)
    J = ee_sm.J.numpy().astype(float)
    k = len(a23) // 2
    np.testing.assert_allclose(J + moved[k], corrected.world_np([0.0, 0.0, *a23[k]]), atol=0.02)  # the coarse grid's map


def test_a_known_correction_is_fitted_back_from_four_frames_at_its_cut_along_the_next_link(shipped):
    sm, arm2 = shipped
    truth = CorrectedSelfModel(sm, arm2, "forearm", "A3", cut_fraction=0.5)
    with torch.no_grad():
        truth.omega.copy_(torch.as_tensor(math.radians(15.0) * truth.in_plane_axis, dtype=torch.float32))
    q_deg = np.random.default_rng(2).uniform(-60, 60, (4, 4))
    masks = truth.render_images(q_deg, n_samples=32).numpy() > 0.5
    # the localiser names the link before a link bent part-way along (its region moves whole)
    cfg = FitConfig(steps=60, rays_per_frame=128, n_samples=32, cut_fractions=(1.0,), next_link_cuts=(0.5,))
    fit = fit_correction(sm, arm2, "upper_arm", "A2", q_deg, masks, cfg)
    assert (fit.link, fit.joint, fit.cut_fraction) == ("forearm", "A3", 0.5), fit.loss_by_cut
    assert fit.loss_by_cut["forearm@0.5"] < fit.loss_by_cut["upper_arm@1"], fit.loss_by_cut
    assert fit.reading["bend_in_plane_deg"] == pytest.approx(15.0, abs=1.5), fit.reading
    assert abs(fit.reading["bend_out_of_plane_deg"]) < 2.0 and fit.loss_after < fit.loss_before
    again = fit.corrected(sm, arm2)
    assert again.cut_fraction == 0.5 and again.reading() == pytest.approx(fit.reading)
    with pytest.raises(CorrectionDidNotConverge, match="did not converge"):
        fit_correction(
            sm, arm2, "forearm", "A3", q_deg, masks, FitConfig(steps=3, rays_per_frame=16, n_samples=8, lr_rad=1e-9, lr_m=1e-9)
        )


def test_the_three_parameter_correction_moves_as_the_family_does(shipped):
    sm, arm2 = shipped
    c = CorrectedSelfModel(sm, arm2, "forearm", "A3", dof="bends_and_length")
    assert sum(p.numel() for p in c.parameters()) == 3
    with torch.no_grad():
        c.bends_rad.copy_(torch.tensor([0.1, -0.2]))
        c.shortening_m.copy_(torch.tensor([0.01]))
    r = c.reading()
    assert r["bend_in_plane_deg"] == pytest.approx(math.degrees(0.1), abs=1e-4)
    assert r["bend_out_of_plane_deg"] == pytest.approx(math.degrees(-0.2), abs=1e-4)
    assert r["twist_deg"] == pytest.approx(0.0, abs=1e-5) and r["shorten_m"] == pytest.approx(0.01, abs=1e-7)


def test_bad_corrections_are_refused(shipped):
    sm, arm2 = shipped
    with pytest.raises(ValueError, match="no joint"):
        CorrectedSelfModel(sm, arm2, "forearm", "A2")
    with pytest.raises(ValueError, match="frames"):
        fit_correction(sm, arm2, "forearm", "A3", np.zeros((2, 4)), np.zeros((2, 5, 5), bool), FitConfig())
    with pytest.raises(ValueError, match="finite"):
        fit_correction(sm, arm2, "forearm", "A3", np.full((1, 4), np.nan), np.zeros((1, *sm.image_shape), bool), FitConfig())
    with pytest.raises(ValueError, match="cut_fraction"):
        CorrectedSelfModel(sm, arm2, "forearm", "A3", cut_fraction=1.5)
    with pytest.raises(ValueError, match="cut_fractions"):
        FitConfig(cut_fractions=(0.0,))
    with pytest.raises(ValueError, match="dof"):
        CorrectedSelfModel(sm, arm2, "forearm", "A3", dof="bent")
