"""The contract between the simulator and high-level controllers.

Each high-level tick (20 Hz by default) the simulator builds an
:class:`Observation` and asks the controller for a :class:`Command`. The
filter, the thesis baselines and missions all implement
:class:`HighLevelController`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from safefly.radar.scan import RadarScan
from safefly.state import VehicleState


@dataclass(frozen=True)
class PilotInput:
    """What the pilot or mission asks for at one tick.

    Attributes
    ----------
    velocity : ndarray, shape (3,), or None
        Stick velocity command, world frame [m/s] (stick pilots and wall-follow).
    goal : ndarray, shape (3,), or None
        Current waypoint, world frame [m] (waypoint missions).
    yaw_rate : float
        Stick yaw rate [rad/s].
    wall_side : {"left", "right"} or None
        Wall-follow request: keep ``wall_distance`` to the wall on this side of the
        heading (body frame: right = -y).
    wall_distance : float or None
        Clearance to keep to that wall [m].
    """

    velocity: np.ndarray | None = None
    goal: np.ndarray | None = None
    yaw_rate: float = 0.0
    wall_side: str | None = None
    wall_distance: float | None = None


@dataclass(frozen=True)
class Observation:
    """Everything a high-level controller may look at in one tick.

    Attributes
    ----------
    t : float
        Time [s].
    state : VehicleState
        Estimated state (the simulator passes the true state).
    scan : RadarScan or None
        Latest radar scan (None when the radar is off).
    pilot : PilotInput
        The pilot's or mission's request.
    dt : float
        High-level period [s].
    """

    t: float
    state: VehicleState
    scan: RadarScan | None
    pilot: PilotInput
    dt: float


@dataclass(frozen=True)
class Command:
    """The high-level output fed to the reference filter.

    Attributes
    ----------
    mode : {"position", "velocity"}
        ``"position"``: ``target`` is a waypoint [m] the reference filter flies to;
        ``"velocity"``: ``target`` is a world velocity [m/s] the reference follows.
    target : ndarray, shape (3,)
        Waypoint or velocity, world frame.
    yaw : float or None
        Heading setpoint [rad]; None = face the direction of travel.
    info : Mapping
        Diagnostics logged per tick (e.g. intervention, filter status, solve time).
    """

    mode: Literal["position", "velocity"]
    target: np.ndarray
    yaw: float | None = None
    info: Mapping[str, Any] = field(default_factory=dict)


class HighLevelController(Protocol):
    """Anything that turns observations into commands, once per high-level tick."""

    def reset(self) -> None:
        """Forget internal state before a new run."""

    def update(self, obs: Observation) -> Command:
        """Return the command for this tick."""
        ...
