"""Property tests: any scan, any stick → finite, in the box, every hard row satisfied."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safefly import FilterConfig, FilterStatus, SafetyFilter
from safefly.constraints import BrakingCone, TargetCones, read_scan
from safefly.constraints.coverage import Coverage
from safefly.errors import InputError
from safefly.radar import RadarConfig, sensor_specs
from safefly.radar.scan import RadarScan
from safefly.state import VehicleState, rotation_zxy
from safefly.tasks import HoldAltitude, WallDistance

#: The thesis ring (six 60° sectors, ±15°, 5 m) with 20° up/down pyramids.
SENSORS = sensor_specs(RadarConfig(up_down=True, up_down_half_angle=math.radians(20)))
CFG = FilterConfig()
FILTERS = {b: SafetyFilter(FilterConfig(backend=b)) for b in ("osqp", "daqp")}
COVERAGE = Coverage(SENSORS)

stick = st.lists(st.floats(-5, 5, allow_nan=False), min_size=3, max_size=3).map(np.array)
rng_value = st.one_of(st.just(math.inf), st.just(0.0), st.floats(0.3, 6.0, allow_nan=False))
angles = st.lists(st.floats(-0.6, 0.6), min_size=2, max_size=2)


@st.composite
def scans(draw):
    mode = draw(st.sampled_from(["boolean", "range", "targets"]))
    n = len(SENSORS)
    ranges = np.array(draw(st.lists(rng_value, min_size=n, max_size=n)))
    rare = st.integers(0, 9).map(lambda k: k == 9)  # ~10 % of sensors dead / stale
    dead = np.array(draw(st.lists(rare, min_size=n, max_size=n)))
    stale = np.array(draw(st.lists(rare, min_size=n, max_size=n)))
    healthy = ~dead
    stamps = np.where(stale, -1.0, 0.0)
    roll, pitch = draw(angles)
    yaw = draw(st.floats(-math.pi, math.pi))
    R = rotation_zxy(np.array([roll, pitch, yaw]))
    ranges = np.where(dead & (np.arange(n) % 2 == 0), np.nan, ranges)  # dead may report NaN
    targets: tuple = ()
    if mode == "targets":
        tl = []
        for i, s in enumerate(SENSORS):
            if not np.isfinite(ranges[i]):
                tl.append(np.zeros((0, 4)))
                continue
            k = draw(st.integers(0, 3))
            rows = []
            for _ in range(k):
                off = np.array(draw(st.lists(st.floats(-0.4, 0.4), min_size=3, max_size=3)))
                u = np.asarray(s.boresight) + off
                rows.append([ranges[i] + draw(st.floats(0, 2)), *(u / np.linalg.norm(u))])
            tl.append(np.array(rows).reshape(-1, 4))
        targets = tuple(tl)
    return scan_like(mode, ranges, R, stamps, healthy, targets)


def scan_like(mode, ranges, R, stamps, healthy, targets=()):
    """A scan of ``mode`` on :data:`SENSORS` (``boolean``: detected where ``ranges`` is finite)."""
    kw = {"rotation": R, "stamps": stamps, "healthy": healthy}
    if mode == "boolean":
        return RadarScan.from_boolean(np.isfinite(ranges), SENSORS, **kw)
    if mode == "targets":
        return RadarScan.from_targets(targets, SENSORS, ranges=ranges, **kw)
    return RadarScan.from_ranges(ranges, SENSORS, **kw)


def hard_rows(scan):
    rd = read_scan(scan, CFG.d_safe, CFG.radius, CFG.a_brake, CFG.t_delay, CFG.stale_timeout)
    rows = BrakingCone(SENSORS, CFG.radius, *CFG.cone_samples).rows(rd, scan.rotation)
    A, ub = [rows.A], [rows.ub]
    if scan.mode == "targets":
        t = TargetCones(
            len(SENSORS),
            CFG.max_targets,
            CFG.target_angle_noise,
            CFG.radius,
            CFG.d_safe,
            CFG.a_brake,
            CFG.t_delay,
        )
        tr = t.rows(scan, rd.use_targets)
        A.append(tr.A)
        ub.append(tr.ub)
    return np.vstack(A), np.concatenate(ub)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scan=scans(), v=stick, backend=st.sampled_from(["osqp", "daqp"]))
def test_output_finite_in_box_and_safe(scan, v, backend):
    f = FILTERS[backend]
    res = f.filter(v, scan)
    out = res.velocity
    assert np.all(np.isfinite(out))
    assert np.all(np.abs(out) <= CFG.v_max + 1e-12)
    A, ub = hard_rows(scan)
    viol = float(np.max(A @ out - ub, initial=0.0))
    if res.status is not FilterStatus.FALLBACK_MIN_VIOLATION:
        assert viol <= 1e-4, (res.status, viol)
    assert viol == np.float64(viol)  # never NaN
    assert res.max_violation <= 1e-4 or res.status is FilterStatus.FALLBACK_MIN_VIOLATION


@settings(max_examples=100, deadline=None)
@given(
    v=st.lists(st.floats(-3, 3, allow_nan=False), min_size=3, max_size=3).map(np.array),
    angles=angles,
)
def test_open_space_passes_pilot_command(v, angles):
    """Nothing in range: a command into a covered direction passes unchanged; one into a
    blind direction is turned into the home sensor's pyramid (never sped up)."""
    n = len(SENSORS)
    R = rotation_zxy(np.array([angles[0], angles[1], 0.3]))
    r = np.full(n, np.inf)
    scan = RadarScan.from_ranges(r, SENSORS, rotation=R)
    speed = float(np.linalg.norm(v))
    # > 0: strictly inside some sensor's pyramid [m/s]
    depth = float((-(COVERAGE.normals @ (R.T @ v)).max(axis=1)).max())
    for f in FILTERS.values():
        f.reset()  # forget the attitudes (and smoothing) of earlier examples
        res = f.filter(v, scan)
        if depth > 1e-4:
            np.testing.assert_allclose(res.velocity, v, atol=1e-4)
            if np.max(np.abs(v)) < CFG.v_max - 1e-3 and speed > 1e-3:
                assert res.status is FilterStatus.NOMINAL
        else:
            out_body = R.T @ res.velocity
            inside = (COVERAGE.normals @ out_body <= 1e-4).all(axis=1).any()
            assert inside or np.linalg.norm(res.velocity) <= 1e-4
            assert np.linalg.norm(res.velocity) <= speed + 1e-4


@st.composite
def faulty_scans(draw):
    """A scan with in-flight faults: NaN / negative ranges on healthy sensors, stamps in
    the future or NaN, and more targets than the filter has slots for."""
    scan = draw(scans())
    n = len(SENSORS)
    ranges = np.array(scan.ranges, dtype=float)
    stamps = np.array(scan.stamps, dtype=float)
    kinds = draw(
        st.lists(
            st.sampled_from(["ok", "nan", "neg", "future", "nan_stamp"]), min_size=n, max_size=n
        )
    )
    for i, k in enumerate(kinds):
        if k == "nan" and scan.mode != "boolean":
            ranges[i] = np.nan
        elif k == "neg" and scan.mode != "boolean":
            ranges[i] = -0.5
        elif k == "future":
            stamps[i] = scan.t + 1.0
        elif k == "nan_stamp":
            stamps[i] = np.nan
    targets = scan.targets
    if scan.mode == "targets" and draw(st.booleans()):
        u = np.asarray(SENSORS[0].boresight)
        many = np.array([[1.5 + 0.2 * j, *u] for j in range(CFG.max_targets + 3)])
        targets = (many, *targets[1:])
        ranges[0] = 1.5
    if scan.mode == "boolean":  # scan_like detects where the range is finite
        ranges = np.where(scan.detected, 1.0, np.inf)
    return scan_like(scan.mode, ranges, scan.rotation, stamps, scan.healthy, targets)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    scan=faulty_scans(),
    v=stick,
    pos=st.lists(st.floats(0.5, 19.5), min_size=3, max_size=3).map(np.array),
    vel=st.lists(st.floats(-3, 3), min_size=3, max_size=3).map(np.array),
    task=st.sampled_from(["none", "hold", "wall"]),
    ticks=st.integers(1, 3),
)
def test_state_tasks_and_faults_give_finite_safe_commands(scan, v, pos, vel, task, ticks):
    """With a vehicle state (detection memory on), tasks and in-flight faults: never an
    exception, always finite, inside the box and meeting the scan's own braking rows."""
    f = SafetyFilter(FilterConfig(max_tasks=3))
    state = VehicleState(0.0, pos, vel, np.zeros(3), np.zeros(3))
    tasks = {
        "none": [],
        "hold": [HoldAltitude(float(pos[2]) + 1.0)],
        "wall": [WallDistance("right", 2.0)],
    }[task]
    for _ in range(ticks):  # repeated scans exercise the memory
        res = f.filter(v, scan, state, tasks)
    out = res.velocity
    assert np.all(np.isfinite(out)) and np.all(np.abs(out) <= CFG.v_max + 1e-12)
    A, ub = hard_rows(scan)
    viol = float(np.max(A @ out - ub, initial=0.0))
    if res.status is not FilterStatus.FALLBACK_MIN_VIOLATION:
        assert viol <= 1e-4, (res.status, viol)
    bad = {
        i for i in range(len(SENSORS)) if not np.isfinite(scan.stamps[i]) or scan.stamps[i] > scan.t
    }
    assert {SENSORS[i].name for i in bad} <= set(res.fault_sensors)


@pytest.mark.parametrize(
    "R",
    [np.zeros((3, 3)), 2.0 * np.eye(3), np.diag([1.0, 1.0, -1.0]), np.eye(3) + 1e-3],
    ids=["zero", "scaled", "mirror", "skewed"],
)
def test_a_rotation_that_is_not_a_rotation_raises(R):
    n = len(SENSORS)
    r = np.full(n, 2.0)
    scan = RadarScan(0.0, "range", SENSORS, R, np.ones(n, bool), r, np.zeros(n), np.ones(n, bool))
    with pytest.raises(InputError, match="rotation"):
        SafetyFilter().filter(np.array([3.0, 0.0, 0.0]), scan)


def test_nan_range_from_a_healthy_sensor_gives_a_safe_command_and_a_flag():
    n = len(SENSORS)
    r = np.full(n, np.inf)
    r[0] = np.nan
    scan = RadarScan.from_ranges(r, SENSORS)
    res = SafetyFilter().filter(np.array([3.0, 0.0, 0.0]), scan)
    assert np.isfinite(res.velocity).all() and res.velocity[0] <= 1e-4
    assert res.fault_sensors == ("s1",) and res.fault_reasons == ("bad range",)
