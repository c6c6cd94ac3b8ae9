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
    grow_labels,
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
    # an exact render scores 0 on every undamaged frame, so any pixel it misses ranks above them all,
    # and a moved link's pixels at a joint, grown into the region of the unmoved link before it,
    # would count as fully as the moved link's own: exact renders are read with ungrown regions
    cfg = LocaliseConfig(grow_px=0) if blur_px == 0 else LocaliseConfig()
    calib_scores = region_scores(_soft(nominal["calib"], blur_px), nominal["calib"], labels["calib"], len(links), cfg.grow_px)
    calibration = LinkCalibration.fit(links, calib_scores, cfg.grow_px)
    damageable = [link for link, _ in damageable_links(arm2)]
    pred = _soft(nominal["test"], blur_px)
    for damage in (
        Damage(),
        Damage("bend_out_of_plane", "forearm", "A3", 20.0),
        Damage("bend_in_plane", "upper_arm", "A2", -20.0),
        Damage("bend_out_of_plane", "wrist", "ee_mount", 30.0),
    ):
        seen = exact_masks(damaged_robot(arm2, damage), test_deg)
        found = localise(region_scores(pred, seen, labels["test"], len(links), cfg.grow_px), calibration, damageable, cfg)
        assert found.answer == damage.damaged_link, (damage.name, found.to_dict())
        assert found.confidence >= cfg.min_confidence and sum(found.posterior.values()) == pytest.approx(1.0)
    assert found.answer != NO_DAMAGE


def test_too_few_frames_or_too_little_evidence_is_undecided(case, exact_masks):
    arm2, links, test_deg, labels, nominal = case
    cfg = LocaliseConfig(min_frames=5, grow_px=0)
    scores = region_scores(nominal["calib"].astype(float), nominal["calib"], labels["calib"], len(links))
    calibration = LinkCalibration.fit(links, scores, 0)
    seen = exact_masks(damaged_robot(arm2, Damage("bend_out_of_plane", "forearm", "A3", 20.0)), test_deg[:3])
    short = localise(
        region_scores(nominal["test"][:3].astype(float), seen, labels["test"][:3], len(links)),
        calibration,
        ["upper_arm", "forearm", "wrist"],
        cfg,
    )
    assert short.answer == UNDECIDED and short.frames == 3
    # 20 distinct undamaged scores per link; ten frames score every link below all of them (rank
    # 0.5/21) but the end effector above all of them (rank 20.5/21) in six: under a moved link a rank
    # u has density w a u^(a-1) + 1 - w against 1 unmoved, and each hypothesis moves the links after
    # its own. The wrist's posterior falls short of the confidence standard
    ranked = LinkCalibration.fit(links, np.tile(np.arange(1.0, 21.0)[:, None], (1, len(links))), 0)
    some = np.zeros((10, len(links)))
    some[:6, -1] = 100.0
    a, w = 4.0, 0.8
    found = localise(some, ranked, ["upper_arm", "forearm", "wrist"], LocaliseConfig(moved_shape=a, moved_share=w, grow_px=0))
    low, high = np.log(w * a * (0.5 / 21) ** (a - 1) + 1 - w), np.log(w * a * (20.5 / 21) ** (a - 1) + 1 - w)
    ee = 6 * high + 4 * low
    ll = {"none": 0.0, "wrist": ee, "forearm": ee + 10 * low, "upper_arm": ee + 20 * low}
    total = sum(np.exp(v) for v in ll.values())
    assert found.answer == UNDECIDED and found.confidence == pytest.approx(max(np.exp(v) for v in ll.values()) / total)
    assert found.posterior["wrist"] == pytest.approx(np.exp(ll["wrist"]) / total, rel=1e-9)
    assert found.evidence["end_effector"] == (pytest.approx(ee), 10)
    # four more frames with the end effector high make the wrist the confident answer
    more = np.zeros((14, len(links)))
    more[:10, -1] = 100.0
    assert (
        localise(more, ranked, ["upper_arm", "forearm", "wrist"], LocaliseConfig(moved_shape=a, moved_share=w, grow_px=0)).answer
        == "wrist"
    )


def test_a_rank_is_the_mid_rank_among_the_undamaged_scores():
    links = ("a", "b")
    cal = LinkCalibration.fit(links, np.column_stack([np.arange(10.0), np.zeros(10)]), 0)
    u = cal.ranks(np.array([[-1.0, 0.0], [4.0, 1.0], [np.nan, -1.0]]))
    np.testing.assert_allclose(u[:2], [[0.5 / 11, 5.5 / 11], [5.0 / 11, 10.5 / 11]])  # ties split, a score among ten
    assert np.isnan(u[2, 0]) and u[2, 1] == pytest.approx(0.5 / 11)


def test_a_grown_region_takes_the_empty_pixels_nearest_each_link():
    labels = np.full((1, 5, 9), -1)
    labels[0, 2, 1], labels[0, 2, 7] = 0, 1
    grown = grow_labels(labels, 2)[0]
    assert (grown[2, 0:4] == 0).all() and (grown[2, 5:9] == 1).all() and grown[2, 4] == -1  # 3 px from both
    assert grown[0, 1] == 0 and grown[0, 0] == -1 and grown[0, 3] == -1  # 2 px away; sqrt(5) and sqrt(8) > 2
    np.testing.assert_array_equal(grow_labels(labels, 0), labels)
    pred, mask = np.zeros((1, 5, 9)), np.zeros((1, 5, 9))
    mask[0, 2, 2] = 1.0  # a pixel the description leaves empty but the camera sees, next to link 0
    assert region_scores(pred, mask, labels, 2)[0, 0] == 0.0 and region_scores(pred, mask, labels, 2, 2)[0, 0] > 0


def test_bad_inputs_to_the_localiser_are_refused(case):
    arm2, links, *_ = case
    with pytest.raises(ValueError, match="moved_shape"):
        LocaliseConfig(moved_shape=1.0)
    with pytest.raises(ValueError, match="at least 10"):
        LinkCalibration.fit(links, np.zeros((5, len(links))), 0)
    with pytest.raises(ValueError, match="alike"):
        region_scores(np.zeros((2, 4, 4)), np.zeros((2, 4, 5)), np.zeros((2, 4, 4)), 4)
    calibration = LinkCalibration.fit(links, np.zeros((20, len(links))), 0)
    hidden = np.zeros((20, len(links)))
    hidden[:, -1] = np.nan  # a link no frame shows (a frame without geometry) is left unread
    unread = LinkCalibration.fit(links, hidden, 0)
    assert not unread.read[-1] and unread.read[:-1].all()
    assert localise(np.ones((6, len(links))), unread, [links[0]], LocaliseConfig(grow_px=0)).evidence[links[-1]] == (0.0, 0)
    with pytest.raises(ValueError, match="not among the moving links"):
        localise(np.zeros((6, len(links))), calibration, ["elbow"], LocaliseConfig(grow_px=0))
    with pytest.raises(ValueError, match="grow_px"):
        localise(np.zeros((6, len(links))), calibration, [links[0]], LocaliseConfig(grow_px=3))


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


def test_a_users_arm_is_labelled_link_by_link_and_its_bent_upper_arm_named(tmp_path, exact_masks):
    from ffksm_lite.robot.description import load_description
    from ffksm_lite.robot.desk_arm import write_desk_arm_package

    desk = load_description(write_desk_arm_package(tmp_path / "ws"))
    rng = np.random.default_rng(5)
    calib_deg, test_deg = rng.uniform(-60, 60, (20, 4)), rng.uniform(-60, 60, (8, 4))
    labels, masks = link_labels_at(desk, calib_deg), exact_masks(desk, calib_deg)
    np.testing.assert_array_equal(labels >= 0, masks)  # every pixel of the body belongs to one moving link
    damageable = [link for link, _ in damageable_links(desk)]
    assert all((labels == desk.moving_links.index(link)).any() for link in damageable)
    cfg, blur = LocaliseConfig(), 0.7  # exact renders softened at the edges, as a learned model's are
    n = len(desk.moving_links)
    calibration = LinkCalibration.fit(
        desk.moving_links, region_scores(_soft(masks, blur), masks, labels, n, cfg.grow_px), cfg.grow_px
    )
    bent = damaged_robot(desk, Damage("bend_in_plane", *damageable_links(desk)[0], 30.0))
    scores = region_scores(
        _soft(exact_masks(desk, test_deg), blur), exact_masks(bent, test_deg), link_labels_at(desk, test_deg), n, cfg.grow_px
    )
    found = localise(scores, calibration, damageable, cfg)
    assert found.answer == damageable[0], found.to_dict()
