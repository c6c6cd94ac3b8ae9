"""Diagnosing a damage over the family of damaged arms: which link (:mod:`ffksm_lite.tasks.localisation`),
and how much (:mod:`ffksm_lite.tasks.repair`), case by case, from frames the camera sees after it.

For every case of :func:`ffksm_lite.robot.damage_family.damage_family` (the undamaged control
among them) the damaged arm babbles ``frames`` poses off the grid (a collection of its own, so
none is a pose the self-model trained on), and the localiser reads them one at a time: its answer
is the first one it gives with confidence (a sequential decision), and the frames it needed are
counted. The per-link thresholds come from a collection of undamaged off-grid frames that no
case contains. Where a link is named, the mount correction is fitted at that link from the
first ``fit_frames`` frames and read against the case's true damage.

Explained in chapter 8 (``notebooks/08_damage_recovery``).
"""

from __future__ import annotations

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

__all__ = ["DiagnosisConfig", "CaseDiagnosis", "DiagnosisResult", "diagnose_family", "confusion", "true_reading"]

log = logging.getLogger(__name__)

#: seeds of the calibration collection and of the first case's, offset by DiagnosisConfig.seed
CALIBRATION_SEED, FIRST_CASE_SEED = 41, 100


@dataclass(frozen=True)
class DiagnosisConfig:
    """The family, the frames each case shows, and how they are read."""

    family: FamilyConfig = option(FamilyConfig(), "which damages the family holds")
    frames: int = option(20, "off-grid frames each case shows the localiser, at most")
    calibration_frames: int = option(100, "undamaged off-grid frames the per-link thresholds come from")
    fit_frames: int = option(10, "frames the correction is fitted from")
    localise: LocaliseConfig = option(LocaliseConfig(), "how region scores become an answer")
    fit: FitConfig = option(FitConfig(), "how the correction is fitted")
    seed: int = option(0, "offset of the collections' seeds")

    def __post_init__(self):
        if self.frames < self.localise.min_frames or not 1 <= self.fit_frames <= self.frames or self.calibration_frames < 10:
            raise ValueError(
                f"frames ({self.frames}) must reach the localiser's min_frames ({self.localise.min_frames}), fit_frames "
                f"({self.fit_frames}) lie in [1, frames], and calibration_frames ({self.calibration_frames}) be >= 10"
            )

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
    estimate: dict | None = None  # CorrectionFit.reading, where a link was named and the fit converged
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
    calibration_thresholds: dict[str, float] = field(default_factory=dict)

    @property
    def accuracy(self) -> float:
        return float(np.mean([c.correct for c in self.cases]))

    def to_dict(self) -> dict:
        return {"cases": [c.to_dict() for c in self.cases], "links": self.links, "accuracy": self.accuracy} | {
            "calibration_thresholds": self.calibration_thresholds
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


def _frames(sm, nominal, robot, n, root, seed, scene, progress):
    ds = simulated_dataset(robot, n, root, seed, schedule="offgrid", scene=scene, progress=progress)
    labels = link_labels_at(nominal, ds.angles_deg, scene)
    pred = sm.render_images(ds.angles_deg).cpu().numpy()
    return ds, region_scores(pred, ds.body_mask, labels, len(nominal.moving_links))


def diagnose_family(
    sm, robot, work_dir, config: DiagnosisConfig | None = None, scene=None, progress: bool = True
) -> DiagnosisResult:
    """Every case of ``robot``'s damage family diagnosed with the self-model ``sm`` of the
    undamaged ``robot`` (the module docstring); collections under ``work_dir``."""
    cfg = config or DiagnosisConfig()
    root = Path(work_dir) / "datasets"
    links = list(robot.moving_links)
    damageable = [link for link, _ in damageable_links(robot)]
    joint_of = dict(damageable_links(robot))
    _, calib_scores = _frames(sm, robot, robot, cfg.calibration_frames, root, CALIBRATION_SEED + cfg.seed, scene, progress)
    calibration = LinkCalibration.fit(links, calib_scores, cfg.localise.quantile)
    cases = []
    for i, damage in enumerate(damage_family(robot, cfg.family)):
        start = time.perf_counter()
        ds, scores = _frames(
            sm, robot, damaged_robot(robot, damage), cfg.frames, root, FIRST_CASE_SEED + cfg.seed + i, scene, progress
        )
        found, needed = _sequential(scores, calibration, damageable, cfg.localise)
        case = CaseDiagnosis(damage.to_dict(), damage.damaged_link, found.answer, found.confidence, needed)
        if found.answer in joint_of:
            k = cfg.fit_frames
            try:
                fit = fit_correction(
                    sm, robot, found.answer, joint_of[found.answer], ds.angles_deg[:k], ds.body_mask[:k], cfg.fit
                )
                case.estimate = fit.reading
            except CorrectionDidNotConverge as err:
                case.fit_error = str(err)
        case.seconds = time.perf_counter() - start
        log.info("%s: %s (%.2f) after %s frames", damage.name, case.answer, case.confidence, needed)
        cases.append(case)
    return DiagnosisResult(cases, damageable, dict(zip(links, map(float, calibration.thresholds), strict=True)))


def true_reading(damage: Damage | dict) -> dict[str, float]:
    """The family damage as the correction reads it (:meth:`CorrectedSelfModel.reading`)."""
    d = damage if isinstance(damage, Damage) else Damage(**{k: damage[k] for k in ("kind", "link", "joint", "amount")})
    return {
        "bend_in_plane_deg": d.amount if d.kind == "bend_in_plane" else 0.0,
        "bend_out_of_plane_deg": d.amount if d.kind == "bend_out_of_plane" else 0.0,
        "twist_deg": 0.0,
        "shorten_m": d.amount if d.kind == "shorten" else 0.0,
    }
