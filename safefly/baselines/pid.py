"""The thesis' plain PID flight (§5.2) with its wall override (§5.2.1).

The high-level part of the thesis' PID run is a pass-through: the pilot's
waypoint goes to the reference filter and the position PD (``mode="position"``),
or the pilot's stick velocity is followed (``mode="velocity"``). When the
scenario's ``[filter]`` table sets ``d_safe``, the wall override of §5.2.1 is on:

* a waypoint is clamped into the tank shrunk by ``d_safe + radius`` on every
  side, so the drone stops with its body at least ``d_safe`` from the walls;
* a stick velocity component pointing at a wall is limited to the speed ``v``
  that can still stop before that shrunk box after the low-level lag:
  ``v t_lag + v² / (2 a_brake) = gap`` (:class:`~safefly.braking_law.BrakingLaw` with
  the override's own :data:`~safefly.defaults.PID_A_BRAKE` and
  :data:`~safefly.defaults.PID_T_LAG`, gentler than the safety filter's).

Only the tank walls are considered (the thesis' override knows nothing else).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from safefly.braking_law import BrakingLaw
from safefly.controller import Command, Observation, TickDiagnostics
from safefly.defaults import PID_A_BRAKE, PID_T_LAG
from safefly.errors import ConfigError


def _positive(table: Mapping[str, Any], key: str, default: float | None) -> float | None:
    if key not in table:
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
        raise ConfigError(f"pid: filter.{key} must be a number >= 0, got {v!r}")
    return float(v)


class PidController:
    """Pass-through high-level controller with the optional wall override.

    Parameters
    ----------
    tank_size : array_like, shape (3,)
        Tank extent from the origin [m].
    radius : float
        Body-sphere radius [m].
    d_safe : float or None
        Clearance to keep to the walls [m]; None disables the override.
    a_brake : float
        Deceleration assumed by the velocity override [m/s²].
    """

    def __init__(
        self,
        tank_size: np.ndarray,
        radius: float,
        d_safe: float | None = None,
        a_brake: float = PID_A_BRAKE,
    ) -> None:
        size = np.asarray(tank_size, dtype=float).reshape(3)
        if d_safe is not None:
            margin = d_safe + radius
            if np.any(size <= 2.0 * margin):
                raise ConfigError(
                    f"pid: tank {size.tolist()} m too small for d_safe + radius = {margin} m"
                )
            self._lo: np.ndarray | None = np.full(3, margin)
            self._hi: np.ndarray | None = size - margin
        else:
            self._lo = self._hi = None
        if not (math.isfinite(a_brake) and a_brake > 0):
            raise ConfigError(f"pid: a_brake must be positive, got {a_brake!r}")
        self._law = BrakingLaw(0.0, 0.0, float(a_brake), PID_T_LAG)
        self._hold: np.ndarray | None = None

    @classmethod
    def from_scenario(cls, scenario: Any) -> PidController:
        """Registry factory helper (reads ``filter.d_safe`` and ``filter.a_brake``)."""
        table = scenario.filter
        d_safe = _positive(table, "d_safe", None)
        a_brake = _positive(table, "a_brake", PID_A_BRAKE)
        radius = scenario.radius
        return cls(scenario.world.tank.size, radius, d_safe, a_brake or PID_A_BRAKE)

    def _stop_speed(self, gap: np.ndarray) -> np.ndarray:
        """Largest speed (3,) [m/s] that stops within ``gap`` (3,) [m] after
        :data:`~safefly.defaults.PID_T_LAG`."""
        return self._law.speed(gap)

    def reset(self) -> None:
        """Forget the held position."""
        self._hold = None

    def update(self, obs: Observation) -> Command:
        """Pass the pilot's request through, overriding it near the walls."""
        pilot = obs.pilot
        if pilot.goal is not None:
            goal = np.asarray(pilot.goal, dtype=float)
            if self._lo is not None and self._hi is not None:
                clamped = np.clip(goal, self._lo, self._hi)
                changed = bool(np.any(clamped != goal))
                status = "override" if changed else "pass"
                diag = TickDiagnostics(status=status, override=changed)
                return Command("position", clamped, None, diag)
            return Command("position", goal.copy(), None, TickDiagnostics(status="pass"))
        if pilot.velocity is not None:
            v = np.asarray(pilot.velocity, dtype=float)
            cmd = v.copy()
            if self._lo is not None and self._hi is not None:
                p = obs.state.position
                up = self._stop_speed(self._hi - p)
                down = -self._stop_speed(p - self._lo)
                cmd = np.clip(cmd, down, up)
            changed = bool(np.any(cmd != v))
            diag = TickDiagnostics(
                status="override" if changed else "pass",
                intervention=float(np.linalg.norm(cmd - v)),
                override=changed,
            )
            return Command("velocity", cmd, None, diag)
        if self._hold is None:
            self._hold = np.asarray(obs.state.position, dtype=float).copy()
        return Command("position", self._hold.copy(), None, TickDiagnostics(status="hold"))


def make_pid(scenario: Any) -> PidController:
    """Registry factory: :meth:`PidController.from_scenario`."""
    return PidController.from_scenario(scenario)
