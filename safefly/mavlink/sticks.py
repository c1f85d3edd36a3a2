"""The pilot's sticks (MAVLink ``MANUAL_CONTROL``) ↔ a world velocity command.

``MANUAL_CONTROL`` axes, as ground stations send them:

* ``x`` ∈ [−1000, 1000]: forward (+) / back, along the vehicle's heading;
* ``y`` ∈ [−1000, 1000]: right (+) / left;
* ``z`` ∈ [0, 1000]: throttle, ``z_center`` (500) = hold altitude, 1000 = full climb;
* ``r`` ∈ [−1000, 1000]: yaw clockwise seen from above (+).

Each axis is normalised to [−1, 1], a deadband ``deadband`` around the centre maps to 0 and
the rest is rescaled so that full stick still gives full speed:
``s' = sign(s)·(|s| − deadband)/(1 − deadband)``. The command is then
``v_world = Rz(yaw)·(speed·x', −speed·y', climb·z')`` (body forward/left on the level
heading, z up) and the yaw rate ``−yaw_rate·r'`` [rad/s] (counter-clockwise positive).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.errors import ConfigError

STICK_FULL = 1000.0
"""Full deflection of a ``MANUAL_CONTROL`` axis."""


@dataclass(frozen=True)
class StickConfig:
    """Scaling of the pilot's sticks.

    Attributes
    ----------
    speed : float
        Horizontal speed at full stick [m/s] (default 3.0, the filter's ``v_max``).
    climb : float
        Vertical speed at full throttle up or down [m/s] (default 1.0).
    yaw_rate : float
        Yaw rate at full yaw stick [rad/s] (default 45°/s).
    deadband : float
        Fraction of each axis around its centre that reads as 0, in [0, 0.5) (default 0.05).
    z_center : float
        Throttle reading that means "hold altitude" (default 500, on the 0 … 1000 scale).
    """

    speed: float = 3.0
    climb: float = 1.0
    yaw_rate: float = math.radians(45.0)
    deadband: float = 0.05
    z_center: float = 500.0

    def __post_init__(self) -> None:
        for name in ("speed", "climb", "yaw_rate"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"StickConfig.{name} must be a finite number >= 0, got {value!r}")
        if not (0.0 <= self.deadband < 0.5):
            raise ConfigError(f"StickConfig.deadband must be in [0, 0.5), got {self.deadband!r}")
        if not (0.0 < self.z_center < STICK_FULL):
            raise ConfigError(f"StickConfig.z_center must be in (0, 1000), got {self.z_center!r}")


def _shape(s: float, deadband: float) -> float:
    s = max(-1.0, min(1.0, s))
    a = abs(s)
    if a <= deadband:
        return 0.0
    return math.copysign((a - deadband) / (1.0 - deadband), s)


def _unshape(s: float, deadband: float) -> float:
    s = max(-1.0, min(1.0, s))
    if s == 0.0:
        return 0.0
    return math.copysign(deadband + abs(s) * (1.0 - deadband), s)


def sticks_to_velocity(
    x: float, y: float, z: float, r: float, yaw: float, cfg: StickConfig
) -> tuple[np.ndarray, float]:
    """World velocity (3,) [m/s] and yaw rate [rad/s] for one ``MANUAL_CONTROL`` reading.

    Parameters
    ----------
    x, y, z, r : float
        The message's axes (see the module doc); ``z`` = 0x7FFF (invalid) reads as centred.
    yaw : float
        Current world heading [rad].
    cfg : StickConfig
        Scaling.
    """
    db = cfg.deadband
    fx = _shape(x / STICK_FULL, db)
    fy = _shape(y / STICK_FULL, db)
    if z == 0x7FFF:
        fz = 0.0
    else:
        span = (STICK_FULL - cfg.z_center) if z >= cfg.z_center else cfg.z_center
        fz = _shape((z - cfg.z_center) / span, db)
    fr = _shape(r / STICK_FULL, db)
    c, s = math.cos(yaw), math.sin(yaw)
    fwd, left = cfg.speed * fx, -cfg.speed * fy
    v = np.array([c * fwd - s * left, s * fwd + c * left, cfg.climb * fz])
    return v, -cfg.yaw_rate * fr


def velocity_to_sticks(
    velocity: np.ndarray, yaw_rate: float, yaw: float, cfg: StickConfig
) -> tuple[int, int, int, int]:
    """The ``MANUAL_CONTROL`` axes ``(x, y, z, r)`` a pilot holds to ask for ``velocity``.

    The inverse of :func:`sticks_to_velocity` (up to rounding to integers and saturation
    at full stick); the simulator's scripted pilot uses it.
    """
    v = np.asarray(velocity, dtype=float)
    c, s = math.cos(yaw), math.sin(yaw)
    fwd = c * v[0] + s * v[1]
    left = -s * v[0] + c * v[1]
    db = cfg.deadband
    fx = _unshape(fwd / cfg.speed, db) if cfg.speed > 0 else 0.0
    fy = _unshape(-left / cfg.speed, db) if cfg.speed > 0 else 0.0
    fz = _unshape(float(v[2]) / cfg.climb, db) if cfg.climb > 0 else 0.0
    fr = _unshape(-yaw_rate / cfg.yaw_rate, db) if cfg.yaw_rate > 0 else 0.0
    span = (STICK_FULL - cfg.z_center) if fz >= 0 else cfg.z_center
    return (
        round(fx * STICK_FULL),
        round(fy * STICK_FULL),
        round(cfg.z_center + fz * span),
        round(fr * STICK_FULL),
    )
