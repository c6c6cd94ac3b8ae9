"""Naming the damaged link on known cases: a self-model that renders the undamaged arm exactly
(and one blurred at its edges, as a learned one is), the damaged arm from the family in the
simulator."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from ffksm_lite.robot.arms import load_robot
from ffksm_lite.robot.damage_family import Damage, damageable_links, damaged_robot
from ffksm_lite.tasks.localisation import (
    NO_DAMAGE,
    UNDECIDED,
    LinkCalibration,
    LocaliseConfig,
    link_labels_at,
    localise,
    region_scores,
)


@pytest.fixture(scope="module")
def arm2():
    return load_robot("arm2")


def _soft(masks, blur_px):
    return np.stack([gaussian_filter(m.astype(float), blur_px) for m in masks]) if blur_px else masks.astype(float)


@pytest.fixture(scope="module")
def case(arm2, exact_masks):
    rng = np.random.default_rng(3)
    calib_deg, test_deg = rng.uniform(-80, 80, (40, 4)), rng.uniform(-80, 80, (12, 4))
    links = arm2.moving_links
    labels = {"calib": link_labels_at(arm2, calib_deg), "test": link_labels_at(arm2, test_deg)}
    nominal = {"calib": exact_masks(arm2, calib_deg), "test": exact_masks(arm2, test_deg)}
    return arm2, links, test_deg, labels, nominal


@pytest.mark.parametrize("blur_px", [0.0, 0.7])
def test_the_damaged_link_is_named_and_the_control_is_not(case, blur_px, exact_masks):
    arm2, links, test_deg, labels, nominal = case
    cfg = LocaliseConfig()
    calibration = LinkCalibration.fit(
        links, region_scores(_soft(nominal["calib"], blur_px), nominal["calib"], labels["calib"], len(links)), cfg.quantile
    )
    damageable = [link for link, _ in damageable_links(arm2)]
    pred = _soft(nominal["test"], blur_px)
    for damage in (
        Damage(),
        Damage("bend_out_of_plane", "forearm", "A3", 20.0),
        Damage("bend_in_plane", "upper_arm", "A2", -20.0),
        Damage("bend_out_of_plane", "wrist", "ee_mount", 30.0),
    ):
        seen = exact_masks(damaged_robot(arm2, damage), test_deg)
        found = localise(region_scores(pred, seen, labels["test"], len(links)), calibration, damageable, cfg)
        assert found.answer == damage.damaged_link, (damage.name, found.to_dict())
        assert found.confidence >= cfg.min_confidence and sum(found.posterior.values()) == pytest.approx(1.0)
    assert found.answer != NO_DAMAGE


def test_too_few_frames_or_too_little_evidence_is_undecided(case, exact_masks):
    arm2, links, test_deg, labels, nominal = case
    cfg = LocaliseConfig(min_frames=5)
    scores = region_scores(nominal["calib"].astype(float), nominal["calib"], labels["calib"], len(links))
    calibration = LinkCalibration.fit(links, scores, cfg.quantile)
    seen = exact_masks(damaged_robot(arm2, Damage("bend_out_of_plane", "forearm", "A3", 20.0)), test_deg[:3])
    short = localise(
        region_scores(nominal["test"][:3].astype(float), seen, labels["test"][:3], len(links)),
        calibration,
        ["upper_arm", "forearm", "wrist"],
        cfg,
    )
    assert short.answer == UNDECIDED and short.frames == 3
    # the end effector over its threshold in 2 of 10 frames, every other link in none: a moved end
    # effector (rate 0.5) explains it with likelihood 0.5^10, an unmoved one (0.02) with 0.02^2 0.98^8;
    # the forearm and upper-arm hypotheses also move links that never elevated (per link 0.5^10 against
    # 0.98^10). The wrist's posterior is 0.74: not enough to answer
    some = np.zeros((10, len(links)))
    some[:2, -1] = calibration.thresholds[-1] + 1.0
    found = localise(some, calibration, ["upper_arm", "forearm", "wrist"], LocaliseConfig(moved_rate=0.5))
    likelihood = {"none": 0.02**2 * 0.98**8, "wrist": 0.5**10, "forearm": 0.5**20 / 0.98**10, "upper_arm": 0.5**30 / 0.98**20}
    assert found.answer == UNDECIDED
    assert found.confidence == pytest.approx(likelihood["wrist"] / sum(likelihood.values()), rel=1e-9)
    assert found.elevated["end_effector"] == (2, 10)


def test_bad_inputs_to_the_localiser_are_refused(case):
    arm2, links, *_ = case
    with pytest.raises(ValueError, match="quantile"):
        LocaliseConfig(quantile=0.3)
    with pytest.raises(ValueError, match="at least 10"):
        LinkCalibration.fit(links, np.zeros((5, len(links))), 0.98)
    with pytest.raises(ValueError, match="alike"):
        region_scores(np.zeros((2, 4, 4)), np.zeros((2, 4, 5)), np.zeros((2, 4, 4)), 4)
    calibration = LinkCalibration.fit(links, np.zeros((20, len(links))), 0.98)
    hidden = np.zeros((20, len(links)))
    hidden[:, -1] = np.nan  # a link no frame shows (a frame without geometry) is left unread
    unread = LinkCalibration.fit(links, hidden, 0.98)
    assert np.isnan(unread.thresholds[-1]) and not np.isnan(unread.thresholds[:-1]).any()
    assert localise(np.ones((6, len(links))), unread, [links[0]], LocaliseConfig()).elevated[links[-1]] == (0, 0)
    with pytest.raises(ValueError, match="not among the moving links"):
        localise(np.zeros((6, len(links))), calibration, ["elbow"], LocaliseConfig())


def test_the_link_labels_cover_the_body_silhouette_exactly(case):
    arm2, links, test_deg, labels, nominal = case
    np.testing.assert_array_equal(labels["test"] >= 0, nominal["test"])
    assert set(np.unique(labels["test"])) <= {-1, *range(len(links))}
    assert (labels["test"] == links.index("end_effector")).any()


def test_the_confusion_matrix_counts_truth_against_answer():
    from ffksm_lite.tasks.diagnosis import CaseDiagnosis, confusion, true_reading

    cases = [
        CaseDiagnosis({}, "none", "none", 0.95, 5),
        CaseDiagnosis({}, "forearm", "forearm", 0.97, 6),
        CaseDiagnosis({}, "forearm", "undecided", 0.6, None),
        CaseDiagnosis({}, "wrist", "forearm", 0.91, 9),
    ]
    rows, cols, m = confusion(cases, ["upper_arm", "forearm", "wrist"])
    assert rows == ["none", "upper_arm", "forearm", "wrist"] and cols[-1] == "undecided"
    assert m[rows.index("forearm"), cols.index("forearm")] == 1 and m[rows.index("forearm"), cols.index("undecided")] == 1
    assert m[rows.index("wrist"), cols.index("forearm")] == 1 and m.sum() == 4 and [c.correct for c in cases] == [1, 1, 0, 0]
    r = true_reading({"kind": "shorten", "link": "forearm", "joint": "A3", "amount": 0.01})
    assert r["shorten_m"] == 0.01 and r["bend_in_plane_deg"] == r["bend_out_of_plane_deg"] == 0.0
