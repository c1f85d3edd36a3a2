"""The hybrid takes the short way around unmapped obstacles (closed loop, true world).

Each flight is checked against the true world (``safefly.sim.metrics``, the log's
positions) and against an independent reference: the shortest path that keeps ``d_safe``
from every obstacle of the *true* world, found here by a fine grid search with string
pulling (not by :mod:`safefly.hybrid.planner`). All obstacles span floor to roof, so the
reference lives in the flight's horizontal plane.
"""

from __future__ import annotations

import dataclasses
import functools
import time

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from safefly.scenarios import load_scenario, simulator
from safefly.sim import metrics

GRID = 0.1  # reference grid spacing [m]
SETTLE_S = 5.0  # the last seconds of the flight in which the drone must be at rest [s]


def _clear(world, a: np.ndarray, b: np.ndarray, keep: float, step: float = 0.02) -> bool:
    """Whether the straight segment a-b keeps ``keep`` [m] from everything (dense samples)."""
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
    q = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    return bool(np.all(np.asarray(world.distance(q)) >= keep - 1e-9))


def shortest_safe_path(world, start: np.ndarray, goal: np.ndarray, keep: float) -> np.ndarray:
    """Shortest path (k, 3) [m] at the start's height whose centre keeps ``keep`` [m] from
    every surface of ``world``: Dijkstra on a 16-connected grid of ``GRID`` spacing, then
    greedy string pulling checked by dense samples (never shorter than the optimum, at
    most ≈ 2 % longer: its vertices are grid nodes just outside the keep-out set)."""
    z = float(start[2])
    size = np.asarray(world.tank.size, dtype=float)
    xs = np.arange(GRID / 2, size[0], GRID)
    ys = np.arange(GRID / 2, size[1], GRID)
    nx, ny = xs.size, ys.size
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    nodes = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], axis=1)
    free = np.asarray(world.distance(nodes)) >= keep
    idx = np.arange(nx * ny).reshape(nx, ny)
    moves = [(i, j) for i in range(-2, 3) for j in range(-2, 3) if np.gcd(abs(i), abs(j)) == 1]
    rows, cols, wts = [], [], []
    for i, j in moves:
        a = idx[max(0, -i) : nx - max(0, i), max(0, -j) : ny - max(0, j)].ravel()
        b = a + i * ny + j
        ok = free[a] & free[b]
        if abs(i) == 2 or abs(j) == 2:  # a knight move must also clear its midpoint
            mid = nodes[a] + 0.5 * GRID * np.array([i, j, 0.0])
            ok &= np.asarray(world.distance(mid)) >= keep
        rows.append(a[ok])
        cols.append(b[ok])
        wts.append(np.full(int(ok.sum()), GRID * np.hypot(i, j)))
    graph = csr_matrix(
        (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))),
        shape=(nx * ny, nx * ny),
    )

    def nearest(p: np.ndarray) -> int:
        return int(np.argmin(np.where(free, np.sum((nodes - p) ** 2, axis=1), np.inf)))

    s, t = nearest(start), nearest(goal)
    dist, pred = dijkstra(graph, indices=s, return_predecessors=True)
    assert np.isfinite(dist[t]), "the reference found no path"
    chain = [t]
    while chain[-1] != s:
        chain.append(int(pred[chain[-1]]))
    path = np.vstack([start, nodes[chain[::-1]], goal])
    out, i = [path[0]], 0
    while i < path.shape[0] - 1:
        j = path.shape[0] - 1
        while j > i + 1 and not _clear(world, path[i], path[j], keep):
            j -= 1
        out.append(path[j])
        i = j
    return np.array(out)


def length(path: np.ndarray) -> float:
    """Polyline length [m] of ``path`` (k, 3)."""
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


@functools.cache
def reference_length(name: str) -> float:
    """Shortest d_safe-keeping path length [m] of built-in scenario ``name``."""
    sc = load_scenario(name)
    keep = sc.d_safe + 0.3  # body radius of the default quad
    start = np.asarray(sc.initial_state[:3], dtype=float)
    return length(shortest_safe_path(sc.world, start, sc.pilot.waypoints[-1], keep))


def test_reference_is_the_straight_line_in_free_space_and_detours_around_a_pipe():
    # the reference itself can fail: straight when nothing is in the way, around a pipe
    # by the tangent construction when one is (exact length known in closed form)
    sc = load_scenario("hybrid-pipes")
    empty = dataclasses.replace(sc.world, obstacles=())
    a, b = np.array([2.0, 10.0, 10.0]), np.array([18.0, 10.0, 10.0])
    assert length(shortest_safe_path(empty, a, b, 1.3)) == pytest.approx(16.0, abs=1e-6)
    one = dataclasses.replace(sc.world, obstacles=(sc.world.obstacles[0],))  # pipe at x 5.5
    r, c = 1.3 + 0.25, np.array([5.5, 10.5, 10.0])
    # tangents from both ends to the keep-out circle plus the arc between them, on the
    # short side: t_a + t_b + r·(θ − α_a − α_b), θ the angle a-c-b, α = arccos(r/d)
    da, db = np.linalg.norm((a - c)[:2]), np.linalg.norm((b - c)[:2])
    theta = np.arccos(np.dot((a - c)[:2], (b - c)[:2]) / (da * db))
    exact = np.sqrt(da**2 - r**2) + np.sqrt(db**2 - r**2)
    exact += r * (theta - np.arccos(r / da) - np.arccos(r / db))
    got = length(shortest_safe_path(one, a, b, 1.3))
    assert exact - 1e-6 <= got <= 1.02 * exact
    assert got > 16.0 + 0.1


def fly(name: str, mode: str, **filter_values: float):
    """Fly built-in ``name`` with the radar in ``mode`` (and ``[filter]`` values added).

    Returns the scenario, the log, the closed loop's CPU time and the hybrid layer's own
    share of it (controller ticks without the radar safety filter underneath) [s]. CPU
    time of this thread: threads that earlier tests left in the process do not count.
    """
    sc = load_scenario(name)
    sc = dataclasses.replace(sc, radar=dataclasses.replace(sc.radar, mode=mode))
    if mode == "targets":  # the files opt out of the detection memory for range readings
        table = {k: v for k, v in sc.filter.items() if k != "persistence"}
        sc = dataclasses.replace(sc, filter=table)
    sc = dataclasses.replace(sc, filter={**sc.filter, **filter_values})
    sim = simulator(sc)
    ctl = sim.controller
    spent = {"update": 0.0, "filter": 0.0}

    def timed(key, fn):
        def call(*args, **kwargs):
            c = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[key] += time.thread_time() - c

        return call

    ctl.update = timed("update", ctl.update)
    ctl.filter.filter = timed("filter", ctl.filter.filter)
    c0 = time.thread_time()
    log = sim.run()
    return sc, log, time.thread_time() - c0, spent["update"] - spent["filter"]


#: The path flown until the goal is first reached, at most this multiple of the reference.
PATH_BOUND = 1.25
# (scenario, radar mode, and the path ratio and time to the goal docs/hybrid.md quotes)
CASES = [
    ("hybrid-pipes", "range", 1.151, 15.3),
    ("hybrid-pipes", "targets", 1.096, 10.0),
    ("hybrid-field", "targets", 1.155, 10.9),
    ("hybrid-field", "range", 1.221, 17.4),
]


@pytest.mark.parametrize(("name", "mode", "ratio", "at_goal"), CASES)
def test_hybrid_takes_the_short_level_way_and_settles(name, mode, ratio, at_goal):
    sc, log, cpu, own = fly(name, mode)
    m = metrics(log, sc)
    goal = np.asarray(sc.pilot.waypoints[-1], dtype=float)
    assert not m["collided"] and m["d_safe_violation"] == 0.0
    assert m["time_to_goal"] is not None, "goal not reached"
    # the short way: path flown until the goal is first reached vs the reference
    flown = length(log.position[log.t <= m["time_to_goal"]])
    ref = reference_length(name)
    assert flown <= PATH_BOUND * ref, f"flew {flown:.2f} m, shortest safe path {ref:.2f} m"
    assert round(flown / ref, 3) == ratio and round(m["time_to_goal"], 1) == at_goal
    # the obstacles span floor to roof: no climbing over them
    assert np.max(np.abs(log.position[:, 2] - log.position[0, 2])) <= 0.5
    # settled: at the goal and at rest for the last seconds (no hovering beside it)
    last = log.t >= log.t[-1] - SETTLE_S
    assert np.max(np.linalg.norm(log.position[last] - goal, axis=1)) <= 0.1
    assert np.max(np.linalg.norm(log.velocity[last], axis=1)) <= 0.05
    # fast enough for campaigns (simulated time over CPU time): the hybrid layer itself
    # (local map, planner, global cascade) ≥ 30x real time, so it does not dominate the
    # loop; the whole loop, radar simulation and radar filter included, ≥ 15x
    assert log.t[-1] / own >= 30.0, f"hybrid layer {log.t[-1] / own:.1f}x real time"
    assert log.t[-1] / cpu >= 15.0, f"closed loop {log.t[-1] / cpu:.1f}x real time"


def test_the_lag_law_lengthens_the_range_detours():
    # docs/filter.md, "Lag compensation": why t_lag is not the default yet
    sc, log, _, _ = fly("hybrid-pipes", "range", t_delay=0.5, t_lag=0.25)
    m = metrics(log, sc)
    assert not m["collided"] and m["time_to_goal"] is not None
    flown = length(log.position[log.t <= m["time_to_goal"]])
    assert round(flown / reference_length("hybrid-pipes"), 2) == 1.27 > PATH_BOUND
