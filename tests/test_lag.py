"""Lag compensation of the braking rows (``[filter] t_lag``, :class:`safefly.braking_law.Lag`).

A row group approached by the actual velocity at ``ρ̇ = max u·v > 0`` gets the stopping
speed of ``d − t_lag·ρ̇``; receding groups, ``t_lag = 0`` and a filter without a vehicle
state keep the law's own rows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safefly import FilterConfig, RadarScan, SafetyFilter
from safefly.braking_law import Lag, lagged_range
from safefly.constraints import BrakingCone, read_scan
from safefly.constraints.targets import TargetCones, fill_point_rows, point_rows
from safefly.errors import ConfigError, InputError
from safefly.radar import RadarConfig, sensor_specs
from safefly.state import VehicleState, rotation_zxy

SENSORS = sensor_specs(RadarConfig(up_down=True))
CFG = FilterConfig()
LAW = CFG.braking


def test_lagged_range_counts_only_an_approach():
    assert lagged_range(3.0, 2.0, 0.25) == 2.5
    assert lagged_range(3.0, -2.0, 0.25) == 3.0
    assert lagged_range(3.0, 2.0, 0.0) == 3.0


@pytest.mark.parametrize(
    ("velocity", "t_lag", "field"),
    [
        ([1.0, 0.0], 0.2, "velocity"),
        ([math.nan, 0, 0], 0.2, "velocity"),
        ([0, 0, 0], -0.1, "t_lag"),
    ],
)
def test_a_bad_lag_raises_naming_the_field(velocity, t_lag, field):
    with pytest.raises(InputError, match=field):
        Lag(np.array(velocity, dtype=float), t_lag)


def test_filter_config_refuses_a_negative_t_lag():
    with pytest.raises(ConfigError, match="t_lag"):
        FilterConfig(t_lag=-0.1)


def _cone_rows(ranges, R, lag):
    rd = read_scan(
        RadarScan.from_ranges(ranges, SENSORS, rotation=R),
        CFG.margin,
        CFG.radius,
        CFG.a_brake,
        CFG.t_delay,
        CFG.stale_timeout,
    )
    cone = BrakingCone(SENSORS, CFG.radius, *CFG.cone_samples)
    A, ub = np.zeros((cone.m, 3)), np.zeros(cone.m)
    rows = cone.fill(rd, R, A, ub, lag=lag)
    return cone, rd, rows, A, ub


def test_braking_rows_take_the_speed_at_the_lagged_range():
    rng = np.random.default_rng(4)
    R = rotation_zxy(rng.uniform(-0.3, 0.3, 3))
    ranges = np.array([2.0, 3.5, np.inf, 1.0, 4.2, 2.8, 2.2, 3.0])  # s4 inside the stand-off
    v = np.array([1.5, -0.8, 0.4])
    lag = Lag(v, 0.3)
    cone, rd, rows, A0, ub0 = _cone_rows(ranges, R, None)
    _, _, _, A1, ub1 = _cone_rows(ranges, R, lag)
    np.testing.assert_array_equal(A0, A1)
    k = cone.k
    for s, d in enumerate(ranges):
        block = slice(s * k, (s + 1) * k)
        grid = cone._table[rows[s], cone._c_full :].reshape(-1, 3)  # all corners, body
        rate = float((grid @ (R.T @ v)).max())
        if not (0.0 < rd.stop[s] < math.inf) or rate <= 0.0:
            np.testing.assert_array_equal(ub1[block], ub0[block])
            continue
        want = LAW.speed_at(d - 0.3 * rate) / rd.stop[s]
        np.testing.assert_allclose(ub1[block], ub0[block] * want, rtol=1e-12, atol=1e-15)
        assert (ub1[block] < ub0[block]).all()


def test_a_receding_velocity_or_no_lag_leaves_the_rows():
    R = np.eye(3)
    ranges = np.full(len(SENSORS), 3.0)
    *_, ub0 = _cone_rows(ranges, R, None)
    *_, ub_zero = _cone_rows(ranges, R, Lag(np.zeros(3), 0.5))
    *_, ub_off = _cone_rows(ranges, R, Lag(np.array([2.0, 1.0, 0.0]), 0.0))
    np.testing.assert_array_equal(ub_zero, ub0)
    np.testing.assert_array_equal(ub_off, ub0)


def test_point_and_target_rows_take_the_speed_at_the_lagged_range():
    d = np.array([2.5, 1.8, 4.0])
    t = np.array([[1.0, 0.0, 0.0], [0.0, 0.6, 0.8], [-1.0, 0.0, 0.0]])
    angle = np.full(3, 0.05)
    v = np.array([2.0, 0.5, -0.3])
    args = (d, t, angle, CFG.radius, CFG.margin, CFG.a_brake, CFG.t_delay)
    A0, ub0 = point_rows(*args)
    A1, ub1 = np.empty_like(A0), np.empty_like(ub0)
    fill_point_rows(*args, A1, ub1, 0, 3, Lag(v, 0.25))
    np.testing.assert_array_equal(A0, A1)
    for i in range(3):
        rate = float((A0[4 * i : 4 * i + 4] @ v).max())
        want = LAW.speed_at(lagged_range(d[i], rate, 0.25)) / LAW.speed_at(d[i])
        np.testing.assert_allclose(ub1[4 * i : 4 * i + 4], ub0[4 * i : 4 * i + 4] * want)
    assert (ub1[:8] < ub0[:8]).all() and (ub1[8:] == ub0[8:]).all()  # the third recedes
    # the target rows are the same cones, so the same law
    scan = RadarScan.from_targets(
        [np.array([[2.5, 1.0, 0.0, 0.0]])] + [np.zeros((0, 4))] * (len(SENSORS) - 1), SENSORS
    )
    cones = TargetCones(len(SENSORS), 1, 0.05, CFG.radius, CFG.margin, CFG.a_brake, CFG.t_delay)
    use = np.array([True] + [False] * (len(SENSORS) - 1))
    At, ubt = np.empty((cones.m, 3)), np.empty(cones.m)
    cones.fill(scan, use, At, ubt, 0, Lag(v, 0.25))
    np.testing.assert_allclose(ubt[:4], ub1[:4])


def _state(v):
    return VehicleState(
        0.0, np.array([10.0, 10.0, 10.0]), np.asarray(v, float), np.zeros(3), np.zeros(3)
    )


def test_the_filter_uses_the_lag_only_with_a_vehicle_state():
    scan = RadarScan.from_ranges({"s1": 2.5}, SENSORS)
    pilot = np.array([3.0, 0.0, 0.0])
    plain = SafetyFilter(FilterConfig(persistence=False))
    lagged = SafetyFilter(FilterConfig(persistence=False, t_lag=0.3))
    no_state = lagged.filter(pilot, scan)
    np.testing.assert_array_equal(no_state.velocity, plain.filter(pilot, scan).velocity)
    plain.reset()
    lagged.reset()
    moving = _state([1.5, 0.0, 0.0])
    slow = lagged.filter(pilot, scan, moving).velocity
    fast = plain.filter(pilot, scan, moving).velocity
    assert slow[0] < fast[0] - 0.05
    assert slow[0] == pytest.approx(LAW.speed_at(2.5 - 0.3 * 1.5), abs=0.02)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    ranges=st.lists(
        st.one_of(st.just(math.inf), st.floats(0.3, 6.0)),
        min_size=len(SENSORS),
        max_size=len(SENSORS),
    ),
    v=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    stick=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    t_lag=st.floats(0.0, 0.6),
    yaw=st.floats(-math.pi, math.pi),
)
def test_lagged_rows_are_never_looser_and_the_command_meets_them(ranges, v, stick, t_lag, yaw):
    scan = RadarScan.from_ranges(np.array(ranges), SENSORS, rotation=rotation_zxy([yaw, 0.1, -0.1]))
    state = _state(v)
    pilot = np.array(stick)
    base = SafetyFilter(FilterConfig()).filter(pilot, scan, state)
    res = SafetyFilter(FilterConfig(t_lag=t_lag)).filter(pilot, scan, state)
    np.testing.assert_array_equal(res.rows.A, base.rows.A)
    assert (res.rows.ub <= base.rows.ub).all()
    out = res.velocity
    assert np.isfinite(out).all() and (np.abs(out) <= CFG.v_max + 1e-12).all()
    assert float(np.max(res.rows.A @ out - res.rows.ub, initial=0.0)) <= 1e-4
