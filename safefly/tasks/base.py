"""The task value and protocol of level-2 behaviours (NSB tasks as least-squares rows)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from safefly.model.state import VehicleState
from safefly.radar.scan import RadarScan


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
        Desired task rate [m/s].
    """

    name: str
    J: np.ndarray
    target: float


class Task(Protocol):
    """A behaviour that may produce one row per tick (None = inactive this tick)."""

    name: str

    def row(self, scan: RadarScan | None, state: VehicleState | None) -> TaskRow | None:
        """The task row for this tick, or None when the task has nothing to do."""
        ...
