"""Diagnosing a damage over the family of damaged arms: which link (:mod:`ffksm_lite.tasks.localisation`),
and how much (:mod:`ffksm_lite.tasks.repair`), case by case, from frames the camera sees after it.

For every case of :func:`ffksm_lite.robot.damage_family.damage_family` (the undamaged control
among them) the damaged arm babbles ``frames`` poses off the grid (a collection of its own, so
none is a pose the self-model trained on), and the localiser reads them one at a time: its answer
is the first one it gives with confidence (a sequential decision), and the frames it needed are
counted. Each link's undamaged scores (the calibration) come from a collection of undamaged
off-grid frames that no case contains. Where a link is named, the correction is fitted at that
link (or part-way along the next) from the first ``fit_frames`` frames and read against the
case's true damage.

How the localiser reads the scores (how far a link's region grows, the shape and the share of a
moved link's ranks) is chosen (``select``) on a **selection family** of other damages
(``selection``: other angles and lengths, collections of other seeds): of the ``grow_pxs`` x
``moved_shapes`` x ``moved_shares`` candidates, the one correct on most selection cases, the
fewest frames on average breaking a tie. Its confidence standard (``localise.min_confidence``) and
its minimum of frames are not chosen: they are what "confident" means. The family the chapter
reports is scored once, with the choice.

Explained in chapter 8 (``notebooks/08_damage_recovery``).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ffksm_lite.collection.simulated import simulated_dataset
from ffksm_lite.config import option
from ffksm_lite.files import json_fields
from ffksm_lite.robot.damage_family import Damage, FamilyConfig, damage_family, damageable_links, damaged_robot
from ffksm_lite.tasks.localisation import (
    NO_DAMAGE,
    UNDECIDED,
    LinkCalibration,
    LocaliseConfig,
    link_labels_at,
    localise,
    region_scores,
)
from ffksm_lite.tasks.repair import CorrectionDidNotConverge, FitConfig, fit_correction

__all__ = [
    "DiagnosisConfig",
    "CaseDiagnosis",
    "DiagnosisResult",
    "diagnose_family",
    "choose_localise",
    "confusion",
    "true_reading",
]

log = logging.getLogger(__name__)

#: seeds of the calibration collection, of the first case's and of the first selection case's, offset by DiagnosisConfig.seed
CALIBRATION_SEED, FIRST_CASE_SEED, FIRST_SELECTION_SEED = 41, 100, 300


@dataclass(frozen=True)
class DiagnosisConfig:
    """The family, the frames each case shows, and how they are read."""

    family: FamilyConfig = option(FamilyConfig(), "which damages the family holds")
    frames: int = option(20, "off-grid frames each case shows the localiser, at most")
    calibration_frames: int = option(100, "undamaged off-grid frames the per-link calibration comes from")
    fit_frames: int = option(10, "frames the correction is fitted from")
    localise: LocaliseConfig = option(LocaliseConfig(), "how region scores become an answer (grow, shape and share: chosen)")
    fit: FitConfig = option(FitConfig(), "how the correction is fitted")
    select: bool = option(True, "choose the localiser's reading on the selection family (else: read as localise gives)")
    selection: FamilyConfig = option(
        FamilyConfig(bends_deg=(15.0, 25.0), shortenings_m=(0.015,)), "the damages the localiser's reading is chosen on"
    )
    grow_pxs: tuple[int, ...] = option((0, 3, 6), "region growths the selection tries, pixels")
    moved_shapes: tuple[float, ...] = option((2.0, 4.0, 8.0, 16.0), "moved links' rank shapes the selection tries")
    moved_shares: tuple[float, ...] = option((0.5, 0.8, 0.95, 1.0), "moved links' shares of telling frames the selection tries")
    seed: int = option(0, "offset of the collections' seeds")

    def __post_init__(self):
        self.candidates()  # each candidate is a valid reading, or the config is refused here
        if self.frames < self.localise.min_frames or not 1 <= self.fit_frames <= self.frames or self.calibration_frames < 10:
            raise ValueError(
                f"frames ({self.frames}) must reach the localiser's min_frames ({self.localise.min_frames}), fit_frames "
                f"({self.fit_frames}) lie in [1, frames], and calibration_frames ({self.calibration_frames}) be >= 10"
            )

    def candidates(self) -> list[LocaliseConfig]:
        """The readings the selection tries: ``localise`` with each grow, shape and share."""
        return [
            dataclasses.replace(self.localise, grow_px=g, moved_shape=a, moved_share=w)
            for g in self.grow_pxs
            for a in self.moved_shapes
            for w in self.moved_shares
        ]

    def to_dict(self) -> dict:
        return json_fields(self)


@dataclass
class CaseDiagnosis:
    """One case: the truth, the answer and the frames it took, the estimate where one was fitted."""

    damage: dict
    truth: str  # the damaged link, or "none"
    answer: str  # a link, "none" or "undecided"
    confidence: float
    frames_needed: int | None  # frames read when the answer was given (None: undecided after all)
    estimate: dict | None = None  # CorrectionFit.reading, its link and cut, where a link was named and the fit converged
    fit_error: str | None = None
    seconds: float = 0.0

    @property
    def correct(self) -> bool:
        return self.answer == self.truth

    def to_dict(self) -> dict:
        return json_fields(self) | {"correct": self.correct}


@dataclass
class DiagnosisResult:
    cases: list[CaseDiagnosis]
    links: list[str]  # the damageable links, chain order
    localise: LocaliseConfig | None = None  # the reading used (the selection's choice)
    selection: list[dict] = field(default_factory=list)  # per candidate: grow_px, moved_shape, moved_share, accuracy, mean frames
    seconds: float = 0.0

    @property
    def accuracy(self) -> float:
        return float(np.mean([c.correct for c in self.cases]))

    @property
    def frames_needed_max(self) -> int | None:
        """The most frames a correct answer needed (None: none was correct)."""
        needed = [c.frames_needed for c in self.cases if c.correct and c.frames_needed is not None]
        return max(needed) if needed else None

    def to_dict(self) -> dict:
        return {
            "cases": [c.to_dict() for c in self.cases],
            "links": self.links,
            "accuracy": self.accuracy,
            "frames_needed_max": self.frames_needed_max,
            "localise": None if self.localise is None else json_fields(self.localise),
            "selection": self.selection,
            "seconds": self.seconds,
        }


def confusion(cases: list[CaseDiagnosis], links: list[str]) -> tuple[list[str], list[str], np.ndarray]:
    """Counts (truth rows: ``none`` then ``links``; answer columns: the same, then ``undecided``)."""
    rows, cols = [NO_DAMAGE, *links], [NO_DAMAGE, *links, UNDECIDED]
    m = np.zeros((len(rows), len(cols)), int)
    for c in cases:
        m[rows.index(c.truth), cols.index(c.answer)] += 1
    return rows, cols, m


def _sequential(scores: np.ndarray, calibration, damageable, cfg: LocaliseConfig):
    """The first confident answer reading the frames in order, and how many it took."""
    found = None
    for k in range(cfg.min_frames, len(scores) + 1):
        found = localise(scores[:k], calibration, damageable, cfg)
        if found.answer != UNDECIDED:
            return found, k
    return found, None


@dataclass
class _Seen:
    """One collection as the localiser sees it: the frames, the self-model's silhouettes and the
    undamaged description's link labels; region scores at any growth, computed once each."""

    ds: object
    predictions: np.ndarray
    labels: np.ndarray
    n_links: int
    _scores: dict = field(default_factory=dict, repr=False)

    def scores(self, grow_px: int) -> np.ndarray:
        if grow_px not in self._scores:
            self._scores[grow_px] = region_scores(self.predictions, self.ds.body_mask, self.labels, self.n_links, grow_px)
        return self._scores[grow_px]


def _seen(sm, nominal, robot, n, root, seed, scene, progress) -> _Seen:
    ds = simulated_dataset(robot, n, root, seed, schedule="offgrid", scene=scene, progress=progress)
    pred = sm.render_images(ds.angles_deg).cpu().numpy()
    return _Seen(ds, pred, link_labels_at(nominal, ds.angles_deg, scene), len(nominal.moving_links))


def choose_localise(
    seen: list[_Seen], truths: list[str], calibration_of, damageable: list[str], cfg: DiagnosisConfig
) -> tuple[LocaliseConfig, list[dict]]:
    """The candidate reading correct on most selection cases (fewest mean frames on a tie), and every
    candidate's record; ``calibration_of(grow_px)`` gives the undamaged calibration at a growth."""
    rows, calibrations = [], {}
    for loc in cfg.candidates():
        if loc.grow_px not in calibrations:
            calibrations[loc.grow_px] = calibration_of(loc.grow_px)
        answers = [_sequential(case.scores(loc.grow_px), calibrations[loc.grow_px], damageable, loc) for case in seen]
        correct = [a.answer == t for (a, _), t in zip(answers, truths, strict=True)]
        frames = [k for (_, k), ok in zip(answers, correct, strict=True) if ok and k is not None]
        rows.append(
            {
                "grow_px": loc.grow_px,
                "moved_shape": loc.moved_shape,
                "moved_share": loc.moved_share,
                "accuracy": float(np.mean(correct)),
                "mean_frames": float(np.mean(frames)) if frames else float("inf"),
            }
        )
    best = max(range(len(rows)), key=lambda i: (rows[i]["accuracy"], -rows[i]["mean_frames"]))
    return cfg.candidates()[best], rows


def diagnose_family(
    sm, robot, work_dir, config: DiagnosisConfig | None = None, scene=None, progress: bool = True
) -> DiagnosisResult:
    """Every case of ``robot``'s damage family diagnosed with the self-model ``sm`` of the
    undamaged ``robot`` (the module docstring); collections under ``work_dir``."""
    cfg, start_all = config or DiagnosisConfig(), time.perf_counter()
    root = Path(work_dir) / "datasets"
    links = list(robot.moving_links)
    damageable = [link for link, _ in damageable_links(robot)]
    joint_of = dict(damageable_links(robot))
    undamaged = _seen(sm, robot, robot, cfg.calibration_frames, root, CALIBRATION_SEED + cfg.seed, scene, progress)
    calibration_of = lambda g: LinkCalibration.fit(links, undamaged.scores(g), g)  # noqa: E731
    loc, selection = cfg.localise, []
    if cfg.select:
        chosen_on = damage_family(robot, cfg.selection)
        sel = [
            _seen(sm, robot, damaged_robot(robot, d), cfg.frames, root, FIRST_SELECTION_SEED + cfg.seed + i, scene, progress)
            for i, d in enumerate(chosen_on)
        ]
        loc, selection = choose_localise(sel, [d.damaged_link for d in chosen_on], calibration_of, damageable, cfg)
        log.info(
            "localiser chosen on %d selection cases: grow %s px, shape %s, share %s",
            len(chosen_on),
            loc.grow_px,
            loc.moved_shape,
            loc.moved_share,
        )
    calibration = calibration_of(loc.grow_px)
    cases = []
    for i, damage in enumerate(damage_family(robot, cfg.family)):
        start = time.perf_counter()
        case_seen = _seen(
            sm, robot, damaged_robot(robot, damage), cfg.frames, root, FIRST_CASE_SEED + cfg.seed + i, scene, progress
        )
        found, needed = _sequential(case_seen.scores(loc.grow_px), calibration, damageable, loc)
        case = CaseDiagnosis(damage.to_dict(), damage.damaged_link, found.answer, found.confidence, needed)
        if found.answer in joint_of:
            k, ds = cfg.fit_frames, case_seen.ds
            try:
                fit = fit_correction(
                    sm, robot, found.answer, joint_of[found.answer], ds.angles_deg[:k], ds.body_mask[:k], cfg.fit
                )
                case.estimate = fit.reading | {"link": fit.link, "cut_fraction": fit.cut_fraction}
            except CorrectionDidNotConverge as err:
                case.fit_error = str(err)
        case.seconds = time.perf_counter() - start
        log.info("%s: %s (%.2f) after %s frames", damage.name, case.answer, case.confidence, needed)
        cases.append(case)
    return DiagnosisResult(cases, damageable, loc, selection, time.perf_counter() - start_all)


def true_reading(damage: Damage | dict) -> dict[str, float]:
    """The family damage as the correction reads it (:meth:`CorrectedSelfModel.reading`)."""
    d = damage if isinstance(damage, Damage) else Damage(**{k: damage[k] for k in ("kind", "link", "joint", "amount")})
    return {
        "bend_in_plane_deg": d.amount if d.kind == "bend_in_plane" else 0.0,
        "bend_out_of_plane_deg": d.amount if d.kind == "bend_out_of_plane" else 0.0,
        "twist_deg": 0.0,
        "shorten_m": d.amount if d.kind == "shorten" else 0.0,
    }
