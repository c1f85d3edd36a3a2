"""Global NSB-as-HQP, local radar map, re-planner and the hybrid controller."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safefly.algorithms import make_controller
from safefly.errors import ConfigError, InputError
from safefly.filter.controller import SafetyController
from safefly.hybrid import (
    GlobalHQP,
    GlobalHQPConfig,
    GridPlanner,
    HybridController,
    LocalMap,
    LocalMapConfig,
    PlannerConfig,
    approach_limit,
)
from safefly.hybrid.global_hqp import point_approach_limit
from safefly.hybrid.local_map import mask_known
from safefly.radar import RadarArray, RadarConfig, RadarFaults
from safefly.scenarios import load_scenario, simulate
from safefly.sim import metrics
from safefly.state import rotation_zxy
from safefly.world import Cylinder, Segment, Tank, World

THESIS_TUNED_NSB_S = 37.35  # thesis §5.3.2, Table 6.1 (task activation, R_thresh 3)


def valve_world(known: bool = True) -> World:
    return World(Tank((20.0, 20.0, 20.0)), (Cylinder((10.0, 10.0), 1.0, (0.0, 20.0), known),))


# ---------------------------------------------------------------- approach limit
def test_approach_limit_is_exact_braking_root_and_linear_cap():
    cfg = GlobalHQPConfig(d_safe=1.0, a_brake=1.5, t_delay=1.0, k_clear=10.0)
    c = np.array([1.5, 3.0, 6.0])
    v = approach_limit(c, cfg)
    s = c - cfg.d_safe
    # with a large linear cap the braking root binds: v·t + v²/(2a) = s
    np.testing.assert_allclose(v * cfg.t_delay + v**2 / (2 * cfg.a_brake), s, rtol=1e-12)
    cfg2 = dataclasses.replace(cfg, k_clear=0.4)
    np.testing.assert_allclose(approach_limit(np.array([1.2]), cfg2), [0.4 * 0.2], rtol=1e-12)
    # inside the margin: back off, saturated at recover_speed
    np.testing.assert_allclose(approach_limit(np.array([0.9, -5.0]), cfg2), [-0.04, -0.5])
    assert approach_limit(np.array([1.0]), cfg2)[0] == 0.0


def test_point_rows_use_the_filter_braking_root_without_linear_cap():
    cfg = GlobalHQPConfig(d_safe=1.0, k_clear=0.4, point_a_brake=3.0, point_t_delay=1.0)
    c = np.array([1.05, 1.5, 2.0, 4.0])
    v = point_approach_limit(c, cfg)
    s = c - cfg.d_safe
    # exactly the stopping root v·t + v²/(2a) = s of the filter's model ...
    np.testing.assert_allclose(v * 1.0 + v**2 / (2 * 3.0), s, rtol=1e-12)
    # ... which at 1.5 m clearance allows ≈ 0.44 m/s of approach, not k_c·s = 0.2
    assert v[1] == pytest.approx(3.0 * (np.sqrt(1.0 + 2.0 * 0.5 / 3.0) - 1.0), rel=1e-12)
    assert np.all(v > approach_limit(c, cfg))
    # inside the margin points back off like map rows; at the margin no approach
    np.testing.assert_allclose(point_approach_limit(np.array([0.9, -5.0]), cfg), [-0.04, -0.5])
    assert point_approach_limit(np.array([1.0]), cfg)[0] == 0.0


def test_point_row_limits_only_the_approach_and_map_rows_keep_their_cap():
    hqp = GlobalHQP(valve_world(known=False))  # no obstacle row: only faces and points
    cfg = hqp.config
    p = np.array([10.0, 5.0, 10.0])
    # a point 1.8 m ahead (clearance 1.5): the approach is cut to the braking root
    ahead = np.array([[11.8, 5.0, 10.0]])
    step = hqp.solve(p, np.array([3.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0]), points=ahead)
    limit = point_approach_limit(np.array([1.5]), cfg)[0]
    assert step.velocity[0] == pytest.approx(limit, abs=2e-3)
    assert step.binding == ("point0",)
    # the same point abeam: a 3 m/s pass along it is not slowed at all
    abeam = np.array([[10.0, 6.8, 10.0]])
    v_goal = np.array([3.0, 0.0, 0.0])
    step = hqp.solve(p, v_goal, v_goal, points=abeam)
    np.testing.assert_allclose(step.velocity, v_goal, atol=1e-4)
    # a mapped cylinder at the same clearance keeps the gentler map law (k_c cap)
    known = GlobalHQP(World(Tank((20.0, 20.0, 20.0)), (Cylinder((12.8, 5.0), 1.0, (0, 20)),)))
    step = known.solve(p, v_goal, v_goal)
    assert step.velocity[0] == pytest.approx(approach_limit(np.array([1.5]), cfg)[0], abs=2e-3)


def test_config_rejects_bad_values():
    with pytest.raises(ConfigError, match="a_brake"):
        GlobalHQPConfig(a_brake=0.0)
    with pytest.raises(ConfigError, match="n_points"):
        GlobalHQPConfig(n_points=-1)
    with pytest.raises(ConfigError, match="point_a_brake"):
        GlobalHQPConfig(point_a_brake=-3.0)
    with pytest.raises(ConfigError, match="point_t_delay"):
        GlobalHQPConfig(point_t_delay=float("nan"))
    with pytest.raises(ConfigError, match="backend"):
        GlobalHQP(valve_world(), GlobalHQPConfig(backend="nope"))
    with pytest.raises(ConfigError, match="climb_cost"):
        PlannerConfig(climb_cost=0.0)
    with pytest.raises(ConfigError, match="arc_points"):
        LocalMapConfig(arc_points=0)
    with pytest.raises(ConfigError, match="range_confirm"):
        LocalMapConfig(range_confirm=0)
    with pytest.raises(ConfigError, match="keyframes"):
        LocalMapConfig(keyframes=-1)


# ---------------------------------------------------------------- global HQP
def test_free_space_returns_goal_velocity():
    hqp = GlobalHQP(valve_world())
    v_goal = np.array([0.5, -0.7, 0.2])
    step = hqp.solve(np.array([5.0, 15.0, 10.0]), v_goal, v_goal)
    np.testing.assert_allclose(step.velocity, v_goal, atol=1e-4)
    assert step.status == "free" and step.binding == ()


def test_normals_match_finite_differences_of_clearance():
    hqp = GlobalHQP(valve_world())
    p = np.array([12.1, 11.3, 7.0])
    c, n = hqp.clearances(p)
    # the cylinder row: analytic normal is radial in xy
    radial = np.array([2.1, 1.3, 0.0]) / np.hypot(2.1, 1.3)
    np.testing.assert_allclose(n[6], radial, atol=1e-6)
    np.testing.assert_allclose(c[6], np.hypot(2.1, 1.3) - 1.0 - 0.3, atol=1e-9)
    # every row: c(p + h n) - c(p) ≈ h (normal = gradient of clearance)
    h = 1e-5
    for i in range(7):
        c2, _ = hqp.clearances(p + h * n[i])
        assert abs((c2[i] - c[i]) / h - 1.0) < 1e-4


def test_point_rows_are_the_nearest_points_nearest_first():
    """The point slots hold the ``n_points`` nearest local points in order of distance
    (``np.argsort``'s, also among equal distances), with away-normals; unused slots stay
    free."""
    hqp = GlobalHQP(valve_world())
    k, r = hqp.config.n_points, hqp.config.radius
    p = np.array([5.0, 15.0, 10.0])
    rng = np.random.default_rng(5)
    q = p + rng.normal(size=(3 * k, 3)) * 2.0
    u = q[3 : 3 + k] - p
    q[3 : 3 + k] = p + 1.5 * u / np.linalg.norm(u, axis=1)[:, None]  # (nearly) equal distances
    c, n = hqp.clearances(p, q)
    dist = np.linalg.norm(p - q, axis=1)
    order = np.argsort(dist)[:k]
    j0 = 6 + hqp.n_obs
    np.testing.assert_allclose(c[j0:], dist[order] - r, rtol=0, atol=1e-12)
    np.testing.assert_allclose(n[j0:], (p - q[order]) / dist[order, None], rtol=0, atol=1e-12)
    c_few, _ = hqp.clearances(p, q[:1])
    assert c_few[j0] == pytest.approx(dist[0] - r) and np.isinf(c_few[j0 + 1 :]).all()


@pytest.mark.parametrize("backend", ["osqp", "daqp"])
def test_set_task_binds_only_the_normal_and_slides(backend):
    hqp = GlobalHQP(valve_world(), GlobalHQPConfig(backend=backend))
    # drone 1.0 m clear of the cylinder surface along -x, goal velocity into it and along y
    p = np.array([10.0 - 1.0 - 0.3 - 1.0, 10.0, 10.0])
    v_goal = np.array([1.0, 0.8, 0.0])
    step = hqp.solve(p, np.array([0.0, 0.8, 0.0]), v_goal)
    assert step.binding == ("obstacle0",)
    assert step.velocity[0] <= 1e-3  # no approach at the margin (v_ok(d_safe) = 0)
    assert step.velocity[1] == pytest.approx(0.8, abs=2e-3)  # tangential part kept: no lock


def test_inside_margin_backs_off_and_corner_is_relaxed():
    hqp = GlobalHQP(World(Tank((20.0, 20.0, 20.0))))
    step = hqp.solve(np.array([0.8, 10.0, 10.0]), np.zeros(3), np.zeros(3))
    assert step.velocity[0] > 0.05  # pushed away from the x=0 wall
    assert step.min_clearance == pytest.approx(0.5)


def test_points_become_rows_and_floor_can_be_ignored():
    hqp = GlobalHQP(World(Tank((20.0, 20.0, 20.0))))
    p = np.array([10.0, 10.0, 10.0])
    pts = np.array([[11.3, 10.0, 10.0], [16.0, 10.0, 10.0]])
    step = hqp.solve(p, np.zeros(3), np.array([1.0, 0.0, 0.0]), points=pts)
    assert step.velocity[0] <= 1e-3 and "point0" in step.binding
    low = np.array([5.0, 5.0, 0.3])
    down = np.array([0.0, 0.0, -0.5])
    assert hqp.solve(low, np.zeros(3), down).velocity[2] >= -1e-3
    assert hqp.solve(low, np.zeros(3), down, ignore_floor=True).velocity[2] == pytest.approx(
        -0.5, abs=1e-3
    )


def test_bad_input_raises():
    hqp = GlobalHQP(valve_world())
    with pytest.raises(InputError, match="position"):
        hqp.solve(np.array([1.0, np.nan, 2.0]), np.zeros(3), np.zeros(3))
    with pytest.raises(InputError, match="v_goal"):
        hqp.solve(np.ones(3), np.zeros(3), np.zeros(2))


# ---------------------------------------------------------------- local map
def radar(world: World, mode: str) -> RadarArray:
    return RadarArray(RadarConfig(mode=mode, up_down=True), RadarFaults(), world)


def test_unmapped_targets_are_those_far_from_every_known_surface():
    """``LocalMap.unmapped`` against its vectorised formulation: the known distance is the
    least of the tank faces' (negative outside) and the known primitives'; a target is
    unmapped when its range is finite and that distance exceeds ``tolerance + slope·r``."""
    known = World(
        Tank((20.0, 20.0, 20.0)),
        (Cylinder((10.0, 10.0), 1.0, (0.0, 20.0)), Segment((3.0, 3.0, 2.0), (8.0, 4.0, 9.0), 0.2)),
    )
    lm = LocalMap(radar(known, "targets"), known)
    rng = np.random.default_rng(8)
    q = rng.uniform(-1.0, 21.0, (400, 3))
    q[:40] = known.nearest(q[:40])[1] + rng.normal(0.0, 0.2, (40, 3))  # near the surfaces
    r = rng.uniform(0.0, 5.0, 400)
    r[rng.random(400) < 0.1] = np.inf
    r[rng.random(400) < 0.05] = np.nan
    d = np.minimum(np.minimum(q, 20.0 - q).min(axis=1), known.obstacle_distances(q)[:, 1:].min(1))
    cfg = lm.config
    expect = np.isfinite(r) & (d > cfg.tolerance + cfg.angle_slope * r)
    np.testing.assert_array_equal(lm.unmapped(q, r), expect)
    assert 0 < expect.sum() < 400
    with pytest.raises(InputError, match="ranges"):
        lm.unmapped(q, r[:-1])


def test_local_map_holds_only_unmapped_surfaces_targets_mode():
    truth = valve_world(known=False)
    known = truth.known_only()
    lm = LocalMap(radar(known, "targets"), known)
    p = np.array([10.0, 6.0, 10.0])
    rot = rotation_zxy(np.array([0.0, 0.0, np.pi / 2]))
    scan = radar(truth, "targets").scan(0.0, p, rot)
    assert lm.update(scan, p) >= 1
    pts = lm.points()
    d = truth.obstacle_distances(pts)[:, 1]
    np.testing.assert_allclose(d, 0.0, atol=1e-6)  # exact bearing: on the valve surface
    # a mapped valve gives nothing
    lm2 = LocalMap(radar(valve_world(True), "targets"), valve_world(True))
    assert lm2.update(radar(valve_world(True), "targets").scan(0.0, p, rot), p) == 0
    assert len(lm2) == 0


def test_local_map_range_arcs_carving_and_ttl():
    truth = valve_world(known=False)
    known = truth.known_only()
    lm = LocalMap(radar(known, "range"), known, LocalMapConfig(ttl=1.0, range_confirm=1))
    rot = np.eye(3)
    p = np.array([10.0, 6.5, 10.0])
    scan = radar(truth, "range").scan(0.0, p, rot)
    assert lm.update(scan, p) >= 1
    pts = lm.points()
    # arc points sit at the measured ranges: 2.5 m for the two horizontal sectors that
    # see the valve (5 points each, one shared cell), 5.0 m for the up/down pyramids
    d = np.linalg.norm(pts - p, axis=1)
    assert np.all(np.isclose(d, 2.5) | np.isclose(d, 5.0))
    assert np.sum(np.isclose(d, 2.5)) >= 9
    # the same valve removed: a new scan from the same pose sees through -> carved
    empty = radar(known, "range").scan(0.1, p, rot)
    lm.update(empty, p)
    left = np.linalg.norm(lm.points() - p, axis=1)
    assert np.all(np.isclose(left, 5.0))  # only the up/down ones at the sensors' range edge
    lm.update(scan, p)
    assert len(lm) > 0
    far = np.array([3.0, 3.0, 3.0])
    lm.update(dataclasses.replace(radar(known, "range").scan(5.0, far, rot), t=5.0), far)
    assert len(lm) == 0  # forgotten after ttl


def test_range_arcs_count_once_two_keyframes_cross_at_the_pipe():
    truth = World(
        Tank((20.0, 20.0, 20.0)), (Segment((10.0, 10.0, 0.0), (10.0, 10.0, 20.0), 0.25, False),)
    )
    known = truth.known_only()
    lm = LocalMap(radar(known, "range"), known)
    seen = radar(truth, "range")
    p0 = np.array([6.5, 9.3, 10.0])
    assert lm.update(seen.scan(0.0, p0, np.eye(3)), p0) >= 1
    assert len(lm) > 0 and lm.points().shape == (0, 3)  # one arc: where on it is unknown
    lm.update(seen.scan(0.05, p0, np.eye(3)), p0)  # the same pose again is no new evidence
    assert lm.points().shape == (0, 3)
    for i in range(1, 4):  # the drone moves: arcs from new poses cross at the pipe
        p = p0 + i * np.array([0.25, 0.1, 0.0])
        lm.update(seen.scan(0.1 * i, p, np.eye(3)), p)
    d = truth.obstacle_distances(lm.points())[:, 1]
    assert d.size > 0 and d.min() < 0.15  # the pipe's own cell is among them
    assert d.max() < 1.5  # and no confirmed point far from it (the arcs are ±30°)
    # range_confirm = 1 keeps every arc at once (the conservative guess)
    lm1 = LocalMap(radar(known, "range"), known, LocalMapConfig(range_confirm=1))
    lm1.update(seen.scan(0.0, p0, np.eye(3)), p0)
    assert lm1.points().shape[0] == len(lm1) > 0


def test_mask_known_keeps_only_unmapped_targets():
    truth = valve_world(known=False)
    known = truth.known_only()
    lm = LocalMap(radar(known, "targets"), known)
    p = np.array([10.0, 2.5, 10.0])  # tank wall y=0 at 2.5 m, valve at 6.5 m (out of range)
    scan = radar(truth, "targets").scan(0.0, p, np.eye(3))
    lm.update(scan, p)
    masked = mask_known(scan, lm, p)
    assert np.all(np.isinf(masked.ranges)) and not np.any(masked.detected)
    p2 = np.array([10.0, 6.0, 10.0])
    scan2 = radar(truth, "targets").scan(0.0, p2, np.eye(3))
    lm.update(scan2, p2)
    m2 = mask_known(scan2, lm, p2)
    assert np.nanmin(m2.ranges) == pytest.approx(3.0, abs=1e-6)  # the valve only


# ---------------------------------------------------------------- planner
def test_planner_detects_block_and_plans_around():
    world = valve_world(True)
    pl = GridPlanner(world, PlannerConfig(clearance=1.5))
    a, b = np.array([10.0, 3.0, 10.0]), np.array([10.0, 17.0, 10.0])
    assert pl.blocked(a, b)
    assert not pl.blocked(np.array([4.0, 3.0, 10.0]), np.array([4.0, 17.0, 10.0]))
    plan = pl.plan(a, b)
    assert plan.ok and plan.path.shape[1] == 3
    c = pl.clearance(plan.path[1:-1])
    assert np.all(c >= 1.5)
    assert 14.0 < plan.length < 20.0  # detour, not a tour of the tank
    assert abs(plan.path[:, 2] - 10.0).max() <= 1.0  # stays near the inspection height
    assert not pl.blocked(a, plan.waypoint)


def test_planner_uses_local_points_and_rejects_bad_input():
    pl = GridPlanner(World(Tank((20.0, 20.0, 20.0))))
    a, b = np.array([10.0, 3.0, 10.0]), np.array([10.0, 17.0, 10.0])
    assert not pl.blocked(a, b)
    wall = np.array([[x, 10.0, z] for x in np.arange(4.0, 16.1, 0.25) for z in (9.5, 10, 10.5)])
    assert pl.blocked(a, b, wall)
    plan = pl.plan(a, b, wall)
    assert plan.ok
    assert np.all(pl.clearance(plan.path[1:-1], wall) >= pl.config.node_clearance)
    with pytest.raises(InputError, match="finite"):
        pl.plan(a, np.array([1.0, np.inf, 0.0]))


# ---------------------------------------------------------------- registry
def test_registry_builds_hybrid_for_waypoints_and_filter_for_sticks():
    assert isinstance(make_controller("safefly", load_scenario("hybrid-headon")), HybridController)
    assert isinstance(make_controller("safefly", load_scenario("valve-push")), SafetyController)
    g = make_controller("safefly-global", load_scenario("thesis-nsb"))
    assert isinstance(g, HybridController) and g.global_only


def test_hybrid_options_errors_name_the_key():
    sc = load_scenario("hybrid-headon")
    bad = dataclasses.replace(sc, filter={"d_safe": 1.0, "hybrid": {"margn": 1.0}})
    with pytest.raises(ConfigError, match="margn"):
        HybridController(bad)
    bad2 = dataclasses.replace(sc, filter={"hybrid": {"v_cruise": -1.0}})
    with pytest.raises(ConfigError, match="v_cruise"):
        HybridController(bad2)


# ---------------------------------------------------------------- closed loop
def test_global_hqp_beats_thesis_tuned_nsb_and_keeps_d_safe():
    sc = load_scenario("thesis-nsb")  # known valve at [1, 10], R = 1; radar off
    m = metrics(simulate(sc, "safefly-global", duration=30.0), sc)
    assert m["d_safe_violation"] == 0.0
    assert m["time_to_goal"] is not None and m["time_to_goal"] < THESIS_TUNED_NSB_S / 2


def test_hybrid_goes_around_a_head_on_unmapped_valve():
    sc = load_scenario("hybrid-headon")
    log = simulate(sc, "safefly")
    m = metrics(log, sc)
    assert m["d_safe_violation"] == 0.0
    assert m["time_to_goal"] is not None and m["time_to_goal"] < 35.0
    # as docs/hybrid.md quotes it
    assert round(m["time_to_goal"], 1) == 11.6 and round(m["path_length"], 1) == 18.0
    # the global layer alone would fly into it (it is not on the map)
    m_g = metrics(simulate(sc, "safefly-global", duration=15.0, stop_on_collision=True), sc)
    assert m_g["collided"]


def _shifted(sc, seed: int, shift: float = 0.2):
    """``sc`` with every obstacle moved by up to ``shift`` [m] in x and y (seeded)."""
    rng = np.random.default_rng(seed)
    obs = []
    for o in sc.world.obstacles:
        c = np.asarray(o.center, dtype=float) + rng.uniform(-shift, shift, 2)
        obs.append(dataclasses.replace(o, center=(float(c[0]), float(c[1]))))
    return dataclasses.replace(sc, world=dataclasses.replace(sc.world, obstacles=tuple(obs)))


@pytest.mark.parametrize(
    ("name", "seed", "noise"),
    [("thesis-vo-3", None, 0.0), ("thesis-vo-4", None, 0.0), ("thesis-vo-4", 2, 0.02)],
)
def test_hybrid_passes_unmapped_clutter_fast_and_keeps_d_safe(name, seed, noise):
    # before the point rows used the filter's braking law (and v_cruise 2 m/s): 13.25 / 13.30 s
    sc = load_scenario(name)
    if seed is not None:
        sc = _shifted(sc, seed)
    if noise:
        faults = dataclasses.replace(sc.radar_faults, noise_std=noise, seed=1)
        sc = dataclasses.replace(sc, radar_faults=faults)
    log = simulate(sc, "safefly", duration=20.0)
    m = metrics(log, sc)
    assert m["d_safe_violation"] == 0.0 and not m["collided"]
    assert m["time_to_goal"] is not None and m["time_to_goal"] < 12.5
    assert float(np.max(np.linalg.norm(log.velocity, axis=1))) > 2.5  # cruises near v_max
