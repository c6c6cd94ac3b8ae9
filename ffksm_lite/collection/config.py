"""How to babble: :class:`CollectConfig`, every setting of a collection, checked before any work,
and the errors a collection raises.

Explained in chapter 1 (``notebooks/01_data_collection``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ffksm_lite.collection.babble import SCHEDULES, make_schedule
from ffksm_lite.collection.segment import SegmentConfig
from ffksm_lite.config import option

__all__ = ["CollectConfig", "CollectionError", "CollectionMismatchError", "SPLIT_FIELDS"]


class CollectionMismatchError(ValueError):
    """The output folder already holds a collection made with another configuration or robot."""


class CollectionError(RuntimeError):
    """A collection could not finish (its workers failed, nothing was captured); what was collected is kept."""


@dataclass(frozen=True)
class CollectConfig:
    """How to babble. Angles in degrees, times in the backend's seconds.

    Defaults are the paper's: 9 degree grid, capture within 0.5 degree, 1 s to reach a command,
    12,000 samples, of which 1/6 (2,000) are test and 20% of the other 10,000 validation.
    ``schedule="offgrid"`` draws the commands uniformly, at least 2 degrees (on some joint) from
    every point of the ``step_deg`` grid, instead (fresh test sets,
    :class:`~ffksm_lite.collection.babble.UniformSchedule`).
    """

    n_samples: int = option(12000, "frames to capture (the paper's 10,000 train/val + 2,000 test)")
    step_deg: float = option(9.0, "babbling grid step")
    tol_deg: float = option(0.5, "capture when every joint is this close to its command")
    timeout_s: float = option(1.0, "a command not reached in this time is a collision (dropped)")
    poll_s: float = option(1.0 / 120.0, "how often the joints are read while moving")
    seed: int = option(0, "seed of the schedule and the splits")
    test_fraction: float = option(1.0 / 6.0, "share of samples held out for test")
    val_fraction: float = option(0.2, "share of the rest for validation")
    block_size: int = option(100, "commands per block; workers take every W-th block")
    fsync_every: int = option(64, "records between fsyncs of the record log")
    workers: int = option(
        1,
        "simulator processes babbling in parallel, each its own share of the blocks; part of the "
        "dataset's identity, so keep it to resume",
    )
    schedule: str = option(
        "grid",
        "grid: the paper's 9 degree babbling; offgrid: commands drawn uniformly at least 2 deg "
        "(on some joint) from every grid point, a test set no grid-babbled training set shares a pose with",
        choices=SCHEDULES,
    )
    segmentation: SegmentConfig = option(default_factory=SegmentConfig, help="how the finished dataset is segmented")

    def __post_init__(self):
        if self.n_samples < 1:
            raise ValueError(f"n_samples must be >= 1, got {self.n_samples}")
        if not 0 < self.tol_deg < self.step_deg:
            raise ValueError(f"tol_deg must be in (0, step_deg), got {self.tol_deg}")
        if self.timeout_s <= 0 or self.poll_s <= 0:
            raise ValueError("timeout_s and poll_s must be positive")
        if self.workers < 1 or self.block_size < 1:
            raise ValueError("workers and block_size must be >= 1")
        if self.schedule not in SCHEDULES:
            raise ValueError(f"schedule must be one of {', '.join(SCHEDULES)}, got {self.schedule!r}")
        if not (0 <= self.test_fraction < 1 and 0 <= self.val_fraction < 1):
            raise ValueError(
                f"test_fraction and val_fraction must be in [0, 1), got {self.test_fraction:g} and {self.val_fraction:g}"
            )
        n_test = int(round(self.n_samples * self.test_fraction))
        if self.n_samples - n_test - int(round((self.n_samples - n_test) * self.val_fraction)) < 1:
            raise ValueError(
                f"test_fraction={self.test_fraction:g} and val_fraction={self.val_fraction:g} leave no training "
                f"sample of {self.n_samples}"
            )
        if not self.step_deg > 0 or self.fsync_every < 1:
            raise ValueError("step_deg must be positive and fsync_every >= 1")

    def make_schedule(self, limits_deg: np.ndarray):
        """The command schedule this config babbles over the joint limits ``limits_deg``."""
        return make_schedule(self.schedule, limits_deg, self.step_deg, self.seed, self.block_size)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["segmentation"] = self.segmentation.to_dict()
        return d

    def identity(self) -> dict:
        """The collection's settings as the manifest records them (all but durability and segmentation).

        A resumed run must agree on all of them except :data:`SPLIT_FIELDS`, which change only
        how the samples are split.
        """
        d = self.to_dict()
        for k in ("fsync_every", "segmentation"):
            d.pop(k)
        return d


SPLIT_FIELDS = ("test_fraction", "val_fraction")
