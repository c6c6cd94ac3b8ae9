"""One shape for a summary of many measurements: how many, mean, spread, median, tail, worst.

Every figure the book reports over many images, poses or points (an error in mm, a per-image MSE,
a voxel IoU) is a :class:`Summary`: computed from the values with :meth:`Summary.of`, read back
from a metrics file with :meth:`Summary.from_dict` (a record that lacks a field reads it as None),
written with :meth:`Summary.to_dict`.

Used by every chapter that reports a distribution; no chapter explains it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["Summary"]


@dataclass(frozen=True)
class Summary:
    """Count, mean, standard deviation (population), median, 90th percentile and maximum of a
    figure; the statistics are None where there was nothing to summarise (or a record lacks them)."""

    n: int
    mean: float | None = None
    sd: float | None = None
    median: float | None = None
    p90: float | None = None
    max: float | None = None

    @classmethod
    def of(cls, values) -> Summary:
        """The summary of ``values`` (NaN and infinities included as they are: filter them first)."""
        v = np.asarray(values, dtype=float).reshape(-1)
        if len(v) == 0:
            return cls(0)
        return cls(
            int(len(v)),
            float(v.mean()),
            float(v.std()),
            float(np.median(v)),
            float(np.percentile(v, 90)),
            float(v.max()),
        )

    @classmethod
    def from_dict(cls, d: dict, source: str = "") -> Summary:
        """A summary as a metrics file holds it; one without a count is refused, naming ``source``."""
        if not isinstance(d, dict) or "n" not in d:
            raise ValueError(f"{source or 'a summary'}: lacks its count (n) in {d!r}")
        return cls(int(d["n"]), *(d.get(k) for k in ("mean", "sd", "median", "p90", "max")))

    def to_dict(self) -> dict:
        return asdict(self)
