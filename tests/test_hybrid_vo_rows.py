"""safefly on the thesis' VO rows of Table 6.1 (closed loop, true world).

Each test flies the scenario file as it is with ``safefly`` and, where it compares, with
the thesis' VO (``vo``) in the same test. Clearances are measured here from the true
world (``World.distance`` of the logged centre positions minus the body radius), not
taken from the controller.
"""

from __future__ import annotations

import numpy as np
import pytest

from safefly.filter.config import FilterConfig
from safefly.scenarios import load_scenario, simulate
from safefly.sim.metrics import metrics

DURATION = 40.0  # as in Table 6.1: max(scenario duration, 4 x thesis time) [s]
TOL = 0.02  # clearance the runs may give up against d_safe [m]


def _fly(name: str, algorithm: str):
    sc = load_scenario(name)
    log = simulate(sc, algorithm, duration=DURATION)
    m = metrics(log, sc)
    clearance = np.asarray(sc.world.distance(log.position), dtype=float) - log.radius
    return sc, log, m, float(np.min(clearance))


@pytest.mark.parametrize(
    ("name", "bound"), [("thesis-vo-1", 9.3), ("thesis-vo-3", 11.85), ("thesis-vo-4", 11.55)]
)
def test_vo_rows_safefly_keeps_d_safe_at_its_measured_time(name, bound):
    # measured on this code: 9.09, 11.60 and 11.32 s (the VO: 8.33, 7.68 and 9.49 s); the
    # runs are deterministic, the bound leaves 0.21-0.25 s for round-off between machines
    sc, log, m, clear = _fly(name, "safefly")
    d_safe = float(sc.filter["d_safe"])
    assert not m["collided"] and clear >= d_safe - TOL
    assert m["time_to_goal"] is not None and m["time_to_goal"] <= bound, m["time_to_goal"]
    assert float(np.max(np.linalg.norm(log.velocity, axis=1))) > 2.5  # cruises near v_max


def _gap_speed_bound(config: FilterConfig, c_a, c_b, r_obst: float) -> float:
    """Fastest straight flight through the middle of the gap between two cylinders that
    braking rows on the *nearest* surface point of each allow [m/s] (the ideal case: a
    row per obstacle, exact bearings, the centre line); the filter's own rows (several
    targets and remembered points per obstacle, 5° bearing noise) allow less."""
    c_a, c_b = np.asarray(c_a, dtype=float), np.asarray(c_b, dtype=float)
    half = 0.5 * float(np.linalg.norm(c_b - c_a))
    x = np.linspace(-6.0, -1e-3, 6001)  # along the passage, before the gap's plane [m]
    d_centre = np.hypot(x, half)
    approach = -x / d_centre  # share of the forward speed that closes on the surface
    v_stop = np.asarray(config.braking.speed(d_centre - r_obst), dtype=float)
    return float(np.min(v_stop / approach))


def test_vo3_gap_is_too_narrow_for_the_filters_braking_law_at_the_vos_speed():
    sc = load_scenario("thesis-vo-3")
    config = FilterConfig(d_safe=float(sc.filter["d_safe"]))
    second, third = sc.world.obstacles[1], sc.world.obstacles[2]
    gap = float(np.linalg.norm(np.subtract(second.center, third.center))) - 2.0
    spare = 0.5 * gap - config.d_safe - config.radius
    assert 0.15 < spare < 0.17  # passable, with 0.16 m beyond d_safe on either side
    bound = _gap_speed_bound(config, second.center, third.center, second.radius)
    assert 0.85 < bound < 0.95  # 0.89 m/s with the filter's 3 m/s², 1.0 s
    # the VO flies through that gap near 3 m/s (its cones need no braking distance)
    _, log, _, _ = _fly("thesis-vo-3", "vo")
    mid = 0.5 * (np.asarray(second.center) + np.asarray(third.center))
    near = np.linalg.norm(log.position[:, :2] - mid, axis=1) < 0.5
    assert near.any()
    assert float(np.min(np.linalg.norm(log.velocity[near], axis=1))) > 3.0 * bound
