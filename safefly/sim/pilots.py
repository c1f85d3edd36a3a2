"""Pilots: what the human (or the mission) asks for, tick by tick.

Three kinds, each described by a frozen *spec* (what the scenario file says) and
turned into a per-run pilot object by :func:`make_pilot`:

* :class:`StickSpec` – piecewise-constant stick velocities ``[{t, v}, ...]``;
* :class:`WaypointSpec` – fly to waypoints in order; the current one is
  :attr:`PilotInput.goal` and the next is taken once the drone is within
  ``tolerance`` of it;
* :class:`WallFollowSpec` – fly at ``speed`` along the initial heading and ask
  to keep ``distance`` to the wall on ``side``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from safefly.controller import PilotInput
from safefly.errors import InputError

WALL_SIDES = ("left", "right")


@dataclass(frozen=True)
class StickSpec:
    """Piecewise-constant stick commands.

    Attributes
    ----------
    times : ndarray, shape (k,)
        Strictly increasing switch times [s]; before ``times[0]`` the stick is at rest.
    velocities : ndarray, shape (k, 3)
        World velocity held from ``times[i]`` until ``times[i+1]`` [m/s].
    """

    times: np.ndarray
    velocities: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float).reshape(-1)
        v = np.asarray(self.velocities, dtype=float)
        if t.size == 0:
            raise InputError("pilot.commands: need at least one command")
        if v.shape != (t.size, 3):
            raise InputError(f"pilot.commands: expected {t.size} velocities of 3 numbers")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise InputError("pilot.commands: times and velocities must be finite")
        if np.any(np.diff(t) <= 0.0):
            raise InputError("pilot.commands: times must be strictly increasing")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "velocities", v)


@dataclass(frozen=True)
class WaypointSpec:
    """Waypoints flown in order.

    Attributes
    ----------
    waypoints : ndarray, shape (k, 3)
        World positions [m].
    tolerance : float
        Distance at which the next waypoint becomes current [m].
    """

    waypoints: np.ndarray
    tolerance: float = 0.1

    def __post_init__(self) -> None:
        w = np.asarray(self.waypoints, dtype=float)
        if w.ndim != 2 or w.shape[1] != 3 or w.shape[0] == 0:
            raise InputError("pilot.waypoints: expected a list of [x, y, z] points")
        if not np.all(np.isfinite(w)):
            raise InputError("pilot.waypoints: waypoints must be finite")
        if not (np.isfinite(self.tolerance) and self.tolerance > 0.0):
            raise InputError("pilot.tolerance: must be a positive number of metres")
        object.__setattr__(self, "waypoints", w)
        object.__setattr__(self, "tolerance", float(self.tolerance))


@dataclass(frozen=True)
class WallFollowSpec:
    """Fly along the initial heading and keep a distance to a wall.

    Attributes
    ----------
    side : {"left", "right"}
        Side of the heading the wall is on (right = body -y).
    distance : float
        Clearance to keep to that wall [m].
    speed : float
        Speed along the initial heading [m/s].
    """

    side: str
    distance: float
    speed: float

    def __post_init__(self) -> None:
        if self.side not in WALL_SIDES:
            raise InputError(
                f"pilot.wall_follow.side: expected 'left' or 'right', got {self.side!r}"
            )
        if not (np.isfinite(self.distance) and self.distance > 0.0):
            raise InputError("pilot.wall_follow.distance: must be a positive number of metres")
        if not np.isfinite(self.speed):
            raise InputError("pilot.wall_follow.speed: must be a finite number of m/s")
        object.__setattr__(self, "distance", float(self.distance))
        object.__setattr__(self, "speed", float(self.speed))

    def side_direction(self, yaw: float) -> np.ndarray:
        """World unit vector (3,) from the drone towards the wall, for heading ``yaw`` [rad]."""
        sign = -1.0 if self.side == "right" else 1.0
        return np.array([-np.sin(yaw) * sign, np.cos(yaw) * sign, 0.0])


PilotSpec = StickSpec | WaypointSpec | WallFollowSpec


class Pilot(Protocol):
    """A per-run pilot: call once per high-level tick."""

    def __call__(self, t: float, position: np.ndarray) -> PilotInput:
        """Pilot request at time ``t`` [s] with the drone at ``position`` (3,) [m]."""
        ...


class StickPilot:
    """Holds the stick command whose switch time was last passed."""

    def __init__(self, spec: StickSpec) -> None:
        self._times = spec.times
        zero = np.zeros((1, 3))
        self._inputs = [PilotInput(velocity=v) for v in np.vstack([zero, spec.velocities])]

    def __call__(self, t: float, position: np.ndarray) -> PilotInput:
        """See :class:`Pilot`."""
        # index 0 = before the first command (rest); i = command i-1 is active.
        return self._inputs[int(np.searchsorted(self._times, t + 1e-9, side="right"))]


class WaypointPilot:
    """Advances through the waypoints; holds the last one once reached."""

    def __init__(self, spec: WaypointSpec) -> None:
        self._spec = spec
        self._inputs = [PilotInput(goal=w.copy()) for w in spec.waypoints]
        self._index = 0

    @property
    def index(self) -> int:
        """Index of the current waypoint."""
        return self._index

    def __call__(self, t: float, position: np.ndarray) -> PilotInput:
        """See :class:`Pilot`."""
        w = self._spec.waypoints
        last = w.shape[0] - 1
        while self._index < last:
            d = w[self._index] - position
            if d @ d > self._spec.tolerance**2:
                break
            self._index += 1
        return self._inputs[self._index]


class WallFollowPilot:
    """Constant velocity along the heading at start, plus the wall-keeping request."""

    def __init__(self, spec: WallFollowSpec, start_yaw: float) -> None:
        v = spec.speed * np.array([np.cos(start_yaw), np.sin(start_yaw), 0.0])
        self._input = PilotInput(velocity=v, wall_side=spec.side, wall_distance=spec.distance)

    def __call__(self, t: float, position: np.ndarray) -> PilotInput:
        """See :class:`Pilot`."""
        return self._input


def make_pilot(spec: PilotSpec, start_yaw: float = 0.0) -> Pilot:
    """Build a fresh pilot for one run.

    Parameters
    ----------
    spec : StickSpec or WaypointSpec or WallFollowSpec
        What the scenario asks for.
    start_yaw : float
        Initial heading [rad] (wall-follow flies along it).

    Returns
    -------
    Pilot
        Callable ``pilot(t, position) -> PilotInput``.
    """
    if isinstance(spec, StickSpec):
        return StickPilot(spec)
    if isinstance(spec, WaypointSpec):
        return WaypointPilot(spec)
    if isinstance(spec, WallFollowSpec):
        return WallFollowPilot(spec, start_yaw)
    raise InputError(f"unknown pilot spec type {type(spec).__name__}")


def last_waypoint(spec: PilotSpec) -> np.ndarray | None:
    """The final waypoint (3,) [m] of a waypoint pilot, else None."""
    if isinstance(spec, WaypointSpec):
        return spec.waypoints[-1].copy()
    return None
