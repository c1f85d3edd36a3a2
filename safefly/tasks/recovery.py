"""Recovery: a gentle retreat to the margin when the drone is already inside it.

The braking rows only forbid approaching (``u·v ≤ 0`` once a reading is at the margin
``d_safe + radius``); whatever pushed the drone inside (range noise, a gust, a vehicle
slower than the braking model) would keep it there. When some sensor reads nearer than
the margin by more than ``deadband``, :func:`recovery_row` asks for a speed
at least ``min(gain·depth, max_speed)`` away from it, along the depth-weighted mean of the
offending sensors' directions (their boresights in range mode, the nearest target's
bearing in targets mode). It is a level-0 task: below the hard rows, so the retreat
never approaches anything faster than the braking rows allow, and above the pilot, so a
stick pushing at the wall does not hold the drone inside. Readings that cancel (a
passage narrower than two margins) give no direction and no row.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.errors import ConfigError
from safefly.tasks.base import TaskRow
from safefly.validation import check_numbers


@dataclass(frozen=True)
class RecoveryConfig:
    """Parameters of the retreat.

    Attributes
    ----------
    gain : float
        Retreat speed per metre inside the margin [1/s] (> 0): 0.2 m inside comes back
        to within 2 cm in about 2 s with the default 1.5 /s.
    max_speed : float
        Largest retreat speed [m/s] (> 0).
    deadband : float
        Depth inside the margin below which nothing is done [m] (>= 0).
    """

    gain: float = 1.5
    max_speed: float = 0.5
    deadband: float = 0.01

    def __post_init__(self) -> None:
        check_numbers(self, "recovery", ("gain", "max_speed"), ("deadband",))


def recovery_row(
    ranges: np.ndarray, directions: np.ndarray, margin: float, config: RecoveryConfig
) -> TaskRow | None:
    """The retreat row for this tick, or None when no reading is inside the margin.

    Parameters
    ----------
    ranges : ndarray, shape (n,)
        Per-sensor range to the nearest surface [m] (``inf`` nothing seen).
    directions : ndarray, shape (n, 3)
        Unit world direction of each reading (towards the surface).
    margin : float
        Centre-to-surface distance the braking rows stop at, ``d_safe + radius`` [m].
    config : RecoveryConfig

    Returns
    -------
    TaskRow or None
        The band ``J·v ≥ target``: ``J`` the unit retreat direction, ``target`` the
        speed [m/s] (faster away is fine).
    """
    if margin <= 0.0 or not math.isfinite(margin):
        raise ConfigError(f"recovery margin must be finite and > 0, got {margin!r}")
    depth = margin - np.asarray(ranges, dtype=float)
    inside = depth > config.deadband  # inf ranges give -inf, NaN gives False
    if not inside.any():
        return None
    away = -(depth[inside, None] * np.asarray(directions, dtype=float)[inside]).sum(axis=0)
    norm = math.sqrt(float(away @ away))
    if norm < 1e-6 * float(depth[inside].sum()):
        return None
    speed = min(config.gain * float(depth[inside].max()), config.max_speed)
    return TaskRow("recovery", away / norm, speed, lower=speed, over_soft=True)
