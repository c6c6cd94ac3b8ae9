"""Benchmark: the IK's step, the paper's Adam against a damped Gauss-Newton step, measured and not adopted.

    ./dev run python benchmarks/ik_solver.py [--points 1000]

The gradient IK (:func:`ffksm_lite.tasks.ik.solve_ik`) lowers the squared distance between the
self-model's end effector and the target with Adam (lr 0.04, the paper's). Adam's first steps
move every joint by about the learning rate whatever the distance, so a warm start 0.4 mm from
its target overshoots and circles back in over tens of iterations. The variant measured here
(:func:`solve_ik_damped`, swapped in for :func:`~ffksm_lite.tasks.ik.solve_ik` for the length of a
run, the package unchanged) takes damped Gauss-Newton (Levenberg-Marquardt) steps through the
same model,

    theta <- clip(theta - J^T (J J^T + lambda I)^-1 (p(theta) - x*)),

with J the 3 x 4 Jacobian of the believed end effector (autograd, three backward passes), no joint
moved by more than :data:`MAX_STEP_RAD` a step, and lambda divided by 3 after a step that lowers
the loss and multiplied by 4 (the step refused) after one that does not; it stops at the book's
threshold, after 1000 iterations, when the loss fell less than 1% in :data:`PATIENCE` iterations,
or once lambda passes :data:`MAX_DAMPING_M2`.

Both solve, through the shipped ``arm2_ee`` model, each with an estimator of its own
(:func:`ik_threshold.fresh_estimator`), executed in pybullet:

* the **validation** spiral of ``benchmarks/ik_threshold.py`` (the chapter's spiral turned 90
  degrees about its axis), on which the rule fixed before the first run decides: the damped step
  would become the book's if its true median and p90 are each within 10% of Adam's (or lower) and
  it solves in at most half Adam's time;
* then chapter 6's own spiral, as the chapter would, reported after the decision and never used
  for it. The damped step passed the rule on the validation spiral in its first run and was made
  the book's default; chapter 6's book run then missed its floors with it, the model believing its
  end effector on the targets where the true one was millimetres away. With four joints for three
  coordinates the step reaches the same targets in other poses than Adam's, and on chapter 6's
  spiral those are poses where the model is less accurate; one validation spiral did not show it.
  So the book keeps Adam, and this record keeps both spirals' figures.

Writes ``benchmarks/results/ik_solver.json`` with the machine, each solver's errors, iterations
and solve seconds on both spirals, and the rule's verdict.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from ik_threshold import fresh_estimator, measure, validation_spiral
from results_format import fmt, write

import ffksm_lite.tasks.ik as ik
from ffksm_lite.files import utc_timestamp
from ffksm_lite.provenance import provenance
from ffksm_lite.robot.arms import load_robot
from ffksm_lite.selfmodel.ee_read import shipped_ee_threshold
from ffksm_lite.selfmodel.query import EndEffectorConfig
from ffksm_lite.selfmodel.shipped import load_shipped
from ffksm_lite.tasks.spiral import SpiralConfig

#: the damped step: its largest move of a joint (rad), lambda's start, floor and end (m^2), its patience (iterations)
MAX_STEP_RAD = 0.1
START_DAMPING_M2, MIN_DAMPING_M2, MAX_DAMPING_M2 = 1e-3, 1e-7, 1e2
PATIENCE = 10


def ee_and_jacobian(ee, angles_rad: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
    """The believed end effector (3,) at four angles (4,) radians and its Jacobian (3, 4) in
    metres per radian, by autograd; None where the model sees no end effector."""
    a = angles_rad.detach().clone().requires_grad_(True)
    e = ee.world(a)
    if not bool(torch.isfinite(e).all()):
        return None
    rows = [torch.autograd.grad(e[i], a, retain_graph=i < 2, allow_unused=True)[0] for i in range(3)]
    return e.detach(), torch.stack([torch.zeros_like(a) if r is None else r for r in rows])


def solve_ik_damped(ee, target_world, start_deg, config: ik.IKConfig | None = None) -> ik.IKResult:
    """:func:`ffksm_lite.tasks.ik.solve_ik` with the damped step (the module docstring); ``config``
    gives the threshold, the iteration cap and the limits (its lr and patience are Adam's, unused)."""
    cfg = config or ik.IKConfig()
    target = torch.as_tensor(np.asarray(target_world, dtype=np.float64), dtype=torch.float32)
    lo, hi = np.radians(cfg.limits_deg)
    a = torch.tensor(np.radians(np.clip(np.asarray(start_deg, dtype=np.float64), *cfg.limits_deg)), dtype=torch.float32)
    here = ee_and_jacobian(ee, a)
    if here is None:
        return ik.IKResult(np.degrees(a.numpy().astype(np.float64)), float("inf"), 0, False, np.full(3, np.nan))
    (e, jac), damping, it = here, START_DAMPING_M2, 0
    loss = float(((e - target) ** 2).sum())
    history, eye = [loss], torch.eye(3)
    for it in range(1, cfg.max_iterations + 1):
        if loss < cfg.loss_threshold_m2:
            it -= 1
            break
        step = jac.T @ torch.linalg.solve(jac @ jac.T + damping * eye, e - target)
        step = step * min(1.0, MAX_STEP_RAD / max(float(step.abs().max()), 1e-12))
        trial = (a - step).clamp(lo, hi)
        there = ee_and_jacobian(ee, trial)
        trial_loss = float(((there[0] - target) ** 2).sum()) if there is not None else float("inf")
        if trial_loss < loss:
            a, (e, jac), loss = trial, there, trial_loss
            damping = max(damping / 3.0, MIN_DAMPING_M2)
        else:
            damping *= 4.0
            if damping > MAX_DAMPING_M2:
                break
        history.append(loss)
        if len(history) > PATIENCE and loss > 0.99 * history[-1 - PATIENCE]:
            break
    angles = np.clip(np.degrees(a.numpy().astype(np.float64)), *cfg.limits_deg)
    return ik.IKResult(angles, loss, it, loss < cfg.loss_threshold_m2, e.numpy().astype(np.float64))


def _measure(solver: str, sm, ee_cfg, robot, targets, start) -> dict:
    """One solver on one spiral; the damped step swapped in for ``ik.solve_ik``, which
    :func:`~ffksm_lite.tasks.ik.solve_trajectory` looks up in its module, for the run only."""
    original = ik.solve_ik
    if solver == "damped":
        ik.solve_ik = solve_ik_damped
    try:
        return {**measure(fresh_estimator(sm, ee_cfg), robot, targets, start, ik.IKConfig()), "solver": solver}
    finally:
        ik.solve_ik = original


def decide(adam: dict, damped: dict) -> bool:
    """The rule fixed before the first run (the module docstring)."""
    return (
        damped["true_median_mm"] <= 1.1 * adam["true_median_mm"]
        and damped["true_p90_mm"] <= 1.1 * adam["true_p90_mm"]
        and damped["solve_seconds"] <= 0.5 * adam["solve_seconds"]
    )


def present(result: dict) -> dict:
    """Its table on the measurements page (:mod:`results_format`)."""
    rows = []
    for spiral, label in (("validation", "validation (decides)"), ("chapter", "chapter 6's (reported after)")):
        v = result["spirals"][spiral]
        for x in (v["adam"], v["damped"]):
            rows.append(
                [
                    label,
                    x["solver"],
                    fmt(x["true_median_mm"], 3),
                    fmt(x["true_p90_mm"], 3),
                    fmt(x["belief_median_mm"], 2),
                    fmt(x["iterations_mean"], 3),
                    fmt(x["solve_seconds"], 3),
                    fmt(x["solve_seconds"] / v["adam"]["solve_seconds"], 2),
                ]
            )
    table = {
        "title": "The IK's step: the paper's Adam against damped Gauss-Newton (arm2_ee), measured and not adopted",
        "header": [
            "spiral",
            "solver",
            "median (mm)",
            "p90 (mm)",
            "belief median (mm)",
            "iterations per point",
            "solve (s)",
            "time / Adam's",
        ],
        "rows": rows,
        "note": (
            f"{result['points']} points per spiral, solved through the shipped arm2_ee model at the book's threshold "
            f"and executed in pybullet; true error by forward kinematics; all in one run. The rule (the damped step "
            f"within 10% of Adam's median and p90 in at most half the time, on the validation spiral) says "
            f"{'it would ship' if result['rule_passed'] else 'keep Adam'}. The book keeps Adam: with the damped step "
            "chapter 6's book run missed its floors."
        ),
    }
    return {"tables": [table]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=1000, help="spiral points (the book's 1000)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if args.points < 2:
        ap.error("--points must be at least 2")
    sm, meta = load_shipped("arm2_ee")
    ee_cfg = EndEffectorConfig(threshold=shipped_ee_threshold(meta, "arm2_ee"))
    robot = load_robot(meta["recipe"]["robot"])
    start = np.asarray(SpiralConfig().start_deg, float)
    spirals = {"validation": validation_spiral(args.points), "chapter": ik.spiral_world(args.points)}
    measured: dict[str, dict] = {}
    for name, targets in spirals.items():
        measured[name] = {}
        for solver in ("adam", "damped"):
            measured[name][solver] = v = _measure(solver, sm, ee_cfg, robot, targets, start)
            print(
                f"{name} spiral, {solver}: median {v['true_median_mm']:.2f} mm, p90 {v['true_p90_mm']:.2f}, {v['solve_seconds']:.0f} s"
            )
    result = {
        "benchmark": "ik_solver",
        "date_utc": utc_timestamp(),
        **provenance(),
        "model": "arm2_ee",
        "points": args.points,
        "spirals": measured,
        "rule_passed": decide(measured["validation"]["adam"], measured["validation"]["damped"]),
        "adopted": False,
    }
    path = write(args.out, result, present)
    print(f"the rule on the validation spiral: {'passed' if result['rule_passed'] else 'failed'}; written to {path}")


if __name__ == "__main__":
    main()
