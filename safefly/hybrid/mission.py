"""The inspection mission of thesis §1.1.1 and §5.3.3 as waypoints, and its checks.

Take off from the floor, climb to the top level, follow the walls at a fixed distance
around the tank (the square of thesis fig. 5.9), optionally repeat the square at lower
levels, return above the start and land (fig. 5.10). The waypoints go to a
``[pilot] waypoints`` list; ``safefly-mission`` scenario files keep the generated list so
the file alone describes the flight (``tests/test_mission.py`` checks they agree).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from safefly.errors import ConfigError


@dataclass(frozen=True)
class MissionSpec:
    """Geometry of an inspection mission.

    Attributes
    ----------
    tank_size : tuple of 3 floats
        Inner tank extent (x, y, z) [m].
    wall_distance : float
        Distance of the inspection path from the walls and from the roof [m].
    ground : float
        Height of the drone's centre when resting on the floor (start and landing) [m].
    levels : tuple of float
        Heights of further squares below the top one, flown in the given order [m].
    land : bool
        Return to the start and land (thesis fig. 5.10); False ends above the start.
    """

    tank_size: tuple[float, float, float] = (20.0, 20.0, 20.0)
    wall_distance: float = 2.0
    ground: float = 0.3
    levels: tuple[float, ...] = ()
    land: bool = True

    def __post_init__(self) -> None:
        size = tuple(float(s) for s in self.tank_size)
        if len(size) != 3 or not all(math.isfinite(s) and s > 0 for s in size):
            raise ConfigError(f"mission.tank_size must be 3 positive numbers, got {self.tank_size}")
        d = float(self.wall_distance)
        if not (math.isfinite(d) and 0 < d < min(size[0], size[1]) / 2):
            raise ConfigError(
                f"mission.wall_distance must be in (0, {min(size[:2]) / 2}) m, got {d}"
            )
        top = size[2] - d
        if not (math.isfinite(self.ground) and 0 <= self.ground < top):
            raise ConfigError(f"mission.ground must be in [0, {top}) m, got {self.ground}")
        for z in self.levels:
            if not (math.isfinite(z) and self.ground < z < top):
                raise ConfigError(
                    f"mission.levels: every level must be in ({self.ground}, {top}) m, got {z}"
                )
        object.__setattr__(self, "tank_size", size)
        object.__setattr__(self, "levels", tuple(float(z) for z in self.levels))


def inspection_waypoints(spec: MissionSpec) -> np.ndarray:
    """Waypoints of the mission, shape (k, 3) [m].

    Start ``[d, d, ground]``; climb to ``[d, d, Lz − d]``; square through the corners
    ``[d, Ly − d]``, ``[Lx − d, Ly − d]``, ``[Lx − d, d]`` back to ``[d, d]``; the same
    square at each of ``levels``; then (``land``) down to ``[d, d, ground]``.
    """
    lx, ly, lz = spec.tank_size
    d = spec.wall_distance
    corners = [(d, ly - d), (lx - d, ly - d), (lx - d, d), (d, d)]
    pts: list[tuple[float, float, float]] = [(d, d, spec.ground)]
    for z in (lz - d, *spec.levels):
        pts.append((d, d, z))
        pts.extend((x, y, z) for x, y in corners)
    if spec.land:
        pts.append((d, d, spec.ground))
    return np.array(pts, dtype=float)


def completion_time(
    t: np.ndarray, position: np.ndarray, waypoints: np.ndarray, tolerance: float
) -> float | None:
    """Time [s] the flight has passed every waypoint in order (within ``tolerance`` [m]).

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times [s].
    position : ndarray, shape (N, 3)
        Positions [m].
    waypoints : ndarray, shape (k, 3)
        Waypoints [m], in order.
    tolerance : float
        Pass radius [m].

    Returns
    -------
    float or None
        Time of reaching the last waypoint after all others; None if some is never reached.
    """
    p = np.asarray(position, dtype=float)
    i = 0
    for w in np.asarray(waypoints, dtype=float):
        hit = np.flatnonzero(np.linalg.norm(p[i:] - w, axis=1) <= tolerance)
        if hit.size == 0:
            return None
        i += int(hit[0])
    return float(np.asarray(t)[i])


def mission_clearance(world: object, position: np.ndarray, radius: float) -> np.ndarray:
    """Body clearance [m] to everything but the floor (the landing pad), shape (N,).

    Walls, roof and every obstacle (known or not) count; the floor does not, since
    take-off and landing touch it by design.

    Parameters
    ----------
    world : safefly.world.World
        The true world.
    position : ndarray, shape (N, 3)
        Positions [m].
    radius : float
        Body radius [m].
    """
    p = np.asarray(position, dtype=float).reshape(-1, 3)
    size = np.asarray(getattr(world, "tank").size, dtype=float)  # noqa: B009
    walls = np.minimum.reduce(
        [p[:, 0], p[:, 1], size[0] - p[:, 0], size[1] - p[:, 1], size[2] - p[:, 2]]
    )
    if len(getattr(world, "obstacles")):  # noqa: B009
        d = np.asarray(world.obstacle_distances(p), dtype=float)[:, 1:]  # type: ignore[attr-defined]
        walls = np.minimum(walls, d.min(axis=1))
    return walls - float(radius)


def waypoints_match(a: Sequence[Sequence[float]], b: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether two waypoint lists are the same points in the same order."""
    x = np.asarray(a, dtype=float)
    y = np.asarray(b, dtype=float)
    return x.shape == y.shape and bool(np.all(np.abs(x - y) <= tol))
