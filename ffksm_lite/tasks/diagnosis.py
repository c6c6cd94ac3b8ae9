"""Diagnosing a damage over the family of damaged arms: which link (:mod:`ffksm_lite.tasks.localisation`),
and how much (:mod:`ffksm_lite.tasks.repair`), case by case, from frames the camera sees after it.

For every case of :func:`ffksm_lite.robot.damage_family.damage_family` (the undamaged control
among them) the damaged arm babbles ``frames`` poses off the grid (a collection of its own, so
none is a pose the self-model trained on), and the localiser reads them one at a time: its answer
is the first one it gives with confidence (a sequential decision), and the frames it needed are
counted. The per-link thresholds come from a collection of undamaged off-grid frames that no
case contains. Where a link is named, the correction is fitted at that link from the first
``fit_frames`` frames and read against the case's true damage.

How the localiser reads the scores (its elevation quantile and the rate at which a moved link is
taken to elevate) is chosen (``select``) on a **selection family** of other damages (``selection``: other
angles and lengths, collections of other seeds): of the ``quantiles`` x ``moved_rates``
candidates, the one correct on most selection cases, the fewest frames on average breaking a tie.
Its confidence standard (``localise.min_confidence``) and its minimum of frames are not chosen:
they are what "confident" means. The family the chapter reports is scored once, with the choice.
The book's first run tried quantiles of 0.95 to 0.99 only: the end effector's undamaged region
scores have a long tail (its few pixels are mostly edge), so a moved end effector stayed under
those quantiles and the wrist's damages read as none; the grid was widened to 0.8 after that run,
the choice still made on the selection family.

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
    calibration_frames: int = option(100, "undamaged off-grid frames the per-link thresholds come from")
    fit_frames: int = option(10, "frames the correction is fitted from")
    localise: LocaliseConfig = option(LocaliseConfig(), "how region scores become an answer (quantile and moved_rate: chosen)")
    fit: FitConfig = option(FitConfig(), "how the correction is fitted")
    select: bool = option(True, "choose the localiser's reading on the selection family (else: read as localise gives)")
    selection: FamilyConfig = option(
        FamilyConfig(bends_deg=(15.0, 25.0), shortenings_m=(0.015,)), "the damages the localiser's reading is chosen on"
    )
    quantiles: tuple[float, ...] = option((0.8, 0.9, 0.95, 0.98), "elevation quantiles the selection tries")
    moved_rates: tuple[float, ...] = option((0.5, 0.7, 0.9), "moved links' elevation rates the selection tries")
    seed: int = option(0, "offset of the collections' seeds")

    def __post_init__(self):
        for q in self.quantiles:
            for r in self.moved_rates:
                dataclasses.replace(self.localise, quantile=q, moved_rate=r)  # each candidate is a valid reading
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
    calibration_thresholds: dict[str, float | None] = field(default_factory=dict)  # None: a link not read
    localise: LocaliseConfig | None = None  # the reading used (the selection's choice)
    selection: list[dict] = field(default_factory=list)  # per candidate: quantile, moved_rate, accuracy, mean frames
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
            "calibration_thresholds": self.calibration_thresholds,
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


def _frames(sm, nominal, robot, n, root, seed, scene, progress):
    ds = simulated_dataset(robot, n, root, seed, schedule="offgrid", scene=scene, progress=progress)
    labels = link_labels_at(nominal, ds.angles_deg, scene)
    pred = sm.render_images(ds.angles_deg).cpu().numpy()
    return ds, region_scores(pred, ds.body_mask, labels, len(nominal.moving_links))


def _case_scores(sm, robot, family: list[Damage], n: int, root, first_seed: int, scene, progress):
    """Per case, its collection and its region scores (frames, links)."""
    return [_frames(sm, robot, damaged_robot(robot, d), n, root, first_seed + i, scene, progress) for i, d in enumerate(family)]


def choose_localise(
    scores: list[np.ndarray], truths: list[str], calibration_of, damageable: list[str], cfg: DiagnosisConfig
) -> tuple[LocaliseConfig, list[dict]]:
    """The candidate reading correct on most selection cases (fewest mean frames on a tie), and every
    candidate's record; ``calibration_of(quantile)`` gives the per-link thresholds at a quantile."""
    rows = []
    for q in cfg.quantiles:
        calibration = calibration_of(q)
        for r in cfg.moved_rates:
            loc = dataclasses.replace(cfg.localise, quantile=q, moved_rate=r)
            answers = [_sequential(s, calibration, damageable, loc) for s in scores]
            correct = [a.answer == t for (a, _), t in zip(answers, truths, strict=True)]
            frames = [k for (_, k), ok in zip(answers, correct, strict=True) if ok and k is not None]
            rows.append(
                {
                    "quantile": q,
                    "moved_rate": r,
                    "accuracy": float(np.mean(correct)),
                    "mean_frames": float(np.mean(frames)) if frames else float("inf"),
                }
            )
    best = max(rows, key=lambda row: (row["accuracy"], -row["mean_frames"]))
    return dataclasses.replace(cfg.localise, quantile=best["quantile"], moved_rate=best["moved_rate"]), rows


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
    _, calib_scores = _frames(sm, robot, robot, cfg.calibration_frames, root, CALIBRATION_SEED + cfg.seed, scene, progress)
    calibration_of = lambda q: LinkCalibration.fit(links, calib_scores, q)  # noqa: E731
    loc, selection = cfg.localise, []
    if cfg.select:
        chosen_on = damage_family(robot, cfg.selection)
        sel = _case_scores(sm, robot, chosen_on, cfg.frames, root, FIRST_SELECTION_SEED + cfg.seed, scene, progress)
        loc, selection = choose_localise(
            [s for _, s in sel], [d.damaged_link for d in chosen_on], calibration_of, damageable, cfg
        )
        log.info(
            "localiser chosen on %d selection cases: quantile %s, moved_rate %s", len(chosen_on), loc.quantile, loc.moved_rate
        )
    calibration = calibration_of(loc.quantile)
    cases = []
    for i, damage in enumerate(damage_family(robot, cfg.family)):
        start = time.perf_counter()
        ds, scores = _frames(
            sm, robot, damaged_robot(robot, damage), cfg.frames, root, FIRST_CASE_SEED + cfg.seed + i, scene, progress
        )
        found, needed = _sequential(scores, calibration, damageable, loc)
        case = CaseDiagnosis(damage.to_dict(), damage.damaged_link, found.answer, found.confidence, needed)
        if found.answer in joint_of:
            k = cfg.fit_frames
            try:
                fit = fit_correction(
                    sm, robot, found.answer, joint_of[found.answer], ds.angles_deg[:k], ds.body_mask[:k], cfg.fit
                )
                case.estimate = fit.reading | {"cut_fraction": fit.cut_fraction}
            except CorrectionDidNotConverge as err:
                case.fit_error = str(err)
        case.seconds = time.perf_counter() - start
        log.info("%s: %s (%.2f) after %s frames", damage.name, case.answer, case.confidence, needed)
        cases.append(case)
    thresholds = {k: (float(v) if np.isfinite(v) else None) for k, v in zip(links, calibration.thresholds, strict=True)}
    return DiagnosisResult(cases, damageable, thresholds, loc, selection, time.perf_counter() - start_all)


def true_reading(damage: Damage | dict) -> dict[str, float]:
    """The family damage as the correction reads it (:meth:`CorrectedSelfModel.reading`)."""
    d = damage if isinstance(damage, Damage) else Damage(**{k: damage[k] for k in ("kind", "link", "joint", "amount")})
    return {
        "bend_in_plane_deg": d.amount if d.kind == "bend_in_plane" else 0.0,
        "bend_out_of_plane_deg": d.amount if d.kind == "bend_out_of_plane" else 0.0,
        "twist_deg": 0.0,
        "shorten_m": d.amount if d.kind == "shorten" else 0.0,
    }
