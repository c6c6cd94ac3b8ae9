"""Motor babbling: the grid schedule and the feedback rule of the paper (Methods, "Data Collection").

* The action space is discretised at 9 degrees per joint (21 values from -90 to +90 each).
* Commands come from a seeded random permutation of the whole grid, cut into blocks of 100, each
  block traversed in boustrophedon (snake) order. Within a block the first joints change slowly
  and the last ones jump: consecutive commands mix small and large moves, as the paper's
  traversal does. Each block is a uniform sample of the action space, so any prefix of the
  schedule is too, up to its last, partial block (larger blocks mean smaller moves but a more
  lopsided prefix: with blocks of 2,000, the first 400 commands all had A0 < -54 degrees). Command ``k`` is a pure
  function of (seed, k), so an interrupted collection resumes exactly.
* Fresh test poses come from :class:`UniformSchedule` instead: commands drawn uniformly at random
  in the continuous joint space and kept away from the 9 degree grid, so that no test pose can
  repeat a training pose (a second grid permutation shares about 7% of its commands with the
  first; the book's evaluation protocol, :mod:`ffksm_lite.selfmodel.evaluate`, measures and refuses such
  overlap).
* Feedback: after a command, the joints are read until every one is within 0.5 degree of its
  target (then a frame is captured) or 1 s has passed on the backend's clock (a collision, with
  the ground or with itself: the command is dropped and logged, and the arm goes back to the
  last configuration it reached, so motion "in that direction" stops).

Backend-agnostic: works with any :class:`~ffksm_lite.robot.backend.RobotBackend`. Notebook
``01_data_collection`` explains it; :mod:`ffksm_lite.collection.collect` runs it into a dataset.

Explained in chapter 1 (``notebooks/01_data_collection``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ffksm_lite.robot.backend import RobotBackend

__all__ = [
    "grid_values_deg",
    "BabbleSchedule",
    "UniformSchedule",
    "SCHEDULES",
    "make_schedule",
    "MoveResult",
    "RobotStuckError",
    "move_with_feedback",
    "retreat",
]

log = logging.getLogger(__name__)


def grid_values_deg(limits_deg: np.ndarray, step_deg: float) -> list[np.ndarray]:
    """Grid values of each joint: lower, lower + step, ... up to upper (inclusive within 1e-9)."""
    if step_deg <= 0:
        raise ValueError(f"step_deg must be positive, got {step_deg}")
    out = []
    for lo, hi in np.asarray(limits_deg, dtype=float):
        n = int(np.floor((hi - lo) / step_deg + 1e-9)) + 1
        out.append(np.round(lo + step_deg * np.arange(n), 9))
    return out


class BabbleSchedule:
    """The deterministic sequence of babbling commands (degrees) over the joint grid."""

    def __init__(self, limits_deg: np.ndarray, step_deg: float = 9.0, seed: int = 0, block_size: int = 100):
        if block_size < 1:
            raise ValueError("block_size must be >= 1")
        self.values = grid_values_deg(limits_deg, step_deg)
        self.shape = tuple(len(v) for v in self.values)
        self.size = int(np.prod(self.shape))
        self.block_size = block_size
        self._perm = np.random.default_rng(seed).permutation(self.size)
        self._blocks: dict[int, np.ndarray] = {}

    def __len__(self) -> int:
        return self.size

    def command(self, k: int) -> np.ndarray:
        """The k-th command (4,) in degrees; the sequence visits every grid point once."""
        if not 0 <= k < self.size:
            raise IndexError(f"command index {k} outside the schedule of {self.size} grid points")
        b, i = divmod(k, self.block_size)
        if b not in self._blocks:
            flat = self._perm[b * self.block_size : (b + 1) * self.block_size]
            self._blocks = {b: flat[np.argsort(self._snake_rank(flat), kind="stable")]}
        idx = np.unravel_index(self._blocks[b][i], self.shape)
        return np.array([self.values[j][idx[j]] for j in range(len(self.shape))])

    def _snake_rank(self, flat: np.ndarray) -> np.ndarray:
        """Rank of grid points in the reflected (boustrophedon) order of the whole grid."""
        digits = np.unravel_index(flat, self.shape)
        rank = np.zeros(len(flat), dtype=np.int64)
        prev = np.zeros(len(flat), dtype=np.int64)
        for j, n in enumerate(self.shape):
            d = np.where(prev % 2 == 0, digits[j], n - 1 - digits[j]) if j else digits[j]
            rank = rank * n + d
            prev = d
        return rank


class UniformSchedule:
    """Commands (degrees) drawn uniformly at random within the joint limits, away from the
    babbling grid: off-grid test poses.

    A draw is kept only if at least one joint lies ``min_grid_distance_deg`` or more from its
    nearest grid value (``grid_step_deg`` apart from the lower limit); about (2 x 2 / 9)^4 = 4% of
    draws are refused at the defaults. A captured test pose is then at least 1.5 degrees (2 minus
    the 0.5 degree capture tolerance) from every grid point on some joint, and a grid-babbled
    training pose at most 0.5 degree from its grid point: no test pose can lie within 0.5 degree
    of a training pose on every joint, by construction. Command ``k`` is a pure function of
    (seed, k) (its own generator seeded by both), so a resumed collection gives the same commands;
    ``size`` bounds the schedule like the grid's size.
    """

    def __init__(
        self,
        limits_deg: np.ndarray,
        seed: int = 0,
        size: int = 1_000_000,
        grid_step_deg: float = 9.0,
        min_grid_distance_deg: float = 2.0,
    ):
        self.limits_deg = np.asarray(limits_deg, dtype=float)
        if self.limits_deg.ndim != 2 or self.limits_deg.shape[1] != 2 or np.any(self.limits_deg[:, 1] <= self.limits_deg[:, 0]):
            raise ValueError(f"limits_deg must be (n_joints, 2) with lower < upper, got {self.limits_deg.tolist()}")
        if grid_step_deg <= 0 or not 0 <= min_grid_distance_deg < grid_step_deg / 2:
            raise ValueError(
                f"need grid_step_deg > 0 and 0 <= min_grid_distance_deg < grid_step_deg / 2, "
                f"got {grid_step_deg} and {min_grid_distance_deg}"
            )
        self.seed = seed
        self.size = size
        self.grid_step_deg = grid_step_deg
        self.min_grid_distance_deg = min_grid_distance_deg

    def __len__(self) -> int:
        return self.size

    def grid_distance_deg(self, angles_deg: np.ndarray) -> np.ndarray:
        """Largest joint distance (...,) from ``angles_deg`` (..., n_joints) to the nearest grid point."""
        lo = self.limits_deg[:, 0]
        rel = (np.asarray(angles_deg, float) - lo) / self.grid_step_deg
        return (np.abs(rel - np.round(rel)) * self.grid_step_deg).max(axis=-1)

    def command(self, k: int) -> np.ndarray:
        if not 0 <= k < self.size:
            raise IndexError(f"command index {k} outside the schedule of {self.size} commands")
        rng = np.random.default_rng([self.seed, k])
        lo, hi = self.limits_deg.T
        while True:
            q = lo + (hi - lo) * rng.random(len(lo))
            if self.grid_distance_deg(q) >= self.min_grid_distance_deg:
                return q


SCHEDULES = ("grid", "offgrid")


def make_schedule(kind: str, limits_deg: np.ndarray, step_deg: float, seed: int, block_size: int):
    """The babbling grid (``"grid"``, the paper's) or uniform commands kept off that grid
    (``"offgrid"``, test poses); ``step_deg`` is the grid's step either way."""
    if kind == "grid":
        return BabbleSchedule(limits_deg, step_deg, seed, block_size)
    if kind == "offgrid":
        return UniformSchedule(limits_deg, seed, grid_step_deg=step_deg)
    raise ValueError(f"unknown schedule {kind!r}; choose one of {', '.join(SCHEDULES)}")


@dataclass(frozen=True)
class MoveResult:
    reached: bool
    angles_deg: np.ndarray  # (4,) last reading
    elapsed_s: float


class RobotStuckError(RuntimeError):
    """The arm could not return to a configuration it had reached before."""


def move_with_feedback(
    backend: RobotBackend,
    target_deg: np.ndarray,
    tol_deg: float = 0.5,
    timeout_s: float = 1.0,
    poll_s: float = 1.0 / 240.0,
    trace: list | None = None,
) -> MoveResult:
    """Command ``target_deg`` and poll the joints until all are within ``tol_deg`` or time runs out.

    ``trace``, if given, receives one ``(elapsed_s, angles_deg)`` pair per reading.
    """
    target = np.asarray(target_deg, dtype=float)
    backend.command_joints_deg(target)
    t0 = backend.now_s()
    while True:
        q = backend.read_joints_deg()
        elapsed = backend.now_s() - t0
        if trace is not None:
            trace.append((elapsed, q))
        if np.all(np.abs(q - target) <= tol_deg):
            return MoveResult(True, q, elapsed)
        if elapsed >= timeout_s:
            return MoveResult(False, q, elapsed)
        backend.wait_s(poll_s)


def retreat(backend: RobotBackend, fallbacks_deg, tol_deg: float, timeout_s: float, poll_s: float) -> np.ndarray:
    """After a collision, go back to a configuration reached before; returns the one reached.

    ``fallbacks_deg`` lists earlier reached commands, most recent first (the caller appends the
    home pose). A configuration in grazing contact can hold the arm a degree away from where it
    was captured; then the next older one is tried. Raises :class:`RobotStuckError` if none is
    reached.
    """
    res = None
    for target in fallbacks_deg:
        res = move_with_feedback(backend, target, tol_deg, timeout_s, poll_s)
        if res.reached:
            return np.asarray(target, dtype=float)
        log.debug("retreat to %s not reached, at %s", np.round(target, 2), np.round(res.angles_deg, 2))
    at = np.round(res.angles_deg, 2).tolist() if res is not None else "unknown"
    raise RobotStuckError(
        f"after a collision the arm reached none of {len(fallbacks_deg)} earlier configurations; it is at {at} deg"
    )
