"""The value :meth:`SafetyFilter.filter` returns."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from safefly.hqp.cascade import LevelInfo


class FilterStatus(Enum):
    """Which layer produced the command."""

    NOMINAL = "nominal"
    """The pilot's command (smoothed) passed: no hard row binds."""
    CONSTRAINED = "constrained"
    """The QP cascade changed the command: some row binds."""
    FALLBACK_NO_SOFT = "fallback_no_soft"
    """The cascade failed; solved again without the soft rows and tasks."""
    FALLBACK_MIN_VIOLATION = "fallback_min_violation"
    """Minimised the largest braking-row violation (rows may be violated by ``max_violation``)."""
    FALLBACK_STOP = "fallback_stop"
    """Every QP failed: zero velocity."""


@dataclass(frozen=True)
class HardRows:
    """The hard rows ``A·v ≤ ub`` of one tick (rows not in use have ``ub = inf``).

    The speed box is the last three rows, ``|v_i| ≤ ub_i`` (two-sided).

    Attributes
    ----------
    names : tuple of str, length m
        Row names as in :attr:`FilterResult.active` (``"braking:s1"``, ``"point"``, a
        user constraint's ``kind``, ``"speed:x"``, ...).
    A : ndarray, shape (m, 3)
        Row directions, world frame [-].
    ub : ndarray, shape (m,)
        Bounds [m/s].
    """

    names: tuple[str, ...]
    A: np.ndarray
    ub: np.ndarray

    def margin(self, v: np.ndarray) -> np.ndarray:
        """``ub − A·v`` per row (two-sided for the box) [m/s], shape (m,); ≥ 0 satisfied."""
        Av = self.A @ np.asarray(v, dtype=float)
        out = self.ub - Av
        out[-3:] = self.ub[-3:] - np.abs(Av[-3:])
        return out


@dataclass(frozen=True)
class FilterResult:
    """Outcome of one filter tick.

    Attributes
    ----------
    velocity : ndarray, shape (3,)
        Safe world velocity [m/s]; finite and within the speed box.
    status : FilterStatus
        Layer that answered.
    pilot : ndarray, shape (3,)
        The pilot's command as given [m/s].
    sensor_fault : bool
        Some sensor is faulty (dead, stale, bad stamp or bad content; treated as blocked).
    fault_sensors : tuple of str
        Names of those sensors.
    fault_reasons : tuple of str
        Why each of them is faulty, in the same order (``"dead"``, ``"stale"``,
        ``"future stamp"``, ``"stamp went back"``, ``"nan stamp"``, ``"bad range"``,
        ``"bad target"``).
    held_sensors : tuple of str
        Sensors whose reading was not believed this tick (a miss or a far outlier while
        the detection memory remembers a detection); their range is the remembered one.
    folded_sensors : tuple of str
        ``targets`` mode: sensors with more targets than row slots; the extra targets
        are covered by the sensor's sector cone.
    home_sensor : str or None
        The sensor whose blind-zone rows keep the command out of uncovered directions
        (None when the array has no blind zones or they are switched off).
    active : tuple of str
        Binding rows as ``"kind:sensor"`` (e.g. ``"braking:s1"``, ``"speed:z"``).
    active_sensors : tuple of str
        Sensors with a binding row.
    slack : ndarray, shape (3,)
        Slack of the soft reachable-velocity rows [m/s].
    intervention : float
        ``‖velocity − pilot‖`` [m/s].
    ttc : float
        Time to collision along the pilot's command [s] (``inf`` if none).
    override : bool
        ``ttc < t_safe`` and the filter changed the pilot's command.
    max_violation : float
        Largest hard-row violation of ``velocity`` [m/s] (≤ 1e-4 unless status says
        ``FALLBACK_MIN_VIOLATION``).
    solve_us : float
        Total backend time of all QPs this tick [µs].
    total_us : float
        Wall time of the whole ``filter()`` call [µs].
    levels : tuple of LevelInfo
        Per-level info of the QPs solved.
    rows : HardRows or None
        The hard rows this tick solved against (None from code paths without a scan).
    """

    velocity: np.ndarray
    status: FilterStatus
    pilot: np.ndarray
    sensor_fault: bool
    fault_sensors: tuple[str, ...]
    active: tuple[str, ...]
    active_sensors: tuple[str, ...]
    slack: np.ndarray
    intervention: float
    ttc: float
    override: bool
    max_violation: float
    solve_us: float
    total_us: float
    levels: tuple[LevelInfo, ...]
    fault_reasons: tuple[str, ...] = ()
    held_sensors: tuple[str, ...] = ()
    folded_sensors: tuple[str, ...] = ()
    home_sensor: str | None = None
    rows: HardRows | None = None
