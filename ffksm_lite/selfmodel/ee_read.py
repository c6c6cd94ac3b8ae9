"""The end-effector read: the occupancy threshold at which an end-effector model's estimate of its
end effector lies nearest forward kinematics, chosen on validation poses.

The estimate (:class:`~ffksm_lite.selfmodel.query.EndEffectorModel`) is the mean of the points
weighed by ``max(0, occupancy - threshold)``. Which threshold is best depends on what is asked of
it. The 3D body's threshold (:func:`~ffksm_lite.selfmodel.evaluate.choose_occupancy_threshold`,
the best voxel IoU) keeps only the confident core of a blurred field. That is right for a shape,
but the core is not centred on the end effector: the model is sure of what the camera sees and
less sure of the far side. For a position, the whole field weighs in better, and the blur on
either side averages out. The ``arm2_ee`` trained on its masks alone had its best voxel IoU at
0.14; on 80 validation poses of its training set, its median error against forward kinematics fell
with the threshold, from 6.4 mm at 0.14 to 4.1 mm at 0.05 and 3.0 mm at 0. So the end-effector read
gets its own threshold, chosen here on validation poses (for the shipped models, poses off the
babbling grid: :func:`~ffksm_lite.selfmodel.ship.ee_validation_set`). Forward kinematics is known
in simulation and measured on a rig. The test poses are scored with the chosen threshold afterwards (the shipped
models' ``ee_read`` entry and ``ee_error_mm``). The 3D body keeps the IoU's threshold.

Explained in chapter 5 (``notebooks/05_morphology_and_evaluation``); chapters 6 to 8 and 10 use it.
"""

from __future__ import annotations

import logging

import numpy as np

from ffksm_lite.selfmodel.evaluate import end_effector_errors_mm

__all__ = ["EE_THRESHOLDS", "choose_ee_threshold", "shipped_ee_threshold"]

log = logging.getLogger(__name__)

#: the thresholds tried, from the plain occupancy-weighted mean (0) up to where the arm2_ee's core
#: thins out (at 0.3 it calls nothing occupied at some poses)
EE_THRESHOLDS = (0.0, 0.01, 0.02, 0.05, 0.1, 0.14, 0.2)


def choose_ee_threshold(sm_ee, ds, indices, thresholds=EE_THRESHOLDS) -> tuple[float, dict]:
    """The threshold whose estimate has the lowest median error (mm) against forward kinematics
    at the poses ``indices`` of ``ds`` (validation poses), and what each scored:
    ``(threshold, {"chosen", "val_median_mm", "val_p90_mm", "val_lost", "val_poses"})``.

    A threshold at which the model calls nothing occupied at some pose loses its end effector
    there: the thresholds that lose the fewest poses compete (all of them, for a model that finds
    its end effector everywhere), their errors taken over the poses they find. A model barely
    trained may lose a pose at every threshold and still get a read. One that finds its end
    effector at none of the poses leaves nothing to choose by: it gets the lowest threshold, the
    read that weighs the whole field, with a warning."""
    indices = np.asarray(indices)
    if len(indices) == 0:
        raise ValueError(f"{ds.path}: no poses to choose the end-effector threshold on")
    median, p90, lost = {}, {}, {}
    for t in thresholds:
        err = end_effector_errors_mm(sm_ee, ds, indices, t)
        key, found = f"{t:g}", err[np.isfinite(err)]
        lost[key] = int(len(err) - len(found))
        median[key] = float(np.median(found)) if len(found) else None
        p90[key] = float(np.percentile(found, 90)) if len(found) else None
    usable = [t for t in thresholds if median[f"{t:g}"] is not None]
    if usable:
        fewest = min(lost[f"{t:g}"] for t in usable)
        chosen = min((t for t in usable if lost[f"{t:g}"] == fewest), key=lambda t: median[f"{t:g}"])
    else:
        chosen = min(thresholds)
        log.warning(
            "%s: the end-effector model calls nothing occupied at any of the %d validation poses at every threshold "
            "tried (%s); reading it at the lowest, %g (train it longer for a read chosen on its poses)",
            ds.path,
            len(indices),
            ", ".join(f"{t:g}" for t in thresholds),
            chosen,
        )
    entry = {
        "chosen": float(chosen),
        "val_median_mm": median,
        "val_p90_mm": p90,
        "val_lost": lost,
        "val_poses": int(len(indices)),
    }
    return float(chosen), entry


def shipped_ee_threshold(metrics: dict, name: str = "arm2_ee") -> float:
    """The end-effector read's threshold of a shipped end-effector model, from its metrics (as
    :func:`~ffksm_lite.selfmodel.shipped.load_shipped` returns them)."""
    try:
        return float(metrics["ee_read"]["chosen"])
    except (KeyError, TypeError):
        raise ValueError(
            f"{name}: its metrics hold no end-effector read (ee_read); score it again with "
            f"`python -m ffksm_lite ship {name} --rescore`"
        ) from None
