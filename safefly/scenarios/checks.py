"""Geometric checks of a parsed scenario: a file that describes an impossible flight is rejected.

The loader calls :func:`check_geometry` after it has built the world, so a start outside
the tank, inside an obstacle or closer than ``d_safe`` to one, a waypoint outside the tank
or an obstacle outside it raises :class:`~safefly.errors.ScenarioError` naming the file and
the key instead of flying and reporting a meaningless clearance.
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


def obstacle_points(obstacle: Any) -> list[tuple[str, np.ndarray]]:
    """The defining points of an obstacle, each with the scenario key it comes from.

    Parameters
    ----------
    obstacle : Cylinder or Segment or Box
        World primitive.

    Returns
    -------
    list of (str, ndarray (3,))
        ``("center", bottom centre)``, ``("center", top centre)`` for a cylinder (the key
        ``z`` is named when only the height is outside), ``("a", a)``, ``("b", b)`` for a
        segment, ``("min", min)``, ``("max", max)`` for a box [m].
    """
    from safefly.world import Cylinder, Segment

    if isinstance(obstacle, Cylinder):
        cx, cy = obstacle.center
        return [("z", np.array([cx, cy, obstacle.z[0]])), ("z", np.array([cx, cy, obstacle.z[1]]))]
    if isinstance(obstacle, Segment):
        return [("a", np.asarray(obstacle.a)), ("b", np.asarray(obstacle.b))]
    return [("min", np.asarray(obstacle.min)), ("max", np.asarray(obstacle.max))]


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
    from safefly.world import Cylinder

    size = np.asarray(world.tank.size, dtype=float)
    for i, obstacle in enumerate(world.obstacles):
        if isinstance(obstacle, Cylinder):
            cx, cy = obstacle.center
            if _outside(np.array([cx, cy, 0.0]), size):
                raise ScenarioError(
                    f"{source}: obstacles[{i}].center: {_fmt(obstacle.center)} is outside "
                    f"{_tank_text(size)}"
                )
        for key, point in obstacle_points(obstacle):
            if _outside(point, size):
                value = obstacle.z if key == "z" else point
                raise ScenarioError(
                    f"{source}: obstacles[{i}].{key}: {_fmt(value)} reaches outside "
                    f"{_tank_text(size)}"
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
