"""The refinement: the network fine-tuned through a fitted correction, on a damage the correction
alone cannot represent (a bend part-way along the forearm read as a bend at its far end)."""

import math

import numpy as np
import pytest
import torch

from ffksm_lite.robot.arms import load_robot
from ffksm_lite.selfmodel.correction import CorrectedSelfModel
from ffksm_lite.tasks.refine import RefineConfig, RefineDiverged, refine_corrected
from ffksm_lite.tasks.repair import CorrectionFit


@pytest.fixture(scope="module")
def case():
    from ffksm_lite.selfmodel.shipped import load_shipped

    sm, _ = load_shipped("arm2_body")
    arm2 = load_robot("arm2")
    truth = CorrectedSelfModel(sm, arm2, "forearm", "A3", cut_fraction=0.5)
    with torch.no_grad():
        truth.omega.copy_(torch.as_tensor(math.radians(20.0) * truth.in_plane_axis, dtype=torch.float32))
    q_deg = np.random.default_rng(5).uniform(-60, 60, (8, 4))
    masks = truth.render_images(q_deg, n_samples=32).numpy() > 0.5
    # the wrong cut: the far end of the forearm, bent by the same angle
    omega = (math.radians(20.0) * truth.in_plane_axis).tolist()
    fit = CorrectionFit("forearm", "A3", 1.0, 0.01, {}, 0.0, 0.0, omega, [0.0, 0.0, 0.0], [])
    return sm, arm2, q_deg, masks, fit


def _mse(model, q_deg, masks) -> float:
    return float(((model.render_images(q_deg, n_samples=32).numpy() - masks) ** 2).mean())


def test_the_refinement_takes_up_what_the_correction_cannot_say_and_leaves_the_shipped_model_alone(case):
    sm, arm2, q_deg, masks, fit = case
    for p in sm.model.parameters():  # as a model in training would be: a refinement of the shipped weights would clear it
        p.requires_grad_(True)
    before = [p.detach().clone() for p in sm.model.parameters()]
    train, held = slice(0, 6), slice(6, 8)
    cfg = RefineConfig(steps=40, lr=3e-4, rays_per_frame=128, n_samples=32)
    refined = refine_corrected(fit, sm, arm2, q_deg[train], masks[train], cfg)
    still_trainable = all(p.requires_grad for p in sm.model.parameters())
    corrected = fit.corrected(sm, arm2)  # wraps the shipped model itself, and freezes it
    assert len(refined.curve) == 40 and refined.seconds > 0
    assert _mse(refined.model, q_deg[train], masks[train]) < 0.8 * _mse(corrected, q_deg[train], masks[train])
    assert _mse(refined.model, q_deg[held], masks[held]) < _mse(corrected, q_deg[held], masks[held])
    assert refined.model.reading() == pytest.approx(corrected.reading())  # the correction is held
    assert still_trainable and all(torch.equal(p, q) for p, q in zip(sm.model.parameters(), before, strict=True))


def test_no_steps_is_the_correction_alone_and_bad_input_is_refused(case):
    sm, arm2, q_deg, masks, fit = case
    alone = refine_corrected(fit, sm, arm2, q_deg[:2], masks[:2], RefineConfig(steps=0))
    np.testing.assert_allclose(alone.model.render_images(q_deg[:1]), fit.corrected(sm, arm2).render_images(q_deg[:1]))
    with pytest.raises(ValueError, match="finite"):
        refine_corrected(fit, sm, arm2, np.full((1, 4), np.nan), masks[:1], RefineConfig(steps=1))
    with pytest.raises(ValueError, match="frames"):
        refine_corrected(fit, sm, arm2, q_deg[:2], np.zeros((2, 5, 5), bool), RefineConfig(steps=1))
    with pytest.raises(ValueError, match="uniform_share"):
        RefineConfig(uniform_share=1.5)


def test_a_refinement_that_diverges_says_so_and_leaves_the_shipped_model_alone(case):
    sm, arm2, q_deg, masks, fit = case
    for p in sm.model.parameters():  # as a model in training would be: a refinement of the shipped weights would clear it
        p.requires_grad_(True)
    before = [p.detach().clone() for p in sm.model.parameters()]
    with pytest.raises(RefineDiverged, match="diverged at step"):
        refine_corrected(fit, sm, arm2, q_deg[:2], masks[:2], RefineConfig(steps=20, lr=1e30, rays_per_frame=16, n_samples=8))
    assert all(torch.equal(p, q) for p, q in zip(sm.model.parameters(), before, strict=True))
