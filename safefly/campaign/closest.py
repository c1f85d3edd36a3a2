"""Where the nearest surface was at a flight's closest approach, and whether a sensor saw it.

A campaign flight that dips below ``d_safe`` is explained first by the direction of the
surface it came closest to: inside some sensor's field of view, the filter's rows had a
reading of it; in a blind zone (between the ±15° band and the up/down cones, or above and
below the band without them) no reading ever pointed there at that moment. Then by its
history: the least range at which that surface point was inside a field of view within
the sensor's range at any earlier sample. A point that never was could not be in any
memory: no model of the readings (nearest points, a point cloud) would have held it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from safefly.constraints.coverage import face_normals
from safefly.radar.config import sensor_specs
from safefly.sim.log import FlightLog
from safefly.state import rotation_zxy, rotations_zxy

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
    seen_range : float
        The least distance from the drone's centre at which that surface point lay in a
        sensor's field of view and within its range, over the samples up to the closest
        approach [m]; ``inf`` if it never did (``nan`` without a radar).
    """

    elevation_deg: float
    in_view: bool | None
    seen_range: float = math.nan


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
    q = closest[0]
    d_world = q - p
    norm = float(np.linalg.norm(d_world))
    if norm == 0.0:
        return ClosestApproach(float("nan"), None)
    d_body = rotation_zxy(log.euler[i]).T @ (d_world / norm)
    elevation = math.degrees(math.asin(max(-1.0, min(1.0, float(d_body[2])))))
    if scenario.radar is None:
        return ClosestApproach(elevation, None)
    specs = sensor_specs(scenario.radar)
    normals = np.array([face_normals(s) for s in specs])
    in_view = bool(((normals @ d_body) <= _FACE_TOL).all(axis=1).any())
    return ClosestApproach(elevation, in_view, _seen_range(log, i, q, normals, specs))


def _seen_range(log: FlightLog, i: int, q: np.ndarray, normals: np.ndarray, specs: tuple) -> float:
    """Least range at which ``q`` (3,) lay in a sensor's view, samples ``0 … i`` [m]."""
    d = q - np.asarray(log.position[: i + 1], dtype=float)  # (k, 3) world
    r = np.sqrt(np.einsum("kc,kc->k", d, d))
    body = np.einsum("kcj,kc->kj", rotations_zxy(log.euler[: i + 1]), d)  # Rᵀ d
    inside = (np.einsum("sfj,kj->ksf", normals, body) <= _FACE_TOL * r[:, None, None]).all(axis=2)
    reach = np.array([s.max_range for s in specs])
    seen = (inside & (r[:, None] <= reach[None, :])).any(axis=1)
    return float(r[seen].min()) if seen.any() else math.inf
