"""Run metrics (docs/scenarios.md, "Metrics") from a :class:`FlightLog` and its scenario."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from safefly.sim.log import FlightLog
from safefly.sim.pilots import WallFollowSpec, last_waypoint

GOAL_TOLERANCE = 0.1
"""Distance to the last waypoint that counts as arrived [m]."""


def _float(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def time_to_goal(
    log: FlightLog, goal: np.ndarray | None, tol: float = GOAL_TOLERANCE
) -> float | None:
    """First time [s] the centre is within ``tol`` [m] of ``goal`` (3,); None if never."""
    if goal is None or len(log) == 0:
        return None
    d = np.linalg.norm(np.asarray(log.position) - np.asarray(goal, dtype=float), axis=1)
    hit = np.flatnonzero(d <= tol)
    return float(log.t[hit[0]]) if hit.size else None


def path_length(position: np.ndarray) -> float:
    """Length [m] of the polyline through ``position`` (N, 3)."""
    p = np.asarray(position, dtype=float)
    if p.shape[0] < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def followed_wall(tank_size: np.ndarray, side_direction: np.ndarray) -> tuple[np.ndarray, float]:
    """The vertical tank wall whose outward normal is closest to ``side_direction``.

    Returns
    -------
    normal : ndarray, shape (3,)
        Outward unit normal of the wall plane.
    offset : float
        Plane ``normal · p = offset`` [m].
    """
    size = np.asarray(tank_size, dtype=float)
    walls = [
        (np.array([1.0, 0.0, 0.0]), size[0]),
        (np.array([-1.0, 0.0, 0.0]), 0.0),
        (np.array([0.0, 1.0, 0.0]), size[1]),
        (np.array([0.0, -1.0, 0.0]), 0.0),
    ]
    best = max(range(4), key=lambda i: float(walls[i][0] @ side_direction))
    return walls[best]


def wall_distance_errors(log: FlightLog, scenario: Any) -> np.ndarray | None:
    """Signed error [m] of the body's clearance to the followed wall, shape (M,).

    Only samples where no obstacle and no *other* vertical tank wall is within
    the radar range (default 5 m) count; floor and ceiling are ignored (they do
    not compete with a horizontal wall-follow). None for non-wall-follow runs.
    """
    spec = scenario.pilot
    if not isinstance(spec, WallFollowSpec) or len(log) == 0:
        return None
    world = scenario.world
    size = np.asarray(world.tank.size, dtype=float)
    normal, offset = followed_wall(size, spec.side_direction(scenario.start_yaw))
    p = np.asarray(log.position, dtype=float)
    gap = offset - p @ normal - log.radius
    rng = float(getattr(scenario.radar, "max_range", 5.0)) if scenario.radar is not None else 5.0
    free = np.ones(p.shape[0], dtype=bool)
    others = [
        (np.array([1.0, 0.0, 0.0]), size[0]),
        (np.array([-1.0, 0.0, 0.0]), 0.0),
        (np.array([0.0, 1.0, 0.0]), size[1]),
        (np.array([0.0, -1.0, 0.0]), 0.0),
    ]
    for n, off in others:
        if np.allclose(n, normal):
            continue
        free &= (off - p @ n - log.radius) > rng
    if len(world.obstacles):
        d_obs = np.asarray(world.obstacle_distances(p), dtype=float)[:, 1:]
        free &= (d_obs.min(axis=1) - log.radius) > rng
    return gap[free] - spec.distance


def metrics(log: FlightLog, scenario: Any) -> dict[str, Any]:
    """The run's metrics (docs/scenarios.md) as a JSON-serialisable dict.

    Keys: ``collided`` (bool), ``min_clearance`` [m], ``d_safe_violation``
    [m, ≥ 0], ``time_to_goal`` [s or None], ``path_length`` [m],
    ``mean_intervention`` [m/s or None], ``filter_us`` ({p50, p99} [µs] or None),
    ``sim_wall_s`` [s], ``realtime_factor`` [-], ``wall_distance_rms`` [m or None];
    plus ``scenario``, ``algorithm``, ``duration`` [s], ``d_safe`` [m].
    """
    clearance = np.asarray(log.clearance, dtype=float)
    min_clear = float(np.min(clearance)) if clearance.size else math.inf
    d_safe = float(scenario.d_safe)
    rows = log.tick_rows()
    inter = np.asarray(log.intervention, dtype=float)[rows]
    inter = inter[np.isfinite(inter)]
    solve = np.asarray(log.solve_us, dtype=float)[rows]
    solve = solve[np.isfinite(solve)]
    errors = wall_distance_errors(log, scenario)
    wall_rms = None
    if errors is not None and errors.size:
        wall_rms = float(np.sqrt(np.mean(errors**2)))
    wall = float(log.sim_wall_s)
    return {
        "scenario": log.scenario,
        "algorithm": log.algorithm,
        "duration": float(log.duration),
        "d_safe": d_safe,
        "collided": bool(min_clear < 0.0),
        "min_clearance": _float(min_clear),
        "d_safe_violation": float(max(0.0, d_safe - min_clear)),
        "time_to_goal": time_to_goal(log, last_waypoint(scenario.pilot)),
        "path_length": path_length(log.position),
        "mean_intervention": float(inter.mean()) if inter.size else None,
        "filter_us": (
            {"p50": float(np.percentile(solve, 50)), "p99": float(np.percentile(solve, 99))}
            if solve.size
            else None
        ),
        "sim_wall_s": wall,
        "realtime_factor": float(log.duration / wall) if wall > 0 else None,
        "wall_distance_rms": wall_rms,
    }
