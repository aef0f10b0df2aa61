"""The steady test zone of a run: where it lies, how it was found and why (:mod:`compare.zones` finds it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["SteadyZone", "METHODS"]

#: The order in which :func:`compare.zones.find_test_zone` tries the methods.
METHODS = ("distance", "markers", "speed", "stationarity")


@dataclass(frozen=True)
class SteadyZone:
    """The steady test zone of one run.

    Attributes
    ----------
    t0_s, t1_s : float
        Start and end of the zone, seconds from run start.
    method : str
        One of :data:`METHODS`.
    reason : str
        Why this method was used and not the ones before it.
    source : str
        What it was computed from (channels, number of fixes or markers).
    details : dict
        Method-specific numbers (geometry, distances, plateau level, band ...).
    refusals : dict
        ``{method: why it could not decide}`` for each earlier method.
    """

    t0_s: float
    t1_s: float
    method: str
    reason: str
    source: str
    details: dict = field(default_factory=dict)
    refusals: dict = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return self.t1_s - self.t0_s

    def contains(self, time_s: np.ndarray) -> np.ndarray:
        """Boolean mask of the samples inside the zone (both ends included)."""
        time_s = np.asarray(time_s)
        return (time_s >= self.t0_s) & (time_s <= self.t1_s)

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "reason": self.reason,
            "t0_s": self.t0_s,
            "t1_s": self.t1_s,
            "duration_s": self.duration_s,
            "source": self.source,
            "details": dict(self.details),
            "refusals": dict(self.refusals),
        }

