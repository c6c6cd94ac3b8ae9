"""The loop, online: detection, localisation and repair running on chapter 8's camera stream, one
frame at a time, as a robot would run them.

Each frame of the stream (undamaged Arm 2 off the grid, then the damaged arm; :mod:`ffksm_lite.tasks.damage`)
arrives with its joint angles and its mask. The self-model renders it, and its per-pixel MSE
against the mask raises an alarm as :func:`ffksm_lite.tasks.detection.alarms` says (the damage
experiment's threshold and persistence). An alarm starts the localiser (:mod:`ffksm_lite.tasks.localisation`)
on the frames from the alarm on, read one by one up to ``max_frames``:

* an answer of **none** dismisses the alarm (a false alarm the localiser caught) and detection
  goes on after the frames it read;
* **undecided** after ``max_frames`` leaves the model as it is and detection goes on;
* a **link** starts the repair: the correction (:mod:`ffksm_lite.tasks.repair`) fitted at that
  link (or part-way along the next, where that fits better) from the first ``fit_frames`` frames
  from the alarm on (waiting for them where the localiser needed fewer). The repair is kept only
  if it pays: its loss near the silhouettes at least ``min_repair_gain`` below the old model's on
  those frames; else it is **rejected** (a false alarm the localiser took for a damage) and
  detection goes on. A kept correction is then refined (:mod:`ffksm_lite.tasks.refine`: the
  network fine-tuned through it on the same frames), and the loop ends with that repaired model.

The localiser weighs the links as if their scores were independent, and a pose the model renders
poorly raises them together, so a false alarm can name a link; the repair's gain is the second
opinion. In the book's first run one did (the upper arm, on undamaged frames), and its correction
gained 3%, where the corrections of real damages gained 45 to 60%: ``min_repair_gain`` of 20% was
set after that run, between the two.

The region scores' calibration comes from the damage experiment's threshold set (undamaged
frames that are not in the stream). Every step is timed as it runs, so the seconds from the
damage to the repaired model are what these cores spent on the frames that arrived in between.

Explained in chapter 8 (``notebooks/08_damage_recovery``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ffksm_lite.config import option
from ffksm_lite.files import json_fields
from ffksm_lite.robot.damage_family import damageable_links
from ffksm_lite.tasks.localisation import NO_DAMAGE, UNDECIDED, LinkCalibration, LocaliseConfig, localise, region_scores
from ffksm_lite.tasks.refine import RefineConfig, Refined, RefineDiverged, refine_corrected
from ffksm_lite.tasks.repair import CorrectionDidNotConverge, CorrectionFit, FitConfig, fit_correction

__all__ = ["LoopConfig", "LoopEvent", "LoopResult", "online_repair"]


@dataclass(frozen=True)
class LoopConfig:
    """How an alarm becomes a repair (the module docstring)."""

    max_frames: int = option(20, "frames the localiser may read after an alarm")
    fit_frames: int = option(10, "frames from the alarm on that the correction is fitted from")
    min_repair_gain: float = option(0.2, "share of the old model's loss near the silhouettes a repair must remove to be kept")
    localise: LocaliseConfig = option(LocaliseConfig(), "how region scores become an answer")
    fit: FitConfig = option(FitConfig(), "how the correction is fitted")
    refine: RefineConfig = option(RefineConfig(), "how the network is then fine-tuned through it")

    def __post_init__(self):
        if self.max_frames < self.localise.min_frames or self.fit_frames < 1 or not 0 <= self.min_repair_gain < 1:
            raise ValueError(
                f"max_frames ({self.max_frames}) must reach the localiser's min_frames ({self.localise.min_frames}) "
                f", fit_frames ({self.fit_frames}) be >= 1 and min_repair_gain ({self.min_repair_gain}) lie in [0, 1)"
            )

    def to_dict(self) -> dict:
        return json_fields(self)


@dataclass
class LoopEvent:
    frame: int  # the stream frame at which it happened (the last frame it read)
    kind: str  # alarm, dismissed, undecided, named, repaired, rejected
    detail: str = ""

    def to_dict(self) -> dict:
        return json_fields(self)


@dataclass
class LoopResult:
    """The loop's timeline on one stream, and what it cost."""

    damage_frame: int
    frames: int
    events: list[LoopEvent]
    frame_mse: np.ndarray = field(repr=False)  # (frames,) the divergence of every frame the loop rendered (NaN: not reached)
    named_link: str | None = None
    repaired_frame: int | None = None
    fit: CorrectionFit | None = None
    seconds_by_frame: np.ndarray = field(default=None, repr=False)  # (frames,) computing spent on each frame's arrival
    refined: Refined | None = field(default=None, repr=False)  # the repaired model: the correction, then the refinement

    def repaired_model(self, sm, robot):
        """The model the loop ended with: the refined one, or ``sm`` with the correction alone where the
        refinement diverged; None without a repair."""
        if self.fit is None:
            return None
        return self.refined.model if self.refined is not None else self.fit.corrected(sm, robot)

    def count(self, kind: str, before_damage: bool) -> int:
        return sum(1 for e in self.events if e.kind == kind and (e.frame < self.damage_frame) == before_damage)

    @property
    def frames_to_repair(self) -> int | None:
        """Frames from the first damaged frame to the repaired model (inclusive); None without a
        repair, or with one kept before the damage (a false repair)."""
        if self.repaired_frame is None or self.repaired_frame < self.damage_frame:
            return None
        return self.repaired_frame - self.damage_frame + 1

    @property
    def seconds_to_repair(self) -> float | None:
        """Computing spent from the first damaged frame's arrival to the repaired model (None as
        for :attr:`frames_to_repair`)."""
        if self.frames_to_repair is None:
            return None
        return float(np.nansum(self.seconds_by_frame[self.damage_frame : self.repaired_frame + 1]))

    def to_dict(self) -> dict:
        return {
            "damage_frame": self.damage_frame,
            "frames": self.frames,
            "events": [e.to_dict() for e in self.events],
            "named_link": self.named_link,
            "repaired_frame": self.repaired_frame,
            "frames_to_repair": self.frames_to_repair,
            "seconds_to_repair": self.seconds_to_repair,
            "false_alarms": self.count("alarm", True),
            "false_alarms_dismissed": self.count("dismissed", True),
            "names_before_damage": self.count("named", True),
            "repairs_rejected_before_damage": self.count("rejected", True),
            "repairs_before_damage": self.count("repaired", True),
            "fit": None if self.fit is None else self.fit.to_dict(),
            "refined": None if self.refined is None else self.refined.to_dict(),
        }


class _Stream:
    """The frames as they arrive: each rendered and scored once, whole and per link, and timed."""

    def __init__(self, sm, sim, angles, masks, n_links, grow_px):
        self.sm, self.sim, self.angles, self.masks, self.grow_px = sm, sim, angles, masks, grow_px
        N = len(angles)
        self.mse, self.region, self.spent = np.full(N, np.nan), np.full((N, n_links), np.nan), np.zeros(N)

    def arrive(self, t: int) -> None:
        if not np.isnan(self.mse[t]):
            return
        start = time.perf_counter()
        pred = self.sm.render_images(self.angles[t : t + 1]).cpu().numpy()
        self.sim.set_joints_deg(self.angles[t])
        labels = self.sim.link_labels()[None]  # the undamaged description at the measured angles
        mask = self.masks[t : t + 1]
        self.mse[t] = float(((pred - mask) ** 2).mean())
        self.region[t] = region_scores(pred, mask, labels, self.region.shape[1], self.grow_px)[0]
        self.spent[t] += time.perf_counter() - start


def online_repair(
    sm,
    robot,
    angles_deg: np.ndarray,
    masks: np.ndarray,
    damage_frame: int,
    threshold: float,
    persistence_frames: int,
    calibration: LinkCalibration,
    config: LoopConfig | None = None,
    scene=None,
) -> LoopResult:
    """Run the loop (the module docstring) with the self-model ``sm`` of the undamaged ``robot`` on
    a stream of frames (angles (N, 4) degrees, masks (N, H, W)), the first damaged one at
    ``damage_frame``; alarms over ``threshold`` held ``persistence_frames`` frames."""
    from ffksm_lite.robot.sim import SimBackend

    cfg = config or LoopConfig()
    angles, masks = np.asarray(angles_deg, float), np.asarray(masks, bool)
    N = len(angles)
    if angles.shape != (N, 4) or masks.shape != (N, *sm.image_shape) or not 0 < damage_frame < N:
        raise ValueError(
            f"a stream of {angles.shape} poses and {masks.shape} masks of {sm.image_shape} images cannot hold a damage "
            f"at frame {damage_frame}"
        )
    if persistence_frames < 1:
        raise ValueError(f"persistence_frames must be >= 1, got {persistence_frames}")
    if calibration.grow_px != cfg.localise.grow_px:
        raise ValueError(
            f"the calibration's region scores were taken with grow_px {calibration.grow_px}, the loop reads {cfg.localise.grow_px}"
        )
    with SimBackend(robot, scene) as sim:
        stream = _Stream(sm, sim, angles, masks, len(calibration.links), calibration.grow_px)
        events, named, fit, repaired, refined = _run(stream, robot, threshold, persistence_frames, calibration, cfg)
    return LoopResult(damage_frame, N, events, stream.mse, named, repaired, fit, stream.spent, refined)


def _run(stream: _Stream, robot, threshold, persistence_frames, calibration, cfg: LoopConfig):
    sm, angles, masks, spent, N = stream.sm, stream.angles, stream.masks, stream.spent, len(stream.angles)
    damageable = dict(damageable_links(robot))
    events: list[LoopEvent] = []
    run, t = 0, 0
    while t < N:
        stream.arrive(t)
        run = run + 1 if stream.mse[t] > threshold else 0
        if run < persistence_frames:
            t += 1
            continue
        events.append(LoopEvent(t, "alarm", f"divergence {stream.mse[t]:.5f} over {threshold:.5f}"))
        run, start, found, last = 0, t, None, t
        for last in range(t, min(N, t + cfg.max_frames)):
            stream.arrive(last)
            if last - start + 1 < cfg.localise.min_frames:
                continue
            clock = time.perf_counter()
            found = localise(stream.region[start : last + 1], calibration, list(damageable), cfg.localise)
            spent[last] += time.perf_counter() - clock
            if found.answer != UNDECIDED:
                break
        answer, read = (found.answer if found is not None else UNDECIDED), last - start + 1
        if answer == NO_DAMAGE:
            events.append(LoopEvent(last, "dismissed", f"no damage ({found.confidence:.2f}) after {read} frames"))
        elif answer == UNDECIDED:
            events.append(LoopEvent(last, "undecided", f"no confident answer in {read} frames"))
        else:
            events.append(LoopEvent(last, "named", f"{answer} ({found.confidence:.2f}) after {read} frames"))
            end = start + cfg.fit_frames - 1
            if end >= N:
                events.append(LoopEvent(N - 1, "undecided", f"the stream ended before {cfg.fit_frames} frames to fit from"))
                return events, answer, None, None, None
            for u in range(last + 1, end + 1):
                stream.arrive(u)
            done, clock = max(last, end), time.perf_counter()
            try:
                fit = fit_correction(
                    sm, robot, answer, damageable[answer], angles[start : end + 1], masks[start : end + 1], cfg.fit
                )
                gain = 1 - fit.loss_after / fit.loss_before
            except CorrectionDidNotConverge as err:
                fit, gain, why = None, 0.0, str(err)
            kept = fit is not None and gain >= cfg.min_repair_gain
            if kept:
                refined, note = None, f", refined in {cfg.refine.steps} steps"
                try:
                    refined = refine_corrected(fit, sm, robot, angles[start : end + 1], masks[start : end + 1], cfg.refine)
                except RefineDiverged as err:
                    note = f"; the correction alone ({err})"
            spent[done] += time.perf_counter() - clock
            if kept:
                events.append(
                    LoopEvent(done, "repaired", f"{fit.cut_fraction:g} of the {fit.link}, gain {gain:.0%}{note}: {fit.reading}")
                )
                return events, answer, fit, done, refined
            if fit is not None:
                why = f"the correction removed {gain:.0%} of the loss, under {cfg.min_repair_gain:.0%}"
            events.append(LoopEvent(done, "rejected", why))
            last = done
        t = last + 1
    return events, None, None, None, None
