"""Where the nearest surface was at a flight's closest approach, and whether a sensor saw it.

A campaign flight that dips below ``d_safe`` is explained first by the direction of the
surface it came closest to: inside some sensor's field of view, the filter's rows had a
reading of it; in a blind zone (between the ±15° band and the up/down cones, or above and
below the band without them) no reading ever pointed there at that moment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from safefly.constraints.coverage import face_normals
from safefly.radar.config import sensor_specs
from safefly.sim.log import FlightLog
from safefly.state import rotation_zxy

#: A direction within this of a pyramid face counts as inside it.
_FACE_TOL = 1e-9


@dataclass(frozen=True)
class ClosestApproach:
    """The nearest surface at the sample of least clearance.

    Attributes
    ----------
    elevation_deg : float
        Elevation of the direction from the drone's centre to the nearest surface point,
        body frame [deg] (positive up).
    in_view : bool or None
        That direction lies in some sensor's field of view (pyramid) at the body attitude
        of that sample; None for a scenario without a radar.
    """

    elevation_deg: float
    in_view: bool | None


def closest_approach(log: FlightLog, scenario: Any) -> ClosestApproach:
    """The :class:`ClosestApproach` of a flight.

    Parameters
    ----------
    log : FlightLog
        The flight (positions and Euler angles per sample).
    scenario : Scenario
        Its scenario: the true world and the radar configuration.
    """
    i = int(np.argmin(log.clearance))
    p = np.asarray(log.position[i], dtype=float)
    _, closest = scenario.world.nearest(p[None, :])
    d_world = closest[0] - p
    norm = float(np.linalg.norm(d_world))
    if norm == 0.0:
        return ClosestApproach(float("nan"), None)
    d_body = rotation_zxy(log.euler[i]).T @ (d_world / norm)
    elevation = math.degrees(math.asin(max(-1.0, min(1.0, float(d_body[2])))))
    if scenario.radar is None:
        return ClosestApproach(elevation, None)
    normals = np.array([face_normals(s) for s in sensor_specs(scenario.radar)])
    in_view = bool(((normals @ d_body) <= _FACE_TOL).all(axis=1).any())
    return ClosestApproach(elevation, in_view)
