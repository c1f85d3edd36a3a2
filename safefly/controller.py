"""The neutral types of a high-level controller: what it observes, what it commands.

Each high-level tick (20 Hz by default) whoever runs the controller (the simulator,
the MAVLink bridge, a companion computer's own loop) builds an :class:`Observation`
and asks it for a :class:`Command`. The safety filter's controllers, the thesis
baselines and missions all implement :class:`HighLevelController`. The types belong
to the onboard library: they name nothing of the simulation.

A :class:`Command` carries the tick's :class:`TickDiagnostics` (status, intervention,
solve time, ...); a controller with more to say returns a subclass with its own
typed fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol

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
class TickDiagnostics:
    """What a controller reports about one tick, beside its command.

    Every controller fills these; one with more to say returns a frozen subclass
    with its own typed fields. The simulator logs ``status``, ``intervention``,
    ``solve_us``, ``override`` and ``ttc`` per tick.

    Attributes
    ----------
    status : str
        The controller's status this tick, e.g. a :class:`~safefly.filter.FilterStatus`
        value or ``"no_scan"``; ``""`` when it has none.
    intervention : float or None
        ``‖v_cmd − v_request‖`` [m/s]; None when not reported (the simulator then
        computes it for a velocity command and a stick pilot).
    solve_us : float or None
        Time spent solving this tick [µs]; None when nothing was solved.
    override : bool
        The controller changed the request (a safety override).
    ttc : float or None
        Time to collision of the request [s] (``inf``: nothing approached); None
        when not estimated.
    sensor_fault : bool
        A sensor was reported faulty this tick.
    """

    status: str = ""
    intervention: float | None = None
    solve_us: float | None = None
    override: bool = False
    ttc: float | None = None
    sensor_fault: bool = False


@dataclass(frozen=True)
class Command:
    """The high-level output: a waypoint or a velocity for the vehicle to follow.

    Attributes
    ----------
    mode : {"position", "velocity"}
        ``"position"``: ``target`` is a waypoint [m] the reference filter flies to;
        ``"velocity"``: ``target`` is a world velocity [m/s] the reference follows.
    target : ndarray, shape (3,)
        Waypoint or velocity, world frame.
    yaw : float or None
        Heading setpoint [rad]; None = face the direction of travel.
    diagnostics : TickDiagnostics
        What the controller reports about the tick (logged per tick).
    """

    mode: Literal["position", "velocity"]
    target: np.ndarray
    yaw: float | None = None
    diagnostics: TickDiagnostics = field(default_factory=TickDiagnostics)


class HighLevelController(Protocol):
    """Anything that turns observations into commands, once per high-level tick."""

    def reset(self) -> None:
        """Forget internal state before a new run."""

    def update(self, obs: Observation) -> Command:
        """Return the command for this tick."""
        ...
