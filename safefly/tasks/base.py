"""The task value and protocol of level-2 behaviours (NSB tasks as least-squares rows)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from safefly.radar.scan import RadarScan
from safefly.state import VehicleState


@dataclass(frozen=True)
class TaskRow:
    """One scalar velocity task ``J·v = target`` (solved in the least-squares sense).

    Attributes
    ----------
    name : str
        Task name for diagnostics.
    J : ndarray, shape (3,)
        Task Jacobian on the world velocity [-].
    target : float
        Desired task rate [m/s] (for a band: the value aimed at when the band cannot be
        reached, normally its nearer edge).
    level : int
        Priority among task rows: 0 is solved first (just below safety), higher numbers
        later; the pilot objective always comes last. Default 0.
    lower, upper : float
        Band ``lower ≤ J·v ≤ upper`` [m/s]. With both infinite (the default) the row is
        the equality ``J·v = target``.
    over_soft : bool
        The row outranks the soft reachable-velocity rows: when the slack level 1 froze
        keeps it from being met, its level is re-solved with that slack free (see
        :class:`safefly.hqp.Cascade`). For behaviours such as an altitude hold that must
        not give way to a comfort limit; never above the hard (safety) rows.
    """

    name: str
    J: np.ndarray
    target: float
    level: int = 0
    lower: float = -np.inf
    upper: float = np.inf
    over_soft: bool = False

    @property
    def is_band(self) -> bool:
        """True for an inequality (band) row."""
        return math.isfinite(self.lower) or math.isfinite(self.upper)


class Task(Protocol):
    """A behaviour that may produce one row per tick (None = inactive this tick).

    A task may instead define ``rows(scan, state) -> Sequence[TaskRow]`` (several rows,
    possibly at several priority levels); the filter calls ``rows`` when it exists.
    """

    name: str

    def row(self, scan: RadarScan | None, state: VehicleState | None) -> TaskRow | None:
        """The task row for this tick, or None when the task has nothing to do."""
        ...
