"""SafetyFilter end to end on hand-built scans: geometry, statuses, fallbacks, faults, errors."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from safefly import FilterConfig, FilterResult, FilterStatus, SafetyFilter
from safefly.constraints import stopping_speed
from safefly.controller import Observation, PilotInput
from safefly.errors import ConfigError, InputError, SolverError
from safefly.solvers import DaqpSolver, QPSolution
from safefly.state import VehicleState
from safefly.tasks import HoldAltitude, WallDistance

#: (d_safe, radius, a_brake, t_delay) of the default config, for ``stopping_speed``.
_D = FilterConfig()
BRAKE = (_D.d_safe, _D.radius, _D.a_brake, _D.t_delay)


@pytest.mark.parametrize("backend", ["osqp", "daqp", "qpsolvers:quadprog"])
def test_open_space_passes_pilot_and_wall_limits_forward_speed(scan_of, backend):
    f = SafetyFilter(FilterConfig(backend=backend))
    res = f.filter(np.array([1.0, -0.5, 0.2]), scan_of())
    assert isinstance(res, FilterResult)
    np.testing.assert_allclose(res.velocity, [1.0, -0.5, 0.2], atol=1e-4)
    assert res.status is FilterStatus.NOMINAL and res.intervention < 1e-4
    f.reset()
    res = f.filter(np.array([3.0, 0.0, 0.0]), scan_of({"s1": 3.0}))
    v_stop = float(stopping_speed(3.0, *BRAKE))
    assert res.velocity[0] == pytest.approx(v_stop, abs=1e-3)
    assert res.status is FilterStatus.CONSTRAINED
    assert "s1" in res.active_sensors and "braking:s1" in res.active
    assert res.intervention == pytest.approx(3.0 - v_stop, abs=1e-3)


def test_filters_of_equal_arrays_share_their_read_only_geometry(scan_of, ring):
    """The braking tables and the coverage are built once per array: two filters of equal
    sensor sets (not the same objects) share them, a changed half-width gets its own, and
    what is shared cannot be written."""
    a, b = SafetyFilter(FilterConfig()), SafetyFilter(FilterConfig())
    a.filter(np.zeros(3), scan_of())
    b.filter(np.zeros(3), scan_of(sensors=tuple(dataclasses.replace(s) for s in ring)))
    assert b._layout.braking is a._layout.braking
    assert b._layout.coverage is a._layout.coverage
    wider = tuple(dataclasses.replace(s, half_width=s.half_width + 0.01) for s in ring)
    c = SafetyFilter(FilterConfig())
    c.filter(np.zeros(3), scan_of(sensors=wider))
    assert c._layout.braking is not a._layout.braking
    cone = a._layout.braking
    for arr in (cone.frames, cone.half_a, cone.half_b, cone.sensor_index, cone.corner_index):
        assert not arr.flags.writeable


def test_speed_box_clips_pilot(scan_of):
    res = SafetyFilter().filter(np.array([5.0, -4.0, 0.5]), scan_of())
    np.testing.assert_allclose(res.velocity, [3.0, -3.0, 0.5], atol=1e-4)
    assert "speed:x" in res.active and "speed:y" in res.active


def test_slide_along_wall_keeps_tangential_speed(scan_of):
    """A wall 2 m to the left: slow approach allowed, the slide along it survives."""
    r = np.full(8, np.inf)
    r[1] = r[2] = 2.0  # s2 (60°) and s3 (120°) see the wall on the left at its foot
    r[0] = r[3] = 4.0  # s1 / s4 see it obliquely (2 / sin 30°)
    res = SafetyFilter().filter(np.array([1.5, 2.0, 0.0]), scan_of(r))
    assert 0.05 < res.velocity[1] <= float(stopping_speed(2.0, *BRAKE)) + 1e-4
    # s2's cone (widened to ~21° off the nose) caps the slide near v_stop(2 m) ≈ 0.6 m/s
    assert res.velocity[0] > 0.3
    # at 1.2 m (inside d_safe + r) nothing may move left, moving right is free
    r[1] = r[2] = 1.2
    res = SafetyFilter().filter(np.array([0.0, 1.0, 0.0]), scan_of(r))
    assert res.velocity[1] <= 1e-4
    res = SafetyFilter().filter(np.array([0.0, -1.0, 0.0]), scan_of(r))
    assert res.velocity[1] == pytest.approx(-1.0, abs=1e-3)


def test_backing_away_from_close_obstacle_is_allowed(scan_of):
    res = SafetyFilter().filter(np.array([-2.0, 0.0, 0.0]), scan_of({"s1": 1.0}))
    np.testing.assert_allclose(res.velocity, [-2.0, 0.0, 0.0], atol=1e-4)
    res = SafetyFilter().filter(np.array([2.0, 0.0, 0.0]), scan_of({"s1": 1.0}))
    assert res.velocity[0] <= 1e-4


def test_floor_and_roof_rows(scan_of):
    r = np.full(8, np.inf)
    r[7] = 1.1  # floor 1.1 m below
    res = SafetyFilter().filter(np.array([0.0, 0.0, -1.0]), scan_of(r))
    assert res.velocity[2] >= -1e-4
    r = np.full(8, np.inf)
    r[6] = 2.5
    res = SafetyFilter().filter(np.array([0.0, 0.0, 3.0]), scan_of(r))
    assert res.velocity[2] == pytest.approx(float(stopping_speed(2.5, *BRAKE)), abs=1e-3)


def test_boolean_mode_blocks_detected_sector_only(scan_of):
    det = np.zeros(8, bool)
    det[0] = True
    res = SafetyFilter().filter(np.array([1.0, 1.0, 0.0]), scan_of(det, "boolean"))
    assert res.velocity[0] <= 1e-4
    # the blocked cone is ±(30° + asin(0.3/1.3)); a retreat 138° off the boresight is free
    res = SafetyFilter().filter(np.array([-1.0, 0.9, 0.0]), scan_of(det, "boolean"))
    np.testing.assert_allclose(res.velocity, [-1.0, 0.9, 0.0], atol=1e-4)


def test_dead_and_stale_sensor_flagged_and_blocked_but_can_move_away(scan_of):
    healthy = np.ones(8, bool)
    healthy[0] = False
    f = SafetyFilter()
    res = f.filter(np.array([1.0, 0.0, 0.0]), scan_of(healthy=healthy))
    assert res.sensor_fault and res.fault_sensors == ("s1",)
    assert res.velocity[0] <= 1e-4
    f.reset()
    res = f.filter(np.array([-1.0, 0.0, 0.0]), scan_of(healthy=healthy))
    assert res.velocity[0] == pytest.approx(-1.0, abs=1e-3)
    stamps = np.zeros(8)
    stamps[3] = -5.0
    res = SafetyFilter().filter(np.array([-1.0, 0.0, 0.0]), scan_of(stamps=stamps))
    assert res.fault_sensors == ("s4",) and res.velocity[0] >= -1e-4
    # the other directions stay free (PX4 blocks everything on stale data; we do not)
    res = SafetyFilter().filter(np.array([1.0, 0.5, 0.2]), scan_of(stamps=stamps))
    np.testing.assert_allclose(res.velocity, [1.0, 0.5, 0.2], atol=1e-4)


def test_targets_mode_limits_only_near_bearing(scan_of):
    tg = [np.zeros((0, 4)) for _ in range(8)]
    tg[0] = np.array([[2.0, 1.0, 0.0, 0.0]])
    r = np.full(8, np.inf)
    r[0] = 2.0
    f = SafetyFilter()
    res = f.filter(np.array([2.0, 0.0, 0.0]), scan_of(r, "targets", targets=tg))
    assert res.velocity[0] == pytest.approx(float(stopping_speed(2.0, *BRAKE)), abs=1e-3)
    assert "target:s1" in res.active
    # a target at a 75° bearing limits forward motion far less than a range reading of
    # the same sector (the target may only be near its bearing, not anywhere in 30°..90°)
    tg[0] = np.zeros((0, 4))
    tg[1] = np.array([[2.0, math.cos(1.31), math.sin(1.31), 0.0]])
    r = np.full(8, np.inf)
    r[1] = 2.0
    res_t = SafetyFilter().filter(np.array([3.0, 0.0, 0.0]), scan_of(r, "targets", targets=tg))
    res_r = SafetyFilter().filter(np.array([3.0, 0.0, 0.0]), scan_of(r))
    assert res_t.velocity[0] > res_r.velocity[0] + 0.5


def test_reachable_rows_soft_with_state(scan_of):
    st = VehicleState(0.0, np.zeros(3), np.array([0.0, 0, 0]), np.zeros(3), np.zeros(3))
    f = SafetyFilter(FilterConfig(a_max=4.0, dt=0.05))
    # a command that meets every hard row passes untouched: the stick step is the
    # reference filter's to shape, not the reachable-velocity rows'
    res = f.filter(np.array([2.0, 0, 0]), scan_of(), st)
    assert res.velocity.tolist() == [2.0, 0.0, 0.0] and res.levels == ()
    assert res.status is FilterStatus.NOMINAL
    # where a braking row binds, the soft rows shape the answer: a_max·dt from v_now
    res = f.filter(np.array([2.0, 0, 0]), scan_of({"s1": 1.6}), st)
    assert res.velocity[0] == pytest.approx(0.2, abs=5e-3)  # slack ~ 0
    assert res.status is FilterStatus.CONSTRAINED
    # moving fast toward a close wall: the reachable set conflicts with braking -> slack used
    st = VehicleState(0.0, np.zeros(3), np.array([2.5, 0, 0]), np.zeros(3), np.zeros(3))
    res = SafetyFilter().filter(np.array([2.5, 0, 0]), scan_of({"s1": 1.2}), st)
    assert res.velocity[0] <= 1e-4 and np.linalg.norm(res.slack) > 1.0


def test_ttc_and_override(scan_of):
    f = SafetyFilter(FilterConfig(t_safe=2.0))
    res = f.filter(np.array([2.0, 0, 0]), scan_of({"s1": 2.0}))
    assert res.ttc == pytest.approx((2.0 - 0.3) / 2.0, rel=1e-6)
    assert res.override and res.intervention > 0.4
    res = SafetyFilter().filter(np.array([0.2, 0, 0]), scan_of({"s1": 4.5}))
    assert res.ttc > 2.0 and not res.override
    assert SafetyFilter().filter(np.array([-1.0, 0, 0]), scan_of({"s1": 2.0})).ttc == math.inf


class FailingSolver:
    """Delegates to DAQP but fails the first ``n_fail`` solves."""

    def __init__(self, n_fail: int, garbage: bool = False) -> None:
        self.inner = DaqpSolver()
        self.name = "failing"
        self.n_fail, self.garbage = n_fail, garbage

    def setup(self, *args):
        self.inner.setup(*args)

    def solve(self, P, q, A, lb, ub):
        if self.n_fail > 0:
            self.n_fail -= 1
            x = np.full(len(q), 1e9 if self.garbage else np.nan)
            return QPSolution(x, self.garbage, "forced failure", 1.0)
        return self.inner.solve(P, q, A, lb, ub)


@pytest.mark.parametrize(
    ("n_fail", "expected"),
    [
        (1, FilterStatus.FALLBACK_NO_SOFT),
        (2, FilterStatus.FALLBACK_MIN_VIOLATION),
        (99, FilterStatus.FALLBACK_STOP),
    ],
)
@pytest.mark.parametrize("garbage", [False, True])
def test_fallback_layers_are_safe_and_named(scan_of, n_fail, expected, garbage):
    budget = {"n": n_fail}

    def factory():
        # the cascade solver fails first; the min-violation solver shares the budget
        s = FailingSolver(0, garbage)
        outer_solve = s.solve

        def solve(*a):
            if budget["n"] > 0:
                budget["n"] -= 1
                x = np.full(len(a[1]), 1e9 if garbage else np.nan)
                return QPSolution(x, garbage, "forced failure", 1.0)
            return outer_solve(*a)

        s.solve = solve
        return s

    f = SafetyFilter(solver_factory=factory)
    res = f.filter(np.array([3.0, 1.0, 0.0]), scan_of({"s1": 2.0}))
    assert res.status is expected
    assert np.all(np.isfinite(res.velocity)) and np.all(np.abs(res.velocity) <= 3.0)
    assert res.max_violation <= 1e-4
    assert res.velocity[0] <= float(stopping_speed(2.0, *BRAKE)) + 1e-4
    if expected is FilterStatus.FALLBACK_STOP:
        np.testing.assert_array_equal(res.velocity, 0.0)


def test_wall_distance_task_pulls_toward_set_clearance(scan_of):
    r = np.full(8, np.inf)
    r[4] = r[5] = 3.3  # wall on the right (-y), clearance 3.0 m
    task = WallDistance("right", 2.0, gain=0.5)
    res = SafetyFilter().filter(np.array([1.0, 0.0, 0.0]), scan_of(r), tasks=[task])
    assert [lv.name for lv in res.levels] == ["safety", "tasks", "pilot"]
    assert res.velocity[1] == pytest.approx(-0.5, abs=1e-3)  # n·v = k (d - d*) toward the wall
    assert res.velocity[0] == pytest.approx(1.0, abs=1e-3)
    # no wall in range: task inactive, and the pilot's command passes without a QP
    res = SafetyFilter().filter(np.array([1.0, 0.0, 0.0]), scan_of(), tasks=[task])
    assert res.levels == () and res.velocity.tolist() == [1.0, 0.0, 0.0]


def test_hold_altitude_task_needs_state(scan_of):
    st = VehicleState(
        0.0, np.array([1.0, 1, 5.0]), np.array([0.5, 0, 0.5]), np.zeros(3), np.zeros(3)
    )
    # a climb at 63°, between the sectors and the up cone: blind-zone rows off here
    res = SafetyFilter(FilterConfig(blind_zones=False)).filter(
        np.array([0.5, 0, 1.0]), scan_of(), st, tasks=[HoldAltitude(6.0, gain=0.5)]
    )
    assert res.velocity[2] == pytest.approx(0.5, abs=5e-3)
    with pytest.raises(InputError, match="state"):
        SafetyFilter().filter(np.zeros(3), scan_of(), None, tasks=[HoldAltitude(6.0)])


@pytest.mark.parametrize(
    "cmd", [np.zeros(2), np.array([np.nan, 0, 0]), np.array([np.inf, 0, 0]), "fast", None]
)
def test_bad_pilot_cmd(scan_of, cmd):
    with pytest.raises(InputError, match="pilot_cmd"):
        SafetyFilter().filter(cmd, scan_of())


def test_bad_scan_and_config():
    with pytest.raises(InputError, match="RadarScan"):
        SafetyFilter().filter(np.zeros(3), None)
    with pytest.raises(ConfigError, match="d_safe"):
        FilterConfig(d_safe=-1.0)
    with pytest.raises(ConfigError, match="bogus"):
        FilterConfig.from_mapping({"d_safe": 2.0, "bogus": 1})
    with pytest.raises(ConfigError, match="cone_samples"):
        FilterConfig.from_mapping({"cone_samples": [1, 3]})
    with pytest.raises(SolverError, match="nope"):
        SafetyFilter(FilterConfig(backend="nope"))
    cfg = FilterConfig.from_mapping(
        {"d_safe": 2.0, "weights": [1, 1, 2], "target_angle_noise_deg": 3}
    )
    assert cfg.d_safe == 2.0 and cfg.weights == (1.0, 1.0, 2.0)
    assert cfg.target_angle_noise == pytest.approx(math.radians(3))


def test_never_nan_with_degenerate_ranges(scan_of):
    r = np.full(8, np.inf)
    r[:6] = [0.0, 0.1, 0.3, 5.0, 0.29, 1e-9]
    res = SafetyFilter().filter(np.array([1.0, 1.0, 1.0]), scan_of(r))
    assert np.all(np.isfinite(res.velocity)) and res.max_violation <= 1e-4


def test_safety_controller_velocity_goal_and_wall_follow(scan_of):
    from safefly.filter.controller import SafetyController

    sc = SimpleNamespace(
        filter={"d_safe": 1.0}, radar=SimpleNamespace(mode="range"), quad="nonexistent"
    )
    ctl = SafetyController(sc)
    st = VehicleState(0.0, np.array([2.0, 2, 5]), np.zeros(3), np.zeros(3), np.zeros(3))
    obs = Observation(
        0.0, st, scan_of({"s1": 3.0}), PilotInput(velocity=np.array([3.0, 0, 0])), 0.05
    )
    cmd = ctl.update(obs)
    assert cmd.mode == "velocity" and cmd.target[0] <= float(stopping_speed(3.0, *BRAKE)) + 1e-3
    assert cmd.diagnostics.status in {"constrained", "nominal"} and cmd.diagnostics.solve_us > 0
    assert isinstance(cmd.diagnostics.override, bool)
    obs = Observation(0.0, st, scan_of(), PilotInput(goal=np.array([2.0, 2.0, 6.0])), 0.05)
    cmd = ctl.update(obs)
    assert cmd.target[2] > 0 and np.linalg.norm(cmd.target) <= 3.0 * math.sqrt(3) + 1e-6
    r = np.full(8, np.inf)
    r[4] = r[5] = 3.3
    pil = PilotInput(velocity=np.array([1.0, 0, 0]), wall_side="right", wall_distance=2.0)
    cmd = ctl.update(Observation(0.0, st, scan_of(r), pil, 0.05))
    assert cmd.target[1] < -0.1
    ctl.reset()
    cmd = ctl.update(Observation(0.0, st, None, PilotInput(velocity=np.array([1.0, 0, 0])), 0.05))
    np.testing.assert_array_equal(cmd.target, 0.0)
    with pytest.raises(ConfigError, match="bogus"):
        SafetyController(
            SimpleNamespace(filter={"bogus": 1}, radar=SimpleNamespace(mode="range"), quad=None)
        )
    # sub-tables such as [filter.reactive] configure other algorithms and are ignored here
    other = {"d_safe": 1.5, "reactive": {"algorithm": 2}, "hybrid": {}}
    ctl = SafetyController(SimpleNamespace(filter=other, radar=None, quad=None))
    assert ctl.config.d_safe == 1.5


def test_warm_up_runs_every_kernel_of_the_tick_in_a_fresh_process() -> None:
    """A fresh process that calls warm_up has a compiled specialisation of each kernel
    the tick uses (numba lists one only once the function ran in this process); with
    ``t_lag`` the lag's kernel too."""
    import subprocess
    import sys

    code = (
        "from safefly.filter.core import SafetyFilter, _hard_margins\n"
        "from safefly.constraints.base import _write_one_sided\n"
        "from safefly.braking_law import stop_speed\n"
        "from safefly.constraints.coverage import _fill\n"
        "from safefly.constraints.targets import _fill_point_rows, _nearest_targets, _target_rows\n"
        "from safefly.constraints.braking import _fill_rows, _lag_rows, _time_to_collision\n"
        "from safefly.constraints.readings import _effective, _judge_sensors, _plausible_targets\n"
        "from safefly.radar.persistence import _nearest, _update\n"
        "from safefly.solvers.daqp_backend import _clip_bounds, _differs\n"
        "from safefly import FilterConfig\n"
        "f = SafetyFilter(FilterConfig(t_lag=0.25))\n"
        "kernels = (stop_speed, _fill, _fill_point_rows, _update, _nearest, _nearest_targets,\n"
        "           _target_rows, _fill_rows, _time_to_collision, _plausible_targets,\n"
        "           _judge_sensors, _effective, _hard_margins, _write_one_sided, _clip_bounds,\n"
        "           _differs, _lag_rows)\n"
        "assert not any(k.signatures for k in kernels)\n"
        "f.warm_up()\n"
        "print(*[len(k.signatures) for k in kernels])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["1"] * 17, out.stdout
