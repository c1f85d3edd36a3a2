"""The inspection mission: waypoint generator, checks, and a short noisy closed-loop flight."""

from __future__ import annotations

import numpy as np
import pytest

from safefly.errors import ConfigError
from safefly.hybrid.mission import (
    MissionSpec,
    completion_time,
    inspection_waypoints,
    mission_clearance,
    waypoints_match,
)
from safefly.scenarios import load_scenario, simulate
from safefly.world import Cylinder, Tank, World


def test_waypoints_follow_the_walls_at_fixed_distance():
    w = inspection_waypoints(MissionSpec(levels=(10.0,)))
    assert w.shape == (12, 3)
    np.testing.assert_allclose(w[0], [2.0, 2.0, 0.3])
    np.testing.assert_allclose(w[-1], w[0])
    np.testing.assert_allclose(w[1], [2.0, 2.0, 18.0])  # climb straight up
    square = w[1:6, :2]
    # every square vertex is 2 m from the two nearest walls
    gaps = np.minimum(square, 20.0 - square)
    np.testing.assert_allclose(gaps, 2.0)
    # consecutive legs are axis-aligned: the wall is followed, not cut across
    legs = np.diff(w[1:6], axis=0)
    assert np.all(np.sum(np.abs(legs) > 1e-12, axis=1) == 1)
    assert set(w[6:11, 2]) == {10.0}
    no_land = inspection_waypoints(MissionSpec(land=False))
    np.testing.assert_allclose(no_land[-1], [2.0, 2.0, 18.0])


def test_mission_spec_rejects_bad_geometry():
    with pytest.raises(ConfigError, match="wall_distance"):
        MissionSpec(wall_distance=11.0)
    with pytest.raises(ConfigError, match="levels"):
        MissionSpec(levels=(19.0,))
    with pytest.raises(ConfigError, match="tank_size"):
        MissionSpec(tank_size=(20.0, -1.0, 20.0))


def test_scenario_files_hold_the_generated_waypoints():
    full = load_scenario("mission-inspection")
    assert waypoints_match(full.pilot.waypoints, inspection_waypoints(MissionSpec(levels=(10.0,))))
    short = load_scenario("mission-short")
    assert waypoints_match(
        short.pilot.waypoints, inspection_waypoints(MissionSpec(tank_size=(12.0, 12.0, 8.0)))
    )
    # the maps lack obstacles the true tank holds
    assert any(not o.known for o in full.world.obstacles)


def test_completion_time_needs_every_waypoint_in_order():
    t = np.arange(5.0)
    p = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [1, 0, 0], [0, 0, 0]], dtype=float)
    wp = np.array([[2.0, 0, 0], [0.0, 0, 0]])
    assert completion_time(t, p, wp, 0.1) == 4.0
    assert completion_time(t, p, np.array([[3.0, 0, 0]]), 0.1) is None


def test_mission_clearance_ignores_only_the_floor():
    world = World(Tank((10.0, 10.0, 10.0)), (Cylinder((5.0, 5.0), 1.0, (0.0, 10.0), False),))
    p = np.array([[2.0, 2.0, 0.3], [5.0, 7.0, 5.0], [2.0, 2.0, 9.0]])
    c = mission_clearance(world, p, 0.3)
    np.testing.assert_allclose(c, [1.7, 0.7, 0.7])


def test_short_noisy_mission_returns_to_start_without_violation():
    sc = load_scenario("mission-short")
    log = simulate(sc, "safefly")
    wp = sc.pilot.waypoints
    done = completion_time(log.t, log.position, wp, sc.pilot.tolerance)
    assert done is not None and done < 80.0
    assert np.linalg.norm(log.position[-1] - wp[-1]) < 0.2  # landed back at the start
    clearance = mission_clearance(sc.world, log.position, log.radius)
    assert clearance.min() >= sc.d_safe  # zero d_safe violations (floor excluded: landing pad)
    # it really flew the square at the set height, 2 m off the walls
    top = log.position[np.abs(log.position[:, 2] - 6.0) < 0.3]
    assert top[:, 0].max() > 9.5 and top[:, 1].max() > 9.5
    # a soft landing: the body never goes below the floor, and it arrives slowly
    # (the descent without the braking cap reached the pad at 1.3 m/s and sank 0.5 m)
    z = log.position[:, 2]
    assert z.min() >= log.radius - 0.005
    touch = int(np.flatnonzero((z < log.radius + 0.05) & (log.t > 5.0))[0])
    assert abs(log.velocity[touch, 2]) == pytest.approx(0.09, abs=0.005)  # as docs/hybrid.md
    # docs/hybrid.md: "mission-short in 31 s with 1.68 m"
    assert round(done) == 31 and round(float(clearance.min()), 2) == 1.68
