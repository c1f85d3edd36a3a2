"""Closed-loop simulation: the multi-rate loop, pilots, the flight log and the run metrics.

The loop flies a controller object; :func:`safefly.scenarios.simulate` picks the
controller by name and loads scenario files.
"""

from safefly.sim.log import FlightLog
from safefly.sim.loop import SimOptions, Simulator
from safefly.sim.metrics import metrics
from safefly.sim.pilots import StickSpec, WallFollowSpec, WaypointSpec, make_pilot

__all__ = [
    "FlightLog",
    "SimOptions",
    "Simulator",
    "StickSpec",
    "WallFollowSpec",
    "WaypointSpec",
    "make_pilot",
    "metrics",
]
