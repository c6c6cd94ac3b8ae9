"""The online loop on a known stream: the shipped Arm 2 model watching undamaged frames, then the
forearm bent by 30 degrees (a case of the damage family), rendered exactly by the simulator."""

import numpy as np
import pytest

from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.damage_family import Damage, damaged_robot
from ffksm_lite.tasks.localisation import LinkCalibration, LocaliseConfig, link_labels_at, region_scores
from ffksm_lite.tasks.online_repair import LoopConfig, online_repair
from ffksm_lite.tasks.repair import FitConfig

FAST_FIT = FitConfig(steps=40, rays_per_frame=128, n_samples=32, cut_fractions=(1.0,))


@pytest.fixture(scope="module")
def watched(exact_masks):
    from ffksm_lite.selfmodel.evaluate import evaluate_mse
    from ffksm_lite.selfmodel.shipped import load_shipped

    sm, _ = load_shipped("arm2_body")
    arm2 = load_robot("arm2")
    bent = damaged_robot(arm2, Damage("bend_in_plane", "forearm", "A3", 30.0))
    rng = np.random.default_rng(11)
    calib_deg, before_deg, after_deg = rng.uniform(-80, 80, (30, 4)), rng.uniform(-80, 80, (10, 4)), rng.uniform(-80, 80, (14, 4))
    calib_masks = exact_masks(arm2, calib_deg)
    pred = sm.render_images(calib_deg).numpy()
    grow = LocaliseConfig().grow_px
    scores = region_scores(pred, calib_masks, link_labels_at(arm2, calib_deg), len(arm2.moving_links), grow)
    calibration = LinkCalibration.fit(arm2.moving_links, scores, grow)
    threshold = float(evaluate_mse(sm, calib_deg, calib_masks).max())
    angles = np.concatenate([before_deg, after_deg])
    masks = np.concatenate([exact_masks(arm2, before_deg), exact_masks(bent, after_deg)])
    return sm, arm2, angles, masks, threshold, calibration


def test_the_loop_names_the_bent_link_after_the_damage_and_repairs_the_model(watched):
    sm, arm2, angles, masks, threshold, calibration = watched
    res = online_repair(sm, arm2, angles, masks, 10, threshold, 1, calibration, LoopConfig(fit_frames=6, fit=FAST_FIT))
    kinds = [e.kind for e in res.events]
    assert res.count("named", before_damage=True) == 0 and res.count("repaired", before_damage=True) == 0, res.events
    assert res.named_link == "forearm" and kinds[-1] == "repaired", res.events
    assert res.repaired_frame >= 10 + 5 - 1 and res.frames_to_repair == res.repaired_frame - 9
    assert res.fit.loss_after < res.fit.loss_before and res.fit.reading["bend_in_plane_deg"] > 5.0, res.fit.reading
    assert 0 < res.seconds_to_repair < float(np.nansum(res.seconds_by_frame)) + 1e-9
    assert np.isnan(res.frame_mse[res.repaired_frame + 1 :]).all()  # the loop stopped at the repair
    report = res.to_dict()
    assert report["named_link"] == "forearm" and report["fit"]["cut_fraction"] == 1.0


def test_a_repair_that_does_not_pay_is_rejected_and_the_loop_goes_on(watched):
    sm, arm2, angles, masks, threshold, calibration = watched
    cfg = LoopConfig(fit_frames=6, fit=FAST_FIT, min_repair_gain=0.99)
    res = online_repair(sm, arm2, angles, masks, 10, threshold, 1, calibration, cfg)
    kinds = [e.kind for e in res.events]
    assert "rejected" in kinds and "repaired" not in kinds and res.fit is None, res.events
    assert res.frames_to_repair is None and res.to_dict()["repairs_before_damage"] == 0
    assert kinds.index("rejected") < len(kinds) - 1 or res.events[-1].frame >= 10  # it read on after the rejection


def test_a_stream_too_short_to_decide_says_so_and_bad_streams_are_refused(watched):
    sm, arm2, angles, masks, threshold, calibration = watched
    short = online_repair(sm, arm2, angles[:13], masks[:13], 10, threshold, 1, calibration, LoopConfig(fit=FAST_FIT))
    assert short.fit is None and short.repaired_frame is None and short.seconds_to_repair is None
    assert short.events[-1].kind == "undecided", short.events
    with pytest.raises(ValueError, match="cannot hold a damage"):
        online_repair(sm, arm2, angles, masks[:5], 10, threshold, 1, calibration)
    with pytest.raises(ValueError, match="min_frames"):
        LoopConfig(max_frames=2)
    with pytest.raises(ValueError, match="min_repair_gain"):
        LoopConfig(min_repair_gain=1.0)
