"""Property tests: any scan, any stick → finite, in the box, every hard row satisfied."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safefly import FilterConfig, FilterStatus, SafetyFilter
from safefly.constraints import BrakingCone, TargetCones, read_scan
from safefly.constraints.coverage import Coverage
from safefly.model.state import rotation_zxy
from safefly.radar import RadarConfig, sensor_specs
from safefly.radar.scan import RadarScan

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
    detected = np.isfinite(ranges)
    if mode == "boolean":
        ranges = np.full(n, np.nan)
    elif mode == "targets":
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
    return RadarScan(0.0, mode, SENSORS, R, detected, ranges, stamps, healthy, targets)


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
    scan = RadarScan(0.0, "range", SENSORS, R, np.zeros(n, bool), r, np.zeros(n), np.ones(n, bool))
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
