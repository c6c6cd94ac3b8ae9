"""Gradient IK through the end-effector self-model, and the paper's spiral (Methods "Generation of
Spiral Trajectory", "Utilizing FFKSM for Joint Angle Optimization"; Extended Data Fig. 4).

The self-model is the only kinematics used: the end effector is
:class:`~ffksm_lite.selfmodel.query.EndEffectorModel`'s estimate (the mean of the end-effector model's
occupied points), differentiable in the four joint angles. For one target, Adam (lr 0.04, on the
angles in radians) lowers the squared distance until it is below ``loss_threshold_m2`` or 1000
iterations pass; the angles are clipped to the joint limits after every step.

The threshold departs from the paper's. The paper prints "10e-5" for an MSE loss; read as 1e-5
m^2 of squared distance, a solve may stop 3.2 mm short of its target, and along the 1000-point
spiral, whose consecutive targets are about 0.4 mm apart, a warm start already below it is kept
unmoved, so the solution trails the spiral. The book stops at 2.5e-7 m^2 (0.5 mm): of the
thresholds measured on a validation spiral (``benchmarks/ik_threshold.py``: chapter 6's spiral
turned 90 degrees about its axis), the loosest whose true median and p90 came within 10% of the
best; it costs about nine times the solve time of the paper's.
Along a trajectory each target starts from the previous solution (warm start), which also picks,
among the configurations that reach a point, the one nearest the previous configuration; the
first target starts from the given start configuration, and from map starts (below) only if that fails.

Two additions to the paper's rule, both for speed and both switchable off in :class:`IKConfig`:

- *Patience.* A solve also stops when its best loss has not fallen by 1% over the last 100
  iterations. Unconverged solves are the ones that run the full 1000 iterations (about 10 s
  each on 2 CPU cores); at ci scale 11 of 200 spiral points took 90% of the solve time that way.
- *Retries from the self-model's own map.* Where the warm start does not converge (it sits in a
  local minimum of the learnt field: at the far end of the book's spiral the warm start kept the
  elbow bent at 36 deg and stalled 14 mm short, while the true arm reaches it with the elbow at
  -5 deg), up to ``retry_starts`` more starts are tried; of those that converge, the one nearest
  the previous configuration is kept (the paper's rule for several solutions), else the lowest
  loss. The starts come from :func:`map_starts`: the FFKSM puts the end effector at
  J + R(A0, A1) e'(A2, A3), so a coarse table of e' over (A2, A3) (computed once from the model)
  and a grid of (A0, A1) give, for any target, the configurations the model itself places
  nearest to it. Random starts did much worse: for one of two planning goals examined, none of
  12 starts (the given one and 11 uniform random ones) came within 10 mm (the best 24 mm), though
  the model puts the end effector 0.8 mm from that goal at the true configuration; the first map
  start converged (1.7 mm) in 15 iterations.

The spiral, in the paper's robot frame (1000 points, t from 0 to 4 pi; the paper's third
equation says y but means z):

    x = 0.01 t + 0.02,   y = 0.008 t sin t,   z = 0.008 t cos t + 0.08      (metres)

Its x starts 2 cm from the paper's robot's origin, which the book's arms cannot reach (their end
effector stays 0.137 to 0.319 m from J). :data:`SPIRAL_OFFSET_M` moves it into the book's Arm 2
workspace, in front of the arm; ``tests/test_ik.py`` checks that the true kinematics reaches
every point of the placed spiral within the joint limits.

Explained in chapter 6 (``notebooks/06_ik_spiral``).
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from ffksm_lite.config import option
from ffksm_lite.selfmodel.query import EndEffectorModel

__all__ = [
    "spiral_paper_frame",
    "SPIRAL_OFFSET_M",
    "spiral_world",
    "IKConfig",
    "IKResult",
    "solve_ik",
    "map_starts",
    "solve_trajectory",
    "execute_trajectory",
]

log = logging.getLogger(__name__)

# Where the paper's spiral goes in the book's world: 8 cm further out in x and 14 cm up. Its near
# end (0.10 m, 0, 0.22 m) is 0.156 m from J, its far points 0.316 m (the reach is 0.137 to
# 0.319 m); true-kinematics IK reaches it all with A2 and A3 at most 84 deg (6 deg inside the
# limits). Offsets (0.10, 0, 0.12) and (0.05, 0, 0.14) needed A3 or A2 within 2 deg of a limit;
# (0.06, 0, 0.16) left points unreachable.
SPIRAL_OFFSET_M = (0.08, 0.0, 0.14)


def spiral_paper_frame(n_points: int = 1000) -> np.ndarray:
    """The paper's spiral (n, 3) in metres, in the paper's robot frame."""
    t = np.linspace(0.0, 4.0 * np.pi, n_points)
    return np.stack([0.01 * t + 0.02, 0.008 * t * np.sin(t), 0.008 * t * np.cos(t) + 0.08], axis=1)


def spiral_world(n_points: int = 1000, offset_m=SPIRAL_OFFSET_M) -> np.ndarray:
    """The spiral placed in the book's world frame (n, 3) metres."""
    return spiral_paper_frame(n_points) + np.asarray(offset_m, dtype=float)


@dataclass(frozen=True)
class IKConfig:
    """Gradient IK through an end-effector self-model (chapter 6, the paper's Eq. for the IK loss)."""

    lr: float = option(0.04, "learning rate of Adam on the joint angles")
    loss_threshold_m2: float = option(
        2.5e-7, "stop when the squared distance to the target is below this, m^2 (0.5 mm; the paper's reads 1e-5)"
    )
    max_iterations: int = option(1000, "iterations per start at most")
    limits_deg: tuple[float, float] = option((-90.0, 90.0), "joint range")
    first_starts: int = option(4, "at most this many starts for the first target of a trajectory")
    retry_starts: int = option(4, "map starts for a later target whose warm start did not converge (0: none)")
    patience: int | None = option(100, "stop when the best loss fell < 1% in this many iterations (None: the paper's rule)")
    map_step_deg: float = option(10.0, "grid of the start map (map_starts)")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class IKResult:
    angles_deg: np.ndarray  # (4,)
    loss_m2: float
    iterations: int
    converged: bool
    predicted_world: np.ndarray  # (3,) where the self-model puts the end effector at the solution


def solve_ik(ee: EndEffectorModel, target_world, start_deg, config: IKConfig | None = None) -> IKResult:
    """Joint angles whose self-model end effector reaches ``target_world`` (3,), from ``start_deg`` (4,)."""
    cfg = config or IKConfig()
    target = torch.as_tensor(np.asarray(target_world, dtype=np.float64), dtype=torch.float32, device=ee.sm.device)
    start = np.asarray(start_deg, dtype=np.float64)
    if start.shape != (4,) or not np.all(np.isfinite(start)) or not np.all(np.isfinite(target_world)):
        raise ValueError(
            f"IK needs 4 finite start angles and a finite 3D target, got {start.tolist()} and {np.asarray(target_world).tolist()}"
        )
    lo, hi = np.radians(cfg.limits_deg)
    a = torch.tensor(np.radians(np.clip(start, *cfg.limits_deg)), dtype=torch.float32, device=ee.sm.device, requires_grad=True)
    opt = torch.optim.Adam([a], lr=cfg.lr)
    loss_v, it, best = float("inf"), 0, (float("inf"), a.detach().clone())
    best_at_check, last_check = float("inf"), 0
    for it in range(cfg.max_iterations + 1):
        e = ee.world(a)
        loss = ((e - target) ** 2).sum()
        loss_v = float(loss.detach())
        if not np.isfinite(loss_v):  # the model sees no end effector here: step back to the best point
            with torch.no_grad():
                a.copy_(best[1])
            break
        if loss_v < best[0]:
            best = (loss_v, a.detach().clone())
        if loss_v < cfg.loss_threshold_m2 or it == cfg.max_iterations:
            break
        if cfg.patience is not None and it - last_check >= cfg.patience:
            if best[0] > 0.99 * best_at_check:
                break
            best_at_check, last_check = best[0], it
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        with torch.no_grad():
            a.clamp_(lo, hi)
    loss_v, sol = best
    with torch.no_grad():
        pred = ee.world(sol).cpu().numpy().astype(np.float64)
    # clip again in degrees: float32 radians at a limit can come back a hair outside it
    angles = np.clip(np.degrees(sol.cpu().numpy().astype(np.float64)), *cfg.limits_deg)
    return IKResult(angles, loss_v, it, loss_v < cfg.loss_threshold_m2, pred)


def map_starts(
    ee: EndEffectorModel, target_world, n: int, config: IKConfig | None = None, min_separation_deg: float = 30.0
) -> np.ndarray:
    """Up to ``n`` configurations (n, 4) degrees whose end effector the model puts nearest to the target.

    Every (A0, A1) and (A2, A3) of a ``map_step_deg`` grid in the limits is scored by
    ||J + R(A0, A1) e'(A2, A3) - target|| with e' from :meth:`EndEffectorModel.virtual_table`;
    the best are returned in order, each at least ``min_separation_deg`` (largest joint) from
    those before it, so that the starts lie in different basins.
    """
    from ffksm_lite.selfmodel.rays import first_two_joints_rotation

    if n <= 0:  # (without this, n = 0 never stopped the loop below: every separated start came back)
        return np.zeros((0, 4))
    cfg = config or IKConfig()
    a23, e_virtual = ee.virtual_table(cfg.map_step_deg, cfg.limits_deg)
    a = np.arange(cfg.limits_deg[0], cfg.limits_deg[1] + 1e-9, cfg.map_step_deg)
    a01 = np.stack(np.meshgrid(a, a, indexing="ij"), -1).reshape(-1, 2)
    q01 = torch.as_tensor(np.radians(np.concatenate([a01, np.zeros_like(a01)], 1)), dtype=torch.float32, device=ee.sm.device)
    R = first_two_joints_rotation(q01, ee.sm.yaw_axis, ee.sm.pitch_axis).cpu().numpy().astype(np.float64)  # (K, 3, 3)
    world = np.asarray(ee.sm.J.cpu(), dtype=np.float64) + np.einsum("kij,mj->kmi", R, e_virtual)  # (K, M, 3)
    dist = np.linalg.norm(world - np.asarray(target_world, dtype=np.float64), axis=-1).ravel()
    chosen: list[np.ndarray] = []
    for flat in np.argsort(dist):
        k, m = divmod(int(flat), len(a23))
        q = np.concatenate([a01[k], a23[m]])
        if all(np.abs(q - c).max() >= min_separation_deg for c in chosen):
            chosen.append(q)
            if len(chosen) == n:
                break
    return np.array(chosen).reshape(-1, 4)


def solve_trajectory(
    ee: EndEffectorModel, targets_world: np.ndarray, start_deg, config: IKConfig | None = None, progress: bool = True
) -> dict:
    """IK for every target (N, 3) in order, each warm-started from the previous solution.

    Returns a dict of arrays: ``angles_deg`` (N, 4), ``predicted_world`` (N, 3), ``loss_m2``,
    ``iterations``, ``converged`` (N,), ``retried`` (how many targets were retried from map starts) and
    ``seconds`` (the whole solve).
    """
    cfg = config or IKConfig()
    targets = np.asarray(targets_world, dtype=np.float64)
    start = np.asarray(start_deg, dtype=np.float64)
    t0 = time.perf_counter()
    tries = [solve_ik(ee, targets[0], start, cfg)]
    if not tries[0].converged:  # map starts only if the given one fails
        for s in map_starts(ee, targets[0], cfg.first_starts - 1, cfg):
            tries.append(solve_ik(ee, targets[0], s, cfg))
            if tries[-1].converged:
                break
    results = [min(tries, key=lambda r: r.loss_m2)]
    retried = 0
    for target in tqdm(targets[1:], desc="IK", unit="point", disable=not progress):
        previous = results[-1].angles_deg
        res = solve_ik(ee, target, previous, cfg)
        if not res.converged and cfg.retry_starts > 0:
            retried += 1
            tries = [res] + [solve_ik(ee, target, s, cfg) for s in map_starts(ee, target, cfg.retry_starts, cfg)]
            reached = [r for r in tries if r.converged]
            if reached:
                res = min(reached, key=lambda r: float(np.abs(r.angles_deg - previous).max()))
            else:
                res = min(tries, key=lambda r: r.loss_m2)
        results.append(res)
    return {
        "angles_deg": np.stack([r.angles_deg for r in results]),
        "predicted_world": np.stack([r.predicted_world for r in results]),
        "loss_m2": np.array([r.loss_m2 for r in results]),
        "iterations": np.array([r.iterations for r in results]),
        "converged": np.array([r.converged for r in results]),
        "retried": retried,
        "seconds": time.perf_counter() - t0,
    }


def execute_trajectory(
    backend,
    robot,
    angles_deg: np.ndarray,
    tol_deg: float = 0.1,
    timeout_s: float = 1.0,
    poll_s: float = 1.0 / 240.0,
    progress: bool = True,
    reached_deg: float = 0.5,
) -> dict:
    """Drive ``backend`` through the joint trajectory (N, 4); the true end effector at each waypoint.

    Each waypoint is commanded and held until every joint is within ``tol_deg`` or ``timeout_s``
    passes; then the joints are read and the end effector is computed from them by forward
    kinematics. The waypoint counts as reached when every joint is then within ``reached_deg``,
    the paper's capture rule (0.5 degree, as in babbling; a blocked arm stays degrees away):
    pybullet's position motors settle up to about 0.11 degree off under gravity (measured on Arm 2
    along the book's spiral), so ``tol_deg`` alone would count their droop as a waypoint not
    reached, and reading at the first 0.5 degree reading would measure a moving arm. Returns
    ``measured_deg`` (N, 4), ``true_world`` (N, 3), ``reached`` (N,) and ``settle_error_deg`` (N,):
    the largest joint's distance from its command when it was read.
    """
    from ffksm_lite.collection.babble import move_with_feedback

    measured, true = [], []
    for q in tqdm(np.asarray(angles_deg, dtype=np.float64), desc="execute", unit="waypoint", disable=not progress):
        res = move_with_feedback(backend, q, tol_deg, timeout_s, poll_s)
        measured.append(res.angles_deg)
        true.append(robot.ee_position_world(np.radians(res.angles_deg)))
    measured = np.array(measured)
    settle = np.abs(measured - np.asarray(angles_deg, dtype=np.float64)).max(axis=1)
    return {"measured_deg": measured, "true_world": np.array(true), "reached": settle <= reached_deg, "settle_error_deg": settle}
