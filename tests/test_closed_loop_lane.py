"""Closed loop: wall-following passes a valve that reaches into its lane (no deadlock).

``filter-wallfollow-lane``: the x = 0 wall at 2 m (body centre x = 2.3, lane edge 2.6),
an unmapped valve (radius 0.2 m at x = 2.3, y = 22) reaching 0.5 m into the lane,
``targets`` radar, d_safe = 1 m.
"""

from __future__ import annotations

import numpy as np
import pytest

from safefly.errors import ConfigError, InputError
from safefly.scenarios import load_scenario, simulate
from safefly.sim.log import FlightLog
from safefly.sim.metrics import metrics
from safefly.tasks.wallfollow import LaneConfig, WallFollow

D_SAFE = 1.0
TOL = 0.05
VALVE_Y = 22.0


@pytest.fixture(scope="module")
def flight() -> tuple[object, FlightLog]:
    sc = load_scenario("filter-wallfollow-lane")
    return sc, simulate(sc)


def test_valve_reaches_into_lane(flight: tuple) -> None:
    sc, _log = flight
    (valve,) = [o for o in sc.world.obstacles if getattr(o, "name", "") == "valve"]
    lane_edge = 2.0 + 0.3
    surface = float(np.asarray(valve.center)[0]) - float(valve.radius)
    assert lane_edge + 0.3 - surface >= 0.5 - 1e-9  # body edge 2.6 m, surface ≤ 2.1 m


def test_passes_valve_with_d_safe(flight: tuple) -> None:
    sc, log = flight
    m = metrics(log, sc)
    assert not m["collided"]
    assert m["min_clearance"] >= D_SAFE - TOL
    y = log.position[:, 1]
    assert y.max() > VALVE_Y + 5.0  # got past it (no deadlock)
    # went around on the open side, not further than needed (+ a 0.6 m slack)
    past = np.abs(y - VALVE_Y) < 0.5
    x_pass = log.position[past, 0]
    assert x_pass.min() >= 2.5 + D_SAFE + log.radius - TOL
    assert x_pass.max() <= 2.5 + D_SAFE + log.radius + 0.1 + 0.6


def test_returns_to_set_distance_and_holds_it(flight: tuple) -> None:
    sc, log = flight
    m = metrics(log, sc)
    assert m["wall_distance_rms"] is not None and m["wall_distance_rms"] <= 0.1
    y = log.position[:, 1]
    after = (y > VALVE_Y + 8.0) & (y < 40.0)
    assert after.any()
    assert np.max(np.abs(log.position[after, 0] - log.radius - 2.0)) < 0.1


def test_stops_at_end_wall_without_detour(flight: tuple) -> None:
    _sc, log = flight
    end_clear = 45.0 - log.position[-1, 1] - log.radius
    assert D_SAFE - TOL <= end_clear <= D_SAFE + 0.3
    assert np.linalg.norm(log.velocity[-1]) < 0.05
    assert abs(log.position[-1, 0] - log.radius - 2.0) < 0.1  # did not slide along it


def test_wallfollow_rejects_bad_input() -> None:
    with pytest.raises(ConfigError, match="side"):
        WallFollow("up", 2.0)
    with pytest.raises(ConfigError, match="max_detour"):
        LaneConfig(max_detour=-1.0)
    with pytest.raises(InputError, match="velocity"):
        WallFollow("left", 2.0).command(np.array([np.nan, 0.0, 0.0]))
