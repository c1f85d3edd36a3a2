"""Closed-loop simulator: the thesis' PID y-step and wall override (§5.2, §5.2.1)."""

from __future__ import annotations

import dataclasses
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from safefly.controller import Command, Observation
from safefly.errors import ConfigError, InputError
from safefly.scenarios import Scenario, load_scenario, simulate
from safefly.sim.log import FlightLog
from safefly.sim.loop import heading_setpoint
from safefly.sim.metrics import metrics
from safefly.sim.pilots import StickSpec, WaypointSpec

THESIS_STEP_TIME = 8.65  # s, thesis §5.2


@cache
def step_run() -> tuple[Scenario, FlightLog]:
    sc = load_scenario("pid-step")
    return sc, simulate(sc)


@cache
def override_run() -> tuple[Scenario, FlightLog]:
    sc = load_scenario("pid-wall-override")
    return sc, simulate(sc)


def test_y_step_arrives_like_the_thesis() -> None:
    sc, log = step_run()
    m = metrics(log, sc)
    assert m["time_to_goal"] is not None
    assert m["time_to_goal"] == pytest.approx(THESIS_STEP_TIME, rel=0.15)
    np.testing.assert_allclose(log.position[-1], [2.0, 18.0, 18.0], atol=0.02)
    assert not m["collided"]
    # y-velocity saturates at 3 m/s (reference exactly, actual within 5 %)
    assert np.max(log.ref_velocity[:, 1]) == pytest.approx(3.0, abs=1e-6)
    assert np.max(log.velocity[:, 1]) == pytest.approx(3.0, rel=0.05)
    # the saturation lasts: more than 2 s above 2.9 m/s
    assert np.count_nonzero(log.velocity[:, 1] > 2.9) * log.dt_att > 2.0
    # critically damped: overshoot of the goal below 5 cm, no motion in x or z
    assert np.max(log.position[:, 1]) < 18.05
    assert np.max(np.abs(log.position[:, 0] - 2.0)) < 0.05
    assert np.max(np.abs(log.position[:, 2] - 18.0)) < 0.05
    # path length of a straight 16 m step
    assert m["path_length"] == pytest.approx(16.0, abs=0.1)
    # the drone turns to face its direction of travel (+y)
    assert log.euler[-1, 2] == pytest.approx(math.pi / 2, abs=0.02)


def test_log_shapes_and_rates() -> None:
    sc, log = step_run()
    n_ticks = round(sc.duration / log.dt_tick)
    n_att = round(log.dt_tick / log.dt_att)
    assert len(log) == 1 + n_ticks * n_att
    np.testing.assert_allclose(np.diff(log.t), log.dt_att, atol=1e-12)
    assert log.t[-1] == pytest.approx(sc.duration)
    assert log.tick[0] == 0 and log.tick[-1] == n_ticks - 1
    # clearance is the body sphere's distance to the tank
    expect = sc.world.distance(log.position) - log.radius
    np.testing.assert_allclose(log.clearance, expect)
    assert np.all(log.status == "pass")
    # hover: rotor forces sum to the weight at the end
    from safefly.model.params import QuadParams

    q = QuadParams.preset(sc.quad)
    assert log.forces[-1].sum() == pytest.approx(q.weight, rel=0.01)


def test_wall_override_keeps_d_safe_and_stops_at_the_clamped_goal() -> None:
    sc, log = override_run()
    m = metrics(log, sc)
    assert sc.d_safe == 2.0
    assert m["min_clearance"] >= 2.0 - 0.01
    assert m["d_safe_violation"] <= 0.01
    # clamped goal: tank shrunk by d_safe + radius
    size = np.asarray(sc.world.tank.size)
    goal = np.clip(sc.pilot.waypoints[-1], sc.d_safe + log.radius, size - sc.d_safe - log.radius)
    np.testing.assert_allclose(log.target[-1], goal, atol=1e-12)
    np.testing.assert_allclose(log.position[-1], goal, atol=0.03)
    assert np.all(log.override)
    assert np.all(log.status == "override")
    assert m["time_to_goal"] is None  # the pilot's point lies beyond the wall


def test_velocity_override_brakes_before_the_wall() -> None:
    sc = load_scenario("pid-stick-wall")
    log = simulate(sc)
    m = metrics(log, sc)
    assert m["min_clearance"] >= sc.d_safe - 0.1
    assert np.max(log.position[:, 1]) < 20.0 - sc.d_safe - log.radius + 0.1
    assert m["mean_intervention"] is not None and m["mean_intervention"] > 0.5
    assert np.any(log.override)


def test_stop_on_collision() -> None:
    base = load_scenario("pid-stick-wall")
    sc = dataclasses.replace(base, filter={})  # no override: flies into the wall
    log = simulate(sc, stop_on_collision=True)
    assert log.stopped_early
    assert log.clearance[-1] < 0.0
    assert np.all(log.clearance[:-6] >= 0.0)
    assert log.t[-1] < sc.duration
    assert metrics(log, sc)["collided"]


def test_stick_pilot_velocity_mode_and_duration_override() -> None:
    base = load_scenario("pid-stick-wall")
    spec = StickSpec(np.array([0.0, 1.0]), np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    sc = dataclasses.replace(base, pilot=spec, filter={})
    log = simulate(sc, duration=4.0)
    assert log.t[-1] == pytest.approx(4.0)
    assert np.all(log.target_is_velocity)
    np.testing.assert_allclose(log.pilot_velocity[0], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(log.pilot_velocity[-1], [0.0, 0.0, 0.0])
    moved = log.position[-1] - log.position[0]
    assert moved[0] == pytest.approx(1.0, abs=0.25)  # ~1 m/s for 1 s
    assert abs(moved[1]) < 0.05


def test_waypoint_pilot_advances() -> None:
    base = load_scenario("pid-stick-wall")
    wps = np.array([[10.0, 12.0, 10.0], [12.0, 12.0, 10.0]])
    sc = dataclasses.replace(base, pilot=WaypointSpec(wps, tolerance=0.2), filter={})
    log = simulate(sc, duration=10.0)
    np.testing.assert_allclose(log.pilot_goal[0], wps[0])
    np.testing.assert_allclose(log.pilot_goal[-1], wps[1])
    np.testing.assert_allclose(log.position[-1], wps[1], atol=0.05)


def test_bad_inputs() -> None:
    sc = load_scenario("pid-step")
    with pytest.raises(InputError, match="duration"):
        simulate(sc, duration=-1.0)
    with pytest.raises(ConfigError, match="unknown algorithm 'nope'"):
        simulate(sc, algorithm="nope")


class _Fixed:
    def reset(self) -> None:
        pass

    def update(self, obs: Observation) -> Command:
        return Command("velocity", np.zeros(3))


def test_heading_setpoint() -> None:
    xr = np.zeros(12)
    cmd = Command("velocity", np.array([0.0, -1.0, 0.0]))
    assert heading_setpoint(cmd, xr, 0.0, 0.0) == pytest.approx(-math.pi / 2)
    # unwrapped near the current yaw (turn the short way)
    assert heading_setpoint(cmd, xr, 2 * math.pi, 0.0) == pytest.approx(1.5 * math.pi)
    slow = Command("velocity", np.array([0.1, 0.1, 0.0]))
    assert heading_setpoint(slow, xr, 0.0, 0.7) == 0.7  # below 0.3 m/s: hold
    pos = Command("position", np.array([5.0, 5.0, 5.0]))
    xr[3:5] = [-1.0, 0.0]
    assert heading_setpoint(pos, xr, 3.0, 0.0) == pytest.approx(math.pi)
    fixed = Command("position", np.zeros(3), yaw=0.25)
    assert heading_setpoint(fixed, xr, 0.0, 1.0) == pytest.approx(0.25)


def test_custom_controller_instance() -> None:
    sc = load_scenario("pid-step")
    log = simulate(sc, controller=_Fixed(), duration=1.0)
    assert log.algorithm == "_Fixed"
    np.testing.assert_allclose(log.position[-1], sc.start, atol=1e-3)


def test_filter_ttc_is_logged_and_saved(tmp_path: Path) -> None:
    """``TickDiagnostics.ttc`` lands in ``FlightLog.ttc``, npz/csv and ``to_pandas``."""
    sc = load_scenario("filter-wall")
    log = simulate(sc, duration=6.0)
    rows = log.tick_rows()
    ttc = log.ttc[rows]
    t = log.t[rows]
    assert np.all(np.isinf(ttc[t < 1.0]))  # wall 12 m ahead: beyond the radar, no TTC
    near = np.isfinite(ttc)
    assert near.any()
    # TTC of the pilot's 3 m/s stick vs the wall straight ahead, (d − r)/3, within one
    # tick (the log row is 10 ms after the scan; the boresight gives the cone's largest TTC)
    k = int(np.flatnonzero(near)[0])
    wall_range = 20.0 - log.position[rows[k], 1]
    assert ttc[k] == pytest.approx((wall_range - log.radius) / 3.0, abs=0.06)
    assert np.all(np.diff(ttc[near][:20]) <= 1e-9)  # closing in: TTC shrinks
    for suffix in (".npz", ".csv"):
        back = FlightLog.load(log.save(tmp_path / f"run{suffix}"))
        np.testing.assert_array_equal(back.ttc, log.ttc)
    df = log.to_pandas()
    np.testing.assert_array_equal(df["ttc"].to_numpy(), log.ttc)
    # the PID baseline reports no TTC: nan
    pid = simulate(load_scenario("pid-step"), duration=0.5)
    assert np.all(np.isnan(pid.ttc))
