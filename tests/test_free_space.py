"""Free-space memory: boolean scans → conservative range bounds, and the closed loop."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safefly.algorithms import make_controller
from safefly.controller import Observation, PilotInput
from safefly.errors import ConfigError, InputError
from safefly.filter import FilterConfig, SafetyFilter
from safefly.filter.controller import SafetyController
from safefly.hybrid import HybridController
from safefly.radar import RadarArray, RadarConfig, RadarFaults
from safefly.radar.free_space import FreeSpaceConfig, FreeSpaceMemory
from safefly.radar.geometry import build_pyramids
from safefly.scenarios import load_scenario, simulate
from safefly.sim import metrics
from safefly.state import VehicleState, rotation_zxy
from safefly.world import Box, Cylinder, Tank, World

TANK = (12.0, 12.0, 8.0)


def radar_pair(world: World, up_down: bool = False, faults: RadarFaults | None = None):
    f = RadarFaults() if faults is None else faults
    cfg = RadarConfig(mode="boolean", up_down=up_down)
    return (
        RadarArray(cfg, f, world),
        RadarArray(dataclasses.replace(cfg, mode="range"), f, world),
    )


def rot(roll: float, pitch: float, yaw: float) -> np.ndarray:
    return rotation_zxy(np.array([roll, pitch, yaw]))


# ---------------------------------------------------------------- rigour (property)
obstacle = st.one_of(
    st.tuples(
        st.just("cyl"),
        st.floats(1.0, 11.0),
        st.floats(1.0, 11.0),
        st.floats(0.05, 1.2),
    ),
    st.tuples(
        st.just("box"),
        st.floats(1.0, 10.0),
        st.floats(1.0, 10.0),
        st.floats(0.0, 6.0),
        st.floats(0.2, 2.0),
    ),
)
step = st.tuples(
    st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(-0.3, 0.3), st.floats(-0.6, 0.6)
)


def build_world(spec: list[tuple]) -> World:
    obs = []
    for o in spec:
        if o[0] == "cyl":
            obs.append(Cylinder((o[1], o[2]), o[3], (0.0, TANK[2])))
        else:
            lo = np.array([o[1], o[2], o[3]])
            obs.append(Box(tuple(lo), tuple(lo + o[4])))
    return World(Tank(TANK), tuple(obs))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    spec=st.lists(obstacle, min_size=1, max_size=4),
    start=st.tuples(st.floats(0.5, 11.5), st.floats(0.5, 11.5), st.floats(0.5, 7.5)),
    steps=st.lists(step, min_size=2, max_size=10),
    up_down=st.booleans(),
    tilt=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)),
)
def test_derived_bound_never_exceeds_true_range(spec, start, steps, up_down, tilt):
    world = build_world(spec)
    boolean, ranging = radar_pair(world, up_down)
    mem = FreeSpaceMemory(TANK, FreeSpaceConfig(cell=0.25, ttl=5.0))
    p = np.array(start)
    yaw = 0.0
    for k, (dx, dy, dz, dyaw) in enumerate(steps):
        p = np.clip(p + np.array([dx, dy, dz]), 0.05, np.array(TANK) - 0.05)
        yaw += dyaw
        R = rot(tilt[0], tilt[1], yaw)
        t = 0.05 * k
        out = mem.update(boolean.scan(t, p, R), p)
        true = ranging.scan(t, p, R).ranges
        det = np.isfinite(true)
        assert np.array_equal(out.derived, det)
        assert np.all(out.bounds[det] >= 0.0)
        assert np.all(out.bounds[det] <= true[det] + 1e-9), (out.bounds, true)
        assert np.all(np.isinf(out.bounds[~det])) and np.all(np.isinf(out.scan.ranges[~det]))
        assert out.scan.mode == "range"
        np.testing.assert_array_equal(out.scan.ranges[det], out.bounds[det])  # floor = 0
    # no cell marked free (at the last time) holds a point of an obstacle or the outside
    cells = np.argwhere(mem.free_until() >= t)
    if len(cells):
        corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        pts = (cells[:, None, :] + np.vstack([corners, [[0.5, 0.5, 0.5]]])[None]) * 0.25
        assert np.all(world.distance(pts.reshape(-1, 3)) >= -1e-9)


def brute_force_inside(mem: FreeSpaceMemory, p: np.ndarray, R: np.ndarray, sensors, tol: float):
    """Cells (flat indices) whose 8 corners lie in some sensor's FOV (margin ``tol`` [m])."""
    cell = mem.config.cell
    pyr = build_pyramids(sensors)
    lo = np.maximum(np.floor((p - 5.5) / cell).astype(int), 0)
    hi = np.minimum(np.floor((p + 5.5) / cell).astype(int), np.array(mem.shape) - 1)
    grid = np.stack(
        np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)], indexing="ij"),
        -1,
    ).reshape(-1, 3)
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    pts = (grid[:, None, :] + corners[None]) * cell - p  # (M, 8, 3) relative, world
    body = pts @ R  # world -> body
    ok_any = np.zeros(len(grid), dtype=bool)
    for s, spec in enumerate(sensors):
        side = np.einsum("mkc,jc->mkj", body, pyr.normals[s])
        ok = np.all(side <= tol, axis=(1, 2))
        ok &= np.all(np.linalg.norm(pts, axis=2) <= spec.max_range + tol, axis=1)
        ok_any |= ok
    return set(np.ravel_multi_index(tuple(grid[ok_any].T), mem.shape).tolist())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_marked_cells_are_exactly_those_inside_an_empty_fov(seed):
    rng = np.random.default_rng(seed)
    box = (14.0, 14.0, 14.0)
    world = World(Tank(box), ())
    boolean = RadarArray(RadarConfig(mode="boolean", up_down=True), RadarFaults(), world)
    p = np.array([7.0, 7.0, 7.0]) + rng.uniform(-0.5, 0.5, 3)
    R = rot(*rng.uniform(-0.25, 0.25, 2), rng.uniform(-np.pi, np.pi))
    mem = FreeSpaceMemory(box)
    scan = boolean.scan(0.0, p, R)
    assert not scan.detected.any()  # every wall beyond 5 m: all eight sensors mark
    mem.update(scan, p)
    marked = set(np.flatnonzero(np.isfinite(mem.free_until().ravel())).tolist())
    strict = brute_force_inside(mem, p, R, scan.sensors, -1e-7)
    loose = brute_force_inside(mem, p, R, scan.sensors, 1e-7)
    assert strict <= marked <= loose
    assert len(marked) > 5000


def test_bound_tracks_an_approached_cylinder():
    """Flying at a valve, the bound lags the truth by less than a cell diagonal within 4 m."""
    world = World(Tank((30.0, 30.0, 20.0)), (Cylinder((15.0, 16.0), 1.0, (0.0, 20.0)),))
    boolean, ranging = radar_pair(world)
    mem = FreeSpaceMemory((30.0, 30.0, 20.0))
    R = rot(0.0, 0.0, math.pi / 2)
    gaps = []
    for k in range(80):
        p = np.array([15.0, 5.0 + 0.1 * k, 10.0])
        out = mem.update(boolean.scan(0.05 * k, p, R), p)
        true = ranging.scan(0.05 * k, p, R).ranges[0]
        if np.isfinite(true):
            assert out.bounds[0] <= true + 1e-9
        if true <= 4.0:
            gaps.append(true - out.bounds[0])
    assert len(gaps) > 15
    assert max(gaps) < math.sqrt(3.0) * 0.25, gaps


# ---------------------------------------------------------------- faults, ttl, floor
def test_unhealthy_and_stale_sensors_never_mark_free():
    world = World(Tank((30.0, 30.0, 20.0)), ())
    faults = RadarFaults(dead=(0,), stale=(1,), stale_after=0.0)
    boolean = RadarArray(RadarConfig(mode="boolean"), faults, world)
    mem = FreeSpaceMemory((30.0, 30.0, 20.0), FreeSpaceConfig(floor=1.3))
    p, R = np.array([15.0, 15.0, 10.0]), rot(0.0, 0.0, 0.0)
    boolean.scan(0.0, p, R)  # sensor 1 freezes at t = 0
    out = mem.update(boolean.scan(1.0, p, R), p)
    along = [p + 3.0 * np.asarray(s.boresight) for s in out.scan.sensors]
    free = mem.is_free(np.array(along), 1.0)
    assert not free[0] and not free[1]  # dead, stale
    assert free[2:].all()
    assert math.isnan(out.bounds[0]) and math.isnan(out.scan.ranges[0])
    assert out.bounds[1] == 0.0 and out.scan.ranges[1] == pytest.approx(1.3)
    assert not out.derived[:2].any()


def test_only_readings_at_the_scan_pose_mark_and_time_going_back_forgets():
    world = World(Tank((30.0, 30.0, 20.0)), ())
    boolean = RadarArray(RadarConfig(mode="boolean"), RadarFaults(), world)
    p, R = np.array([15.0, 15.0, 10.0]), rot(0.0, 0.0, 0.0)
    scan = boolean.scan(1.0, p, R)
    ahead = np.array([p + 3.0 * np.asarray(s.boresight) for s in scan.sensors])
    late = dataclasses.replace(scan, stamps=np.full(scan.n, 0.9))  # 0.1 s old: fresh
    mem = FreeSpaceMemory((30.0, 30.0, 20.0))
    out = mem.update(late, p)
    assert out.marked == 0 and not mem.is_free(ahead, 1.0).any()
    assert np.isinf(out.bounds).all()  # still fresh: nothing detected means inf
    mem = FreeSpaceMemory((30.0, 30.0, 20.0), FreeSpaceConfig(mark_age=0.2))
    assert mem.update(late, p).marked > 0 and mem.is_free(ahead, 1.0).all()
    mem.update(boolean.scan(0.5, p, R), p)  # earlier than the last scan: a new run
    assert mem.is_free(ahead, 0.5).all()  # re-marked by this scan alone ...
    assert np.nanmax(mem.free_until()) == pytest.approx(0.5 + mem.config.ttl)  # ... only


def test_ttl_forgets_and_bound_falls_back_to_floor():
    world = World(Tank((30.0, 30.0, 20.0)), (Cylinder((15.0, 21.0), 1.0, (0.0, 20.0)),))
    boolean, ranging = radar_pair(world)
    mem = FreeSpaceMemory((30.0, 30.0, 20.0), FreeSpaceConfig(ttl=1.0, floor=1.3))
    R = rot(0.0, 0.0, math.pi / 2)
    p_far, p_near = np.array([15.0, 12.5, 10.0]), np.array([15.0, 15.2, 10.0])
    mem.update(boolean.scan(0.0, p_far, R), p_far)  # nothing within 5 m: all marked
    probe = np.array([[15.0, 16.0, 10.0]])
    assert mem.is_free(probe, 0.9)[0]
    out = mem.update(boolean.scan(0.9, p_near, R), p_near)
    true = ranging.scan(0.9, p_near, R).ranges[0]
    # the free cells seen from 2.7 m back (up to y ≈ 17.5 - a cell) still count
    assert 1.5 < out.bounds[0] <= true
    assert not mem.is_free(probe, 1.5)[0]
    out = mem.update(boolean.scan(1.5, p_near, R), p_near)
    assert out.bounds[0] < 0.5 and out.scan.ranges[0] == pytest.approx(1.3)
    mem.reset()
    assert not np.isfinite(mem.free_until()).any()


def test_first_scan_degrades_to_boolean_worst_case():
    world = World(Tank((30.0, 30.0, 20.0)), (Cylinder((15.0, 18.0), 1.0, (0.0, 20.0)),))
    boolean, _ = radar_pair(world)
    mem = FreeSpaceMemory((30.0, 30.0, 20.0), FreeSpaceConfig(floor=1.3))
    p, R = np.array([15.0, 14.0, 10.0]), rot(0.0, 0.0, math.pi / 2)
    out = mem.update(boolean.scan(0.0, p, R), p)
    assert out.derived[0] and out.bounds[0] < 0.3
    assert out.scan.ranges[0] == pytest.approx(1.3)


# ---------------------------------------------------------------- bad input / config
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"cell": 0.0}, "cell"),
        ({"cell": 5.0}, "cell"),
        ({"ttl": -1.0}, "ttl"),
        ({"stale_timeout": 0.0}, "stale_timeout"),
        ({"floor": math.nan}, "floor"),
        ({"floor": -0.1}, "floor"),
        ({"mark_age": -0.1}, "mark_age"),
        ({"ttl": True}, "ttl"),
    ],
)
def test_bad_config_raises_naming_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        FreeSpaceConfig(**kwargs)


def test_bad_extent_and_input_raise():
    with pytest.raises(ConfigError, match="extent"):
        FreeSpaceMemory((10.0, -1.0, 5.0))
    with pytest.raises(ConfigError, match="extent"):
        FreeSpaceMemory((10.0, 5.0))
    with pytest.raises(ConfigError, match="config"):
        FreeSpaceMemory((10.0, 10.0, 10.0), config={"cell": 0.2})  # type: ignore[arg-type]
    world = World(Tank((20.0, 20.0, 20.0)), ())
    boolean, ranging = radar_pair(world)
    mem = FreeSpaceMemory((20.0, 20.0, 20.0))
    p, R = np.array([10.0, 10.0, 10.0]), np.eye(3)
    with pytest.raises(InputError, match="boolean"):
        mem.update(ranging.scan(0.0, p, R), p)
    with pytest.raises(InputError, match="position"):
        mem.update(boolean.scan(0.0, p, R), np.array([1.0, np.nan, 2.0]))
    with pytest.raises(InputError, match="RadarScan"):
        mem.update("scan", p)  # type: ignore[arg-type]
    bad = dataclasses.replace(boolean.scan(0.0, p, R), rotation=np.full((3, 3), np.inf))
    with pytest.raises(InputError, match="rotation"):
        mem.update(bad, p)
    with pytest.raises(ConfigError, match="boolean_memory"):
        FilterConfig(boolean_memory="yes")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="boolean_memory"):
        FilterConfig.from_mapping({"boolean_memory": 1})


def test_safety_filter_ignores_the_switch():
    world = World(Tank((20.0, 20.0, 20.0)), (Cylinder((10.0, 13.0), 1.0, (0.0, 20.0)),))
    boolean, _ = radar_pair(world)
    p = np.array([10.0, 10.0, 10.0])
    scan = boolean.scan(0.0, p, rot(0.0, 0.0, math.pi / 2))
    state = VehicleState.from_vector(0.0, np.r_[p, np.zeros(9)])
    v = np.array([0.3, 2.0, 0.0])
    a = SafetyFilter(FilterConfig(boolean_memory=True)).filter(v, scan, state)
    b = SafetyFilter(FilterConfig(boolean_memory=False)).filter(v, scan, state)
    np.testing.assert_array_equal(a.velocity, b.velocity)


# ---------------------------------------------------------------- closed loop
def with_memory(sc, on: bool):
    return dataclasses.replace(sc, filter={**dict(sc.filter), "boolean_memory": on})


@pytest.mark.parametrize("name", ["thesis-reactive-1", "thesis-reactive-2"])
def test_reactive_scenarios_reach_goal_with_boolean_radar(name):
    sc = load_scenario(name)
    assert sc.radar.mode == "boolean"
    ctrl = make_controller("safefly", sc)
    assert isinstance(ctrl, HybridController)
    # 40 s = 4 x the thesis' 10.05 s, the run length of benchmarks/thesis_table.py
    log = simulate(sc, controller=ctrl, duration=40.0)
    m = metrics(log, sc)
    assert not m["collided"]
    assert m["time_to_goal"] is not None, m
    assert m["min_clearance"] >= sc.d_safe - 0.05
    assert ctrl.memory is not None and np.isfinite(ctrl.memory.free_until()).any()
    ctrl.reset()
    assert not np.isfinite(ctrl.memory.free_until()).any()


@pytest.mark.parametrize("name", ["thesis-reactive-1", "thesis-reactive-2"])
def test_without_memory_the_drone_still_stops_safely(name):
    sc = with_memory(load_scenario(name), False)
    log = simulate(sc, "safefly", duration=12.0)
    m = metrics(log, sc)
    assert not m["collided"] and m["time_to_goal"] is None
    assert m["min_clearance"] >= sc.d_safe - 0.05


def test_stick_pilot_at_wall_with_boolean_radar_stops_at_d_safe():
    sc = load_scenario("filter-wall")
    sc = dataclasses.replace(sc, radar=dataclasses.replace(sc.radar, mode="boolean"))
    ctrl = SafetyController(sc)
    log = simulate(sc, controller=ctrl, duration=9.0)
    m = metrics(log, sc)
    assert ctrl.memory is not None  # the boolean scans went through the memory
    assert not m["collided"]
    assert m["min_clearance"] >= sc.d_safe - 0.05
    # it does approach the wall: without the memory it stops 2.76 m from it, ~5 m range
    wall_gap = sc.world.tank.size[1] - log.position[:, 1].max() - log.radius
    assert wall_gap < 2.2, wall_gap
    p_end = log.position[-1]
    state = VehicleState.from_vector(9.0, np.r_[p_end, np.zeros(9)])
    radar = RadarArray(sc.radar, RadarFaults(), sc.world)
    scan = radar.scan(9.0, p_end, state.rotation)
    cmd = ctrl.update(Observation(9.0, state, scan, PilotInput(velocity=np.zeros(3)), 0.05))
    assert cmd.diagnostics.derived_ranges and cmd.diagnostics.memory_us > 0.0
