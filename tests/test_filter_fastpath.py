"""The precomputed hot path against the direct computation it replaces.

Tabulated braking rows vs :meth:`BrakingCone.directions`, dropped grid corners vs the full
grid (same polytope), rounded-up widening vs the exact cone, TTC, warm-started DAQP vs cold
solves, OSQP's skipped matrix updates, and the cheap scan checks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from safefly import FilterConfig, SafetyFilter
from safefly.braking_law import BrakingLaw
from safefly.constraints import BrakingCone, PyramidGrid, read_scan, sensor_frame, stopping_speed
from safefly.constraints.readings import SensorReadings
from safefly.errors import InputError, SolverError
from safefly.radar import RadarConfig, sensor_specs
from safefly.radar.scan import RadarScan
from safefly.solvers import DaqpSolver, OsqpSolver
from safefly.state import rotation_zxy

RADIUS = 0.3
#: The thesis ring (six 60° sectors, ±15°, 5 m) with 20° up/down pyramids.
SENSORS = sensor_specs(RadarConfig(up_down=True, up_down_half_angle=math.radians(20)))
N = len(SENSORS)


def readings_of(d: np.ndarray, stop: np.ndarray | None = None) -> SensorReadings:
    d = np.asarray(d, dtype=float)
    s = np.ones(len(d)) if stop is None else stop
    z = np.zeros(len(d), dtype=bool)
    return SensorReadings("range", d, d, s, z, z, z, ("",) * len(d), BrakingLaw())


def lp_max(A, ub, u, box=50.0):
    fin = np.isfinite(ub)
    res = linprog(-u, A_ub=A[fin], b_ub=ub[fin], bounds=[(-box, box)] * 3, method="highs")
    assert res.status == 0
    return -res.fun


@pytest.mark.parametrize("samples", [(2, 2), (3, 2), (3, 3), (4, 4), (5, 3), (7, 4), (6, 5)])
def test_dropped_corners_leave_the_polytope_unchanged(samples):
    """LP maxima along random directions agree between the reduced and the full grid."""
    rng = np.random.default_rng(sum(samples))
    R = rotation_zxy(np.array([0.2, -0.3, 1.1]))
    d = rng.uniform(1.4, 4.5, N)
    rd = readings_of(d, stopping_speed(d, 1.0, RADIUS, 2.5, 0.15))
    full = BrakingCone(SENSORS, RADIUS, *samples, reduce=False).rows(rd, R)
    red = BrakingCone(SENSORS, RADIUS, *samples).rows(rd, R)
    assert red.m <= full.m
    for _ in range(30):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        assert lp_max(red.A, red.ub, u) == pytest.approx(lp_max(full.A, full.ub, u), abs=1e-9)


def test_default_grid_row_count():
    g = PyramidGrid(5, 3)
    assert g.essential.sum() == 8  # 15 corners, 7 implied (boresight column, middle row)
    assert BrakingCone(SENSORS, RADIUS, 5, 3).m == 8 * N
    assert BrakingCone(SENSORS, RADIUS, 2, 2).m == 4 * N
    assert PyramidGrid(4, 4).essential.all()  # no corner of a 4x4 grid is implied


def test_widening_is_rounded_up_by_at_most_one_step():
    cone = BrakingCone(SENSORS, RADIUS, 5, 3)
    d = np.concatenate([[0.0, 0.1, RADIUS, 0.31], np.geomspace(0.4, 50, 400), [np.inf]])
    for chunk in np.array_split(d, len(d) // N):
        chunk = np.resize(chunk, N)
        exact = np.arcsin(np.minimum(RADIUS / np.maximum(chunk, 1e-12), 1.0))
        used = cone.widening(chunk)
        assert np.all(used >= exact - 1e-12)
        assert np.all(used <= exact + cone.widen_step + 1e-12)
    assert cone.widening(np.full(N, np.inf))[0] == 0.0


def test_tabulated_rows_equal_direct_computation_at_the_used_widening():
    rng = np.random.default_rng(5)
    cone = BrakingCone(SENSORS, RADIUS, 5, 3)
    for _ in range(20):
        R = rotation_zxy(rng.uniform(-0.6, 0.6, 3) * np.array([1, 1, 5]))
        d = rng.uniform(0.2, 6.0, N)
        d[rng.random(N) < 0.3] = np.inf
        stop = stopping_speed(d, 1.0, RADIUS, 2.5, 0.15)
        rows = cone.rows(readings_of(d, stop), R)
        used = cone.widening(d)
        d_used = np.where(used > 0, RADIUS / np.sin(np.maximum(used, 1e-300)), np.inf)
        dirs, factor = cone.directions(d_used, R)
        keep = cone.corner_index
        np.testing.assert_allclose(rows.A, dirs[:, keep].reshape(-1, 3), atol=1e-12)
        np.testing.assert_allclose(rows.ub, (stop[:, None] * factor[:, keep]).ravel(), rtol=1e-12)


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_filter_output_satisfies_the_exact_unrounded_cone(backend):
    """Whatever the rounding, the command obeys u·v ≤ v_stop for every u of the exact cone."""
    rng = np.random.default_rng(11)
    f = SafetyFilter(FilterConfig(backend=backend))
    cone = BrakingCone(SENSORS, RADIUS, 5, 3)
    for _ in range(15):
        R = rotation_zxy(np.array([*rng.uniform(-0.4, 0.4, 2), rng.uniform(-3, 3)]))
        d = rng.uniform(1.3, 5.0, N)
        d[rng.random(N) < 0.4] = np.inf
        scan = RadarScan.from_ranges(d, SENSORS, rotation=R)
        v = f.filter(rng.uniform(-3, 3, 3), scan).velocity
        s = stopping_speed(d, 1.0, RADIUS, 2.5, 0.15)
        for i in np.flatnonzero(np.isfinite(d)):
            widen = math.asin(RADIUS / d[i])
            ta = math.tan(cone.half_a[i] + widen)
            tb = math.tan(cone.half_b[i] + widen)
            F = R @ sensor_frame(SENSORS[i].boresight)
            for y, z in rng.uniform(-1, 1, (40, 2)):
                w = F @ np.array([1.0, ta * y, tb * z])
                assert w @ v / np.linalg.norm(w) <= s[i] + 2e-4


def test_ttc_uses_all_grid_corners_of_the_widened_cone():
    rng = np.random.default_rng(2)
    cfg = FilterConfig(backend="daqp")
    f = SafetyFilter(cfg)
    cone = BrakingCone(SENSORS, cfg.radius, *cfg.cone_samples)
    for _ in range(20):
        R = rotation_zxy(np.array([*rng.uniform(-0.4, 0.4, 2), rng.uniform(-3, 3)]))
        d = rng.uniform(0.5, 5.0, N)
        d[rng.random(N) < 0.5] = np.inf
        scan = RadarScan.from_ranges(d, SENSORS, rotation=R)
        vp = rng.uniform(-3, 3, 3)
        res = f.filter(vp, scan)
        used = cone.widening(d)
        d_used = np.where(used > 0, cfg.radius / np.sin(np.maximum(used, 1e-300)), np.inf)
        dirs, _ = cone.directions(d_used, R)  # all corners, world frame
        rate = (dirs @ vp).max(axis=1)
        clear = np.maximum(d - cfg.radius, 0.0)
        ok = np.isfinite(clear) & (rate > 1e-9)
        want = float((clear[ok] / rate[ok]).min()) if ok.any() else math.inf
        assert res.ttc == pytest.approx(want, rel=1e-9)


def _filter_like_qps(rng, k=40, m=20):
    """A drifting sequence of filter-like QPs (unit half-planes containing 0, speed box)."""
    A0 = rng.normal(size=(m, 3))
    for _ in range(k):
        A = A0 + 0.05 * rng.normal(size=A0.shape)
        A /= np.linalg.norm(A, axis=1, keepdims=True)
        ub = rng.uniform(0.0, 3.0, m)
        ub[rng.random(m) < 0.4] = np.inf
        A = np.vstack([A, np.eye(3)])
        lb = np.concatenate([np.full(m, -np.inf), np.full(3, -3.0)])
        ub = np.concatenate([ub, np.full(3, 3.0)])
        yield 2 * np.eye(3), -2 * rng.uniform(-4, 4, 3), A, lb, ub


def test_warm_started_daqp_equals_cold_solves():
    rng = np.random.default_rng(8)
    qps = list(_filter_like_qps(rng))
    warm = DaqpSolver()
    warm.setup(*qps[0], np.ones((3, 3), bool), np.ones(qps[0][2].shape, bool))
    for qp in qps:
        cold = DaqpSolver()
        cold.setup(*qp, np.ones((3, 3), bool), np.ones(qp[2].shape, bool))
        a, b = warm.solve(*qp), cold.solve(*qp)
        assert a.ok and b.ok
        np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    # infeasible data is reported, and the next solve after the failure is still exact
    P, q, A, lb, ub = qps[0]
    bad_lb = lb.copy()
    bad_lb[-3] = 4.0  # v_x >= 4 contradicts v_x <= 3 on the same row
    assert not warm.solve(P, q, A, bad_lb, ub).ok
    A2, ub2, lb2 = A.copy(), ub.copy(), lb.copy()
    A2[0], ub2[0], lb2[-3] = [1.0, 0.0, 0.0], 1.0, 2.5  # v_x <= 1 and v_x >= 2.5
    assert not warm.solve(P, q, A2, lb2, ub2).ok
    cold = DaqpSolver()
    cold.setup(P, q, A, lb, ub, np.ones((3, 3), bool), np.ones(A.shape, bool))
    np.testing.assert_allclose(warm.solve(P, q, A, lb, ub).x, cold.solve(P, q, A, lb, ub).x)


def test_warm_daqp_follows_equality_rows_cost_changes_and_bad_bounds():
    """Rows that become and stop being equalities, a changed cost, a NaN bound: the warm
    workspace answers as a fresh one; data of another shape is refused."""
    rng = np.random.default_rng(10)
    qps = list(_filter_like_qps(rng, k=20))
    warm = DaqpSolver()
    warm.setup(*qps[0], np.ones((3, 3), bool), np.ones(qps[0][2].shape, bool))
    for i, (P, q, A, lb, ub) in enumerate(qps):
        lb = lb.copy()
        if i % 3 == 1:
            lb[-2] = ub[-2] = 0.5  # v_y = 0.5: an equality row, gone again next time
        P = P * (1.0 + i % 2)
        cold = DaqpSolver()
        cold.setup(P, q, A, lb, ub, np.ones((3, 3), bool), np.ones(A.shape, bool))
        a, b = warm.solve(P, q, A, lb, ub), cold.solve(P, q, A, lb, ub)
        assert a.ok and b.ok
        np.testing.assert_allclose(a.x, b.x, atol=1e-9)
        if i % 5 == 4:
            nan_lb = lb.copy()
            nan_lb[0] = np.nan
            assert not warm.solve(P, q, A, nan_lb, ub).ok
    P, q, A, lb, ub = qps[0]
    with pytest.raises(SolverError, match="shapes changed"):
        warm.solve(P, q, A[:-1], lb[:-1], ub[:-1])


def test_osqp_sends_changed_matrices_and_skips_unchanged_ones():
    rng = np.random.default_rng(9)
    qps = list(_filter_like_qps(rng, k=12))
    s = OsqpSolver()
    s.setup(*qps[0], np.ones((3, 3), bool), np.ones(qps[0][2].shape, bool))
    ref = DaqpSolver()
    ref.setup(*qps[0], np.ones((3, 3), bool), np.ones(qps[0][2].shape, bool))
    for P, q, A, lb, ub in qps:
        for P_k in (P, 3.0 * P):  # a P change must reach the solver too
            for _ in range(2):  # the second solve re-sends nothing
                a, b = s.solve(P_k, q, A, lb, ub), ref.solve(P_k, q, A, lb, ub)
                assert a.ok and np.linalg.norm(a.x - b.x) < 1e-3


def test_cheap_scan_checks_still_name_the_problem():
    def scan(**kw):
        base = dict(
            t=0.0,
            mode="range",
            sensors=SENSORS,
            rotation=np.eye(3),
            detected=np.zeros(N, bool),
            ranges=np.full(N, np.inf),
            stamps=np.zeros(N),
            healthy=np.ones(N, bool),
        )
        base.update(kw)
        return RadarScan(**base)

    def rd(sc):
        return read_scan(sc, 1.0, RADIUS, 2.5, 0.15, 0.25)

    R = np.eye(3)
    R[1, 2] = np.inf
    with pytest.raises(InputError, match="rotation"):
        rd(scan(rotation=R))
    R[1, 2] = np.nan
    with pytest.raises(InputError, match="rotation"):
        rd(scan(rotation=R))
    # sensor content is never raised: it makes the sensor faulty, with a reason
    st = np.zeros(N)
    st[2] = np.nan
    out = rd(scan(stamps=st))
    assert out.fault.tolist() == [i == 2 for i in range(N)] and out.reasons[2] == "nan stamp"
    st[2], st[3] = np.inf, -np.inf  # a stamp in the future, and one infinitely old
    out = rd(scan(stamps=st))
    assert out.reasons[2] == "future stamp" and out.reasons[3] == "stale"
    r = np.full(N, np.nan)
    r[4] = -1.0  # boolean mode ignores ranges
    assert not rd(scan(mode="boolean", ranges=r)).fault.any()
    r = np.full(N, np.inf)
    r[1] = np.nan
    r[5] = -1.0
    out = rd(scan(ranges=r))
    assert out.reasons[1] == out.reasons[5] == "bad range"
    assert out.stop[1] == out.stop[5] == 0.0 and np.isinf(out.stop[0])
