"""Closed-loop simulation: the multi-rate loop, pilots, the flight log and the run metrics."""

from safefly.sim.log import FlightLog
from safefly.sim.loop import SimOptions, Simulator, simulate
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
    "simulate",
]
