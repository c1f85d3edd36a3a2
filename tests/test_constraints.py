"""Constraint rows from radar readings against hand geometry, and the sampling-margin proof."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import linprog

from safefly.braking_law import BrakingLaw
from safefly.constraints import (
    BrakingCone,
    ReachableVelocity,
    SpeedBox,
    TargetCones,
    read_scan,
    sensor_frame,
    stopping_speed,
)
from safefly.errors import ConfigError, InputError
from safefly.radar.scan import RadarScan

D_SAFE, RADIUS, A_BRAKE, T_DELAY = 1.0, 0.3, 2.5, 0.15


def readings(scan):
    return read_scan(scan, D_SAFE, RADIUS, A_BRAKE, T_DELAY, 0.25)


def max_along(A, ub, direction, v_max=10.0):
    """LP: max direction·v s.t. A v <= ub and |v_i| <= v_max."""
    fin = np.isfinite(ub)
    res = linprog(
        -direction, A_ub=A[fin], b_ub=ub[fin], bounds=[(-v_max, v_max)] * 3, method="highs"
    )
    assert res.status == 0
    return -res.fun, res.x


def test_stopping_speed_solves_the_braking_equation():
    d = np.array([0.5, 1.3, 2.0, 3.0, 5.0])
    v = stopping_speed(d, D_SAFE, RADIUS, A_BRAKE, T_DELAY)
    room = np.maximum(d - D_SAFE - RADIUS, 0)
    np.testing.assert_allclose(v * T_DELAY + v**2 / (2 * A_BRAKE), room, atol=1e-12)
    assert v[0] == 0.0 and v[1] == pytest.approx(0.0, abs=1e-12)
    assert stopping_speed(np.inf, D_SAFE, RADIUS, A_BRAKE, T_DELAY) == np.inf
    # no delay: the textbook sqrt(2 a D)
    assert stopping_speed(3.0, 1.0, 0.0, 2.0, 0.0) == pytest.approx(math.sqrt(8.0))


def test_wall_ahead_allows_exactly_v_stop_forward(scan_of):
    ranges = np.full(8, np.inf)
    ranges[0] = 3.0
    sc = scan_of(ranges)
    cone = BrakingCone(sc.sensors, RADIUS, 5, 3)
    rows = cone.rows(readings(sc), sc.rotation)
    vmax, _ = max_along(rows.A, rows.ub, np.array([1.0, 0, 0]))
    assert vmax == pytest.approx(stopping_speed(3.0, D_SAFE, RADIUS, A_BRAKE, T_DELAY), abs=1e-9)
    # moving away and sideways at 90° is unconstrained by this wall
    back, _ = max_along(rows.A, rows.ub, np.array([-1.0, 0, 0]))
    side, _ = max_along(rows.A, rows.ub, np.array([0, 1.0, 0]))
    assert back == pytest.approx(10.0) and side == pytest.approx(10.0)
    # nothing in range: all bounds +inf
    assert np.all(np.isinf(rows.ub[rows.sensor != 0]))


def test_wall_ahead_rotated_by_yaw(scan_of):
    yaw = 0.7
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    ranges = np.full(8, np.inf)
    ranges[0] = 3.0
    sc = scan_of(ranges, rotation=R)
    rows = BrakingCone(sc.sensors, RADIUS, 5, 3).rows(readings(sc), R)
    vmax, _ = max_along(rows.A, rows.ub, R[:, 0])
    assert vmax == pytest.approx(stopping_speed(3.0, D_SAFE, RADIUS, A_BRAKE, T_DELAY), abs=1e-9)


@pytest.mark.parametrize("samples", [(2, 2), (3, 2), (5, 3), (7, 4)])
@pytest.mark.parametrize("d", [1.5, 2.2, 4.0])
def test_sampling_margin_keeps_polytope_inside_exact_set(scan_of, samples, d):
    """For random unit u in the widened cone, the worst v allowed by the rows has u·v ≤ v_stop."""
    rng = np.random.default_rng(int(d * 10) + samples[0])
    ranges = np.full(8, np.inf)
    ranges[1] = d
    ranges[6] = d  # the up sensor too
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    R *= np.sign(np.linalg.det(R))
    sc = scan_of(ranges, rotation=R)
    cone = BrakingCone(sc.sensors, RADIUS, *samples)
    rows = cone.rows(readings(sc), R)
    s = float(stopping_speed(d, D_SAFE, RADIUS, A_BRAKE, T_DELAY))
    for i in (1, 6):
        spec = sc.sensors[i]
        F = sensor_frame(spec.boresight)
        widen = math.asin(RADIUS / d)
        a = cone.half_a[i] + widen
        b = cone.half_b[i] + widen
        assert a == pytest.approx(max(spec.half_width, spec.half_height) + widen) or i != 6
        for _ in range(25):
            w = np.array([1.0, math.tan(a) * rng.uniform(-1, 1), math.tan(b) * rng.uniform(-1, 1)])
            u = R @ (F @ (w / np.linalg.norm(w)))
            worst, _ = max_along(rows.A, rows.ub, u, v_max=50.0)
            assert worst <= s + 1e-9


def test_boolean_detection_blocks_sector_but_allows_moving_away(scan_of):
    det = np.zeros(8, bool)
    det[0] = True
    sc = scan_of(det, "boolean")
    rows = BrakingCone(sc.sensors, RADIUS, 5, 3).rows(readings(sc), sc.rotation)
    assert np.all(rows.ub[rows.sensor == 0] == 0.0)
    assert max_along(rows.A, rows.ub, np.array([1.0, 0, 0]))[0] == pytest.approx(0.0, abs=1e-12)
    assert max_along(rows.A, rows.ub, np.array([-1.0, 0, 0]))[0] == pytest.approx(10.0)


def test_dead_and_stale_sensors_are_blocked_and_flagged(scan_of):
    ranges = np.full(8, np.inf)
    healthy = np.ones(8, bool)
    healthy[2] = False
    stamps = np.zeros(8)
    stamps[3] = -1.0  # 1 s old at t = 0
    sc = scan_of(ranges, healthy=healthy, stamps=stamps)
    rd = readings(sc)
    assert rd.fault.tolist() == [False, False, True, True, False, False, False, False]
    assert np.all(rd.stop[[2, 3]] == 0.0) and np.all(np.isinf(rd.stop[[0, 1, 4, 5]]))
    rows = BrakingCone(sc.sensors, RADIUS, 5, 3).rows(rd, sc.rotation)
    bore = sc.sensors[2].boresight
    assert max_along(rows.A, rows.ub, bore)[0] == pytest.approx(0.0, abs=1e-12)
    assert max_along(rows.A, rows.ub, -bore)[0] > 1.0


def test_nan_range_makes_the_sensor_faulty_never_raises(scan_of):
    ranges = np.full(8, np.inf)
    ranges[4] = np.nan
    rd = readings(scan_of(ranges))
    assert rd.fault.tolist() == [i == 4 for i in range(8)] and rd.reasons[4] == "bad range"
    assert rd.stop[4] == 0.0
    healthy = np.ones(8, bool)
    healthy[4] = False
    rd = readings(scan_of(ranges, healthy=healthy))
    assert rd.fault[4] and rd.reasons[4] == "dead"


def test_bad_scans_raise_input_error_naming_the_problem(scan_of):
    sc = scan_of(np.full(8, np.inf))
    with pytest.raises(InputError, match="ranges"):
        readings(
            RadarScan(
                0, "range", sc.sensors, np.eye(3), sc.detected, np.ones(7), sc.stamps, sc.healthy
            )
        )
    r = np.full(8, np.inf)
    r[0] = -1  # sensor content: a fault, not an error
    assert readings(scan_of(r)).reasons[0] == "bad range"
    with pytest.raises(InputError, match="mode"):
        readings(
            RadarScan(
                0, "lidar", sc.sensors, np.eye(3), sc.detected, sc.ranges, sc.stamps, sc.healthy
            )
        )
    with pytest.raises(InputError, match="targets"):
        readings(dataclasses.replace(sc, mode="targets"))  # no targets tuple


def test_target_rows_limit_speed_toward_target(scan_of):
    d = 2.5
    u_body = np.array([math.cos(0.2), math.sin(0.2), 0.0])
    targets = tuple(np.zeros((0, 4)) for _ in range(8))
    targets = (np.array([[d, *u_body]]), *targets[1:])
    ranges = np.full(8, np.inf)
    ranges[0] = d
    sc = scan_of(ranges, "targets", targets=targets)
    rd = readings(sc)
    assert rd.use_targets[0] and np.isinf(rd.stop[0])
    tc = TargetCones(8, 3, math.radians(5), RADIUS, D_SAFE, A_BRAKE, T_DELAY)
    rows = tc.rows(sc, rd.use_targets)
    s = float(stopping_speed(d, D_SAFE, RADIUS, A_BRAKE, T_DELAY))
    assert np.sum(np.isfinite(rows.ub)) == 4
    along, _ = max_along(rows.A, rows.ub, u_body)
    assert along == pytest.approx(s, abs=1e-9)  # the bearing itself is the cell's centre
    # a direction 5° + asin(r/d) off the bearing but inside the cone obeys the exact bound
    rng = np.random.default_rng(3)
    alpha = math.radians(5) + math.asin(RADIUS / d)
    for _ in range(20):
        off = rng.normal(size=3)
        off -= off.dot(u_body) * u_body
        off /= np.linalg.norm(off)
        u = math.cos(alpha * 0.7) * u_body + math.sin(alpha * 0.7) * off
        assert max_along(rows.A, rows.ub, u)[0] <= s + 1e-9
    # moving sideways (90° off the bearing) is free
    assert max_along(rows.A, rows.ub, np.array([0, 0, 1.0]))[0] == pytest.approx(10.0)


def test_speed_box_and_reachable_rows():
    box = SpeedBox(3.0).rows()
    np.testing.assert_array_equal(box.ub, [3, 3, 3])
    assert not box.soft
    reach = ReachableVelocity(a_max=4.0, dt=0.05).rows(np.array([1.0, 0, 0]))
    assert reach.soft
    np.testing.assert_allclose(reach.lb, [0.8, -0.2, -0.2])
    np.testing.assert_allclose(reach.ub, [1.2, 0.2, 0.2])
    assert np.all(np.isinf(ReachableVelocity(4.0, 0.05).rows(None).ub))
    assert box.violation(np.array([3.5, 0, -4.0])).tolist() == pytest.approx([0.5, 0, 1.0])


def test_bad_cone_samples(ring):
    with pytest.raises(ConfigError, match="cone_samples"):
        BrakingCone(ring, RADIUS, 1, 3)


def test_point_rows_are_the_four_corners_of_each_cone() -> None:
    """For bearings in every direction (near-vertical ones take the other frame): four
    unit corners per point at ``atan(√2·tan α)`` from the bearing, symmetric about it,
    ``α = angle + asin(radius/d)`` capped at 85°, each bounded by ``v_stop(d)·cos`` of that
    angle."""
    from safefly.constraints.cone import MAX_HALF_ANGLE
    from safefly.constraints.targets import point_rows

    rng = np.random.default_rng(5)
    k = 200
    t = rng.normal(size=(k, 3))
    t[::4, :2] *= 1e-3  # near vertical
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    d = rng.uniform(0.05, 6.0, k)
    angle = rng.uniform(0.0, 1.6, k)
    A, ub = point_rows(d, t, angle, RADIUS, D_SAFE, A_BRAKE, T_DELAY)
    assert A.shape == (4 * k, 3) and ub.shape == (4 * k,)
    corners = A.reshape(k, 4, 3)
    np.testing.assert_allclose(np.linalg.norm(corners, axis=2), 1.0, atol=1e-12)
    alpha = np.minimum(angle + np.arcsin(np.minimum(RADIUS / d, 1.0)), MAX_HALF_ANGLE)
    cos_off = np.cos(np.arctan(math.sqrt(2.0) * np.tan(alpha)))
    np.testing.assert_allclose(
        np.einsum("kc,kjc->kj", t, corners), cos_off[:, None] * np.ones(4), atol=1e-12
    )
    mean = corners.sum(axis=1)
    np.testing.assert_allclose(mean / np.linalg.norm(mean, axis=1, keepdims=True), t, atol=1e-12)
    stop = stopping_speed(d, D_SAFE, RADIUS, A_BRAKE, T_DELAY)
    np.testing.assert_allclose(ub.reshape(k, 4), (stop * cos_off)[:, None] * np.ones(4), rtol=1e-12)


def test_fill_point_rows_writes_its_slots_only() -> None:
    """``fill_point_rows`` from a first row of a wider matrix: the points' rows as
    ``point_rows`` gives them, the slots without a point free (``ub = inf``), every other
    row and column untouched; more points than slots or a short output raise."""
    from safefly.constraints.targets import fill_point_rows, point_rows

    rng = np.random.default_rng(9)
    t = rng.normal(size=(3, 3))
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    d, angle = rng.uniform(0.5, 5.0, 3), np.full(3, 0.05)
    A, ub = np.full((30, 6), 7.0), np.full(30, 7.0)
    fill_point_rows(d, t, angle, RADIUS, D_SAFE, A_BRAKE, T_DELAY, A, ub, 5, 4)
    A_ref, ub_ref = point_rows(d, t, angle, RADIUS, D_SAFE, A_BRAKE, T_DELAY)
    np.testing.assert_array_equal(A[5:17, :3], A_ref)
    np.testing.assert_array_equal(ub[5:17], ub_ref)
    assert np.isinf(ub[17:21]).all() and (A[17:21] == 7.0).all()
    assert (A[:5] == 7.0).all() and (A[21:] == 7.0).all() and (A[:, 3:] == 7.0).all()
    assert (ub[:5] == 7.0).all() and (ub[21:] == 7.0).all()
    with pytest.raises(InputError, match="slots"):
        fill_point_rows(d, t, angle, RADIUS, D_SAFE, A_BRAKE, T_DELAY, A, ub, 0, 2)
    with pytest.raises(InputError, match="point rows need"):
        fill_point_rows(d, t, angle, RADIUS, D_SAFE, A_BRAKE, T_DELAY, A, ub, 20, 4)


def _target_rows_by_numpy(tc, scan, use):
    """TargetCones' rows written out in numpy: each used sensor's targets sorted by
    ``np.argsort``, the nearest ``slots``, normalised, rotated, then ``point_rows``."""
    from safefly.constraints.targets import point_rows

    A, ub = np.tile([1.0, 0.0, 0.0], (tc.m, 1)), np.full(tc.m, np.inf)
    picked, slots = [], []
    for i in np.flatnonzero(use):
        tg = np.asarray(scan.targets[i], dtype=float)
        if len(tg) > 1:
            tg = tg[np.argsort(tg[:, 0])[: tc.slots]]
        picked.append(tg)
        slots.extend(range(i * tc.slots, i * tc.slots + len(tg)))
    if picked:
        tg = np.concatenate(picked)
        t = tg[:, 1:] / np.linalg.norm(tg[:, 1:], axis=1, keepdims=True)
        t = t @ scan.rotation.T
        idx = (4 * np.asarray(slots)[:, None] + np.arange(4)[None, :]).ravel()
        noise = np.full(len(tg), tc.angle_noise)
        A[idx], ub[idx] = point_rows(
            tg[:, 0], t, noise, tc.radius, tc.d_safe, tc.a_brake, tc.t_delay
        )
    return A, ub


@pytest.mark.parametrize("ties", [False, True])
def test_target_rows_are_numpys(ties: bool) -> None:
    """TargetCones.fill (compiled) writes the rows of the numpy computation (the bounds bit
    for bit, the directions to rounding), also from a first row of wider outputs; with
    equal ranges it orders them as np.argsort does."""
    from safefly.state import rotation_zxy

    rng = np.random.default_rng(11)
    tc = TargetCones(8, 3, math.radians(5), RADIUS, D_SAFE, A_BRAKE, T_DELAY)
    for _ in range(60):
        targets = []
        for _ in range(8):
            k = int(rng.integers(0, 7))
            tg = np.column_stack([rng.uniform(0.1, 6.0, k), rng.normal(size=(k, 3))])
            if ties and k > 1:
                tg[:, 0] = np.round(tg[:, 0])  # several targets at one range
            targets.append(tg)
        scan = RadarScan.from_targets(
            targets, rotation=rotation_zxy(rng.uniform(-1.0, 1.0, 3)), t=0.0
        )
        use = rng.random(8) < 0.7
        want_A, want_ub = _target_rows_by_numpy(tc, scan, use)
        A, ub = np.zeros((tc.m, 3)), np.zeros(tc.m)
        tc.fill(scan, use, A, ub)
        np.testing.assert_allclose(A, want_A, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(ub, want_ub)
        A2, ub2 = np.full((tc.m + 5, 6), 7.0), np.full(tc.m + 5, 7.0)
        tc.fill(scan, use, A2, ub2, row=2)
        np.testing.assert_array_equal(A2[2 : 2 + tc.m, :3], A)
        np.testing.assert_array_equal(ub2[2 : 2 + tc.m], ub)
        assert (A2[:2] == 7.0).all() and (A2[:, 3:] == 7.0).all() and (ub2[:2] == 7.0).all()
    with pytest.raises(InputError, match="C-contiguous"):
        tc.fill(scan, use, np.zeros((3, tc.m)).T, np.zeros(tc.m))


def test_braking_rows_are_the_table_rows_bit_for_bit(ring) -> None:
    """BrakingCone.fill (compiled) picks the table rows of ``levels`` (NaN, inf, ranges
    below the radius and on the level edges included), bounds ``stop·factor`` and turns
    the rows' directions to the world (to rounding), at any first row of its outputs."""
    from safefly.constraints.readings import SensorReadings
    from safefly.state import rotation_zxy

    cone = BrakingCone(ring, RADIUS, 5, 3)
    n, k = cone.n, cone.k
    rng = np.random.default_rng(4)
    edges = cone._edges[1:]
    for _ in range(40):
        widen = rng.uniform(0.0, 8.0, n)
        widen[rng.random(n) < 0.2] = np.inf
        widen[rng.random(n) < 0.1] = np.nan
        widen[rng.random(n) < 0.2] = rng.choice(edges[np.isfinite(edges)], n)[0]
        stop = rng.uniform(0.0, 3.0, n)
        stop[rng.random(n) < 0.3] = np.inf
        fault = np.zeros(n, dtype=bool)
        rd = SensorReadings(
            "range", widen, widen, stop, fault, fault, fault, ("",) * n, BrakingLaw()
        )
        R = rotation_zxy(rng.uniform(-1.0, 1.0, 3))
        A, ub = np.zeros((cone.m, 3)), np.zeros(cone.m)
        rows = cone.fill(rd, R, A, ub)
        np.testing.assert_array_equal(rows, cone.levels(widen))
        want = cone._table[rows]
        with np.errstate(invalid="ignore"):
            want_ub = (stop[:, None] * want[:, 3 * k : 4 * k]).ravel()
        np.testing.assert_array_equal(ub, want_ub)
        want_A = (want[:, : 3 * k].reshape(n, k, 3) @ R.T).reshape(-1, 3)
        np.testing.assert_allclose(A, want_A, rtol=0, atol=1e-15)
        wide, ub2 = np.full((cone.m + 7, 6), 9.0), np.full(cone.m + 7, 9.0)
        cone.fill(rd, R, wide, ub2, row=4)
        np.testing.assert_array_equal(wide[4 : 4 + cone.m, :3], A)
        np.testing.assert_array_equal(ub2[4 : 4 + cone.m], ub)
        assert (
            (wide[:4] == 9.0).all()
            and (wide[4:, 3:] == 9.0).all()
            and ub2[-3:].tolist() == [9.0] * 3
        )
    with pytest.raises(InputError, match="C-contiguous"):
        cone.fill(rd, R, A, np.zeros(2 * cone.m)[::2])
