"""Geometric checks of a parsed scenario: a file that describes an impossible flight is rejected.

The loader calls :func:`check_geometry` after it has built the world, so a start outside
the tank, inside an obstacle or closer than ``d_safe`` to one, a waypoint outside the tank
or an obstacle no part of which is inside the tank raises
:class:`~safefly.errors.ScenarioError` naming the file and the key instead of flying and
reporting a meaningless clearance.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from safefly.errors import ScenarioError

EPS = 1e-9
"""Tolerance of the inside-the-tank tests [m] (points on a wall are inside)."""


def _fmt(p: Any) -> str:
    return "[" + ", ".join(f"{float(v):g}" for v in np.ravel(p)) + "]"


def _outside(point: np.ndarray, size: np.ndarray) -> bool:
    return bool(np.any(point < -EPS) or np.any(point > size + EPS))


def _tank_text(size: np.ndarray) -> str:
    return "the tank [0, " + "] x [0, ".join(f"{v:g}" for v in size) + "]"


def _box_distance(p: np.ndarray, size: np.ndarray) -> float:
    """Distance [m] from point ``p`` (3,) to the closed box ``[0, size]`` (0 inside)."""
    return float(np.linalg.norm(p - np.clip(p, 0.0, size)))


def obstacle_primitive(table: Any) -> Any:
    """The world primitive of an ``[[obstacles]]`` table with its geometry keys.

    Parameters
    ----------
    table : Mapping
        ``type`` (``"cylinder"``, ``"segment"`` or ``"box"``) and that type's keys
        (``center``, ``radius``, ``z`` / ``a``, ``b``, ``radius`` / ``min``, ``max``).
    """
    from safefly.world import Box, Cylinder, Segment

    if table["type"] == "cylinder":
        return Cylinder(table["center"], table["radius"], table["z"])
    if table["type"] == "segment":
        return Segment(table["a"], table["b"], table["radius"])
    return Box(table["min"], table["max"])


def reaches_into(obstacle: Any, size: np.ndarray) -> bool:
    """Does some part of ``obstacle`` lie inside the tank ``[0, size]`` (walls included)?

    Parameters
    ----------
    obstacle : Cylinder or Segment or Box
        World primitive.
    size : ndarray, shape (3,)
        Tank extent [m].
    """
    from safefly.world import Box, Cylinder

    if isinstance(obstacle, Box):
        lo, hi = np.asarray(obstacle.min), np.asarray(obstacle.max)
        return bool(np.all(lo <= size + EPS) and np.all(hi >= -EPS))
    if isinstance(obstacle, Cylinder):
        z0, z1 = obstacle.z
        c = np.array([*obstacle.center, 0.0])
        flat = np.array([size[0], size[1], 0.0])
        near = _box_distance(c, flat) <= obstacle.radius + EPS
        return bool(near and z0 <= size[2] + EPS and z1 >= -EPS)
    a, b = np.asarray(obstacle.a), np.asarray(obstacle.b)
    reach = obstacle.radius + EPS
    if _box_distance(a, size) <= reach or _box_distance(b, size) <= reach:
        return True  # an end reaches in (the common case: no search needed)
    lo, hi = 0.0, 1.0  # distance to the box along the segment is convex: ternary search
    for _ in range(100):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        if _box_distance(a + m1 * (b - a), size) <= _box_distance(a + m2 * (b - a), size):
            hi = m2
        else:
            lo = m1
    t = 0.5 * (lo + hi)
    return bool(_box_distance(a + t * (b - a), size) <= reach)


def check_geometry(
    source: str,
    world: Any,
    start: np.ndarray,
    radius: float,
    d_safe: float,
    waypoints: Sequence[np.ndarray] | None = None,
    waypoints_outside: bool = False,
) -> None:
    """Reject a scenario whose geometry cannot be flown as written.

    Parameters
    ----------
    source : str
        File name used in the messages.
    world : safefly.world.World
        Tank and obstacles.
    start : ndarray, shape (3,)
        Initial position of the drone's centre [m].
    radius : float
        Body radius of the vehicle preset [m].
    d_safe : float
        Clearance the filter keeps [m]; the start must have at least this much body
        clearance to every obstacle (the tank walls, floor and roof only need to be
        clear of the body, so a drone may start on the floor).
    waypoints : sequence of ndarray (3,), optional
        Pilot waypoints [m]; each must lie inside the tank.
    waypoints_outside : bool
        Allow waypoints outside the tank (``pilot.allow_outside = true``: a goal beyond
        a wall on purpose, e.g. to test a wall override).

    Raises
    ------
    ScenarioError
        ``<file>: <key>: <problem>`` for the first problem found.
    """
    size = np.asarray(world.tank.size, dtype=float)
    for i, obstacle in enumerate(world.obstacles):
        if not reaches_into(obstacle, size):
            raise ScenarioError(
                f"{source}: obstacles[{i}]: lies entirely outside {_tank_text(size)}"
            )
    p = np.asarray(start, dtype=float)
    if _outside(p, size):
        raise ScenarioError(f"{source}: drone.start: {_fmt(p)} is outside {_tank_text(size)}")
    dist = np.asarray(world.obstacle_distances(p[None, :]), dtype=float)[0]
    if dist[0] - radius < -EPS:
        raise ScenarioError(
            f"{source}: drone.start: {_fmt(p)} puts the body (radius {radius:g} m) through "
            f"a tank wall (clearance {dist[0] - radius:.3f} m)"
        )
    for i, d in enumerate(dist[1:]):
        label = getattr(world.obstacles[i], "name", "") or type(world.obstacles[i]).__name__
        if d < 0.0:
            raise ScenarioError(
                f"{source}: drone.start: {_fmt(p)} is inside obstacles[{i}] ({label})"
            )
        if d - radius < d_safe - EPS:
            raise ScenarioError(
                f"{source}: drone.start: {_fmt(p)} has body clearance {d - radius:.3f} m to "
                f"obstacles[{i}] ({label}), less than d_safe {d_safe:g} m"
            )
    if waypoints is not None and not waypoints_outside:
        for i, w in enumerate(waypoints):
            if _outside(np.asarray(w, dtype=float), size):
                raise ScenarioError(
                    f"{source}: pilot.waypoints[{i}]: {_fmt(w)} is outside {_tank_text(size)} "
                    "(set pilot.allow_outside = true if that is intended)"
                )
