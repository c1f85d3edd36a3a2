"""Unit tests of the thesis baselines: reactive Alg. 1–3, VO, closed-form NSB."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safefly.baselines import nsb, reactive, vo
from safefly.controller import Observation, PilotInput
from safefly.errors import ConfigError, InputError
from safefly.radar.scan import RadarScan, default_sensors
from safefly.state import VehicleState, rotation_zxy

DEG = np.pi / 180.0


def make_scan(
    detected: dict[int, float] | None = None,
    mode: str = "range",
    yaw: float = 0.0,
    targets: dict[int, list[list[float]]] | None = None,
    healthy: np.ndarray | None = None,
) -> RadarScan:
    """Scan of the thesis' six sectors with sensor index -> range (inf elsewhere)."""
    ranges = {f"s{k + 1}": r for k, r in (detected or {}).items()}
    kw = {"rotation": rotation_zxy(np.array([0.0, 0.0, yaw])), "healthy": healthy}
    if mode == "boolean":
        return RadarScan.from_boolean(dict.fromkeys(ranges, True), **kw)
    if mode == "targets":
        tg = {f"s{k + 1}": v for k, v in (targets or {}).items()}
        return RadarScan.from_targets(tg, ranges=ranges, **kw)
    return RadarScan.from_ranges(ranges, **kw)


def make_obs(
    position=(0.0, 0.0, 10.0),
    velocity=(0.0, 0.0, 0.0),
    yaw: float = 0.0,
    goal=None,
    stick=None,
    scan: RadarScan | None = None,
    dt: float = 0.05,
) -> Observation:
    state = VehicleState(
        0.0,
        np.asarray(position, float),
        np.asarray(velocity, float),
        np.array([0.0, 0.0, yaw]),
        np.zeros(3),
    )
    pilot = PilotInput(
        velocity=None if stick is None else np.asarray(stick, float),
        goal=None if goal is None else np.asarray(goal, float),
    )
    return Observation(0.0, state, scan, pilot, dt)


def angle_of(v: np.ndarray) -> float:
    return float(np.arctan2(v[1], v[0]))


# ----------------------------------------------------------------------------- reactive


def test_sector_mapping_is_k_plus_one_and_ignores_vertical():
    for k, spec in enumerate(default_sensors()):
        assert reactive.thesis_sector(spec.boresight) == k + 1
    assert reactive.thesis_sector(np.array([0.0, 0.0, 1.0])) is None


@pytest.mark.parametrize(
    ("radar_k", "expected_deg"),
    [(0, -45.0), (1, -90.0), (2, 0.0), (3, 0.0), (4, 90.0), (5, 45.0)],
)
def test_algorithm1_rotates_by_sector_angle(radar_k, expected_deg):
    ctl = reactive.ReactiveController(algorithm=1)
    # Stick 1 m/s along +x, drone facing +x: body frame = world frame.
    cmd = ctl.update(make_obs(stick=(1.0, 0.0, 0.0), scan=make_scan({radar_k: 3.0})))
    assert cmd.mode == "velocity"
    assert np.linalg.norm(cmd.target) == pytest.approx(1.0, abs=1e-12)
    assert angle_of(cmd.target) == pytest.approx(expected_deg * DEG, abs=1e-9)
    assert cmd.diagnostics.active_sectors == (radar_k + 1,)


def test_rotation_is_about_world_z_independent_of_heading():
    # Heading 90° (+y), obstacle in thesis sector 6 (front-right = world +x side): turn left.
    ctl = reactive.ReactiveController(algorithm=1)
    cmd = ctl.update(
        make_obs(yaw=np.pi / 2, stick=(0.0, 2.0, 0.0), scan=make_scan({5: 2.0}, yaw=np.pi / 2))
    )
    assert angle_of(cmd.target) == pytest.approx(np.pi / 2 + np.pi / 4, abs=1e-9)
    assert cmd.yaw == pytest.approx(np.pi / 2)


def test_algorithm1_takes_highest_numbered_sector():
    v = reactive.reactive_velocity(
        np.array([1.0, 0, 0]), reactive.active_from_sequence([1, 2, 5]), 1
    )
    assert angle_of(v) == pytest.approx(90 * DEG)


def test_algorithm2_sectors_2_and_6_turn_toward_the_obstacle():
    """§5.4.1: sector 2 (−90°) and sector 6 (+45°) give a clockwise turn, i.e. toward the
    obstacle in sector 6 (front-right): the listed mean gives −22.5° at 0.383·|v|, the
    narrative's sum of rotations gives −45°."""
    v_ref = np.array([2.0, 0.0, 0.0])
    active = reactive.active_from_sequence([2, 6])
    v = reactive.reactive_velocity(v_ref, active, 2)
    assert angle_of(v) == pytest.approx(-22.5 * DEG, abs=1e-9)
    assert np.linalg.norm(v) == pytest.approx(2.0 * np.cos(67.5 * DEG), abs=1e-9)
    v_angles = reactive.reactive_velocity(v_ref, active, 2, combine="angles")
    assert angle_of(v_angles) == pytest.approx(-45.0 * DEG, abs=1e-9)

    # toward the sector-6 obstacle (body azimuth −60°): both turn closer to its bearing
    def off_bearing(u):
        return abs(angle_of(u) - (-60 * DEG))

    assert off_bearing(v) < off_bearing(v_ref) and off_bearing(v_angles) < off_bearing(v_ref)


def test_algorithm2_through_controller_with_sectors_2_and_6():
    ctl = reactive.ReactiveController(algorithm=2)
    cmd = ctl.update(make_obs(goal=(20.0, 0.0, 10.0), scan=make_scan({1: 2.0, 5: 4.0})))
    assert angle_of(cmd.target) == pytest.approx(-22.5 * DEG, abs=1e-9)
    assert cmd.yaw == pytest.approx(0.0)  # heading stays on the desired path


def test_algorithm3_doubles_by_running_minimum_in_sector_order():
    v_ref = np.array([1.0, 0.0, 0.0])
    r1, r2 = reactive.rotate(v_ref, 1), reactive.rotate(v_ref, 2)
    # sector 1 at 2 m, sector 2 at 4 m: only sector 1 is doubled
    v = reactive.reactive_velocity(v_ref, {1: 2.0, 2: 4.0}, 3)
    np.testing.assert_allclose(v, (2 * r1 + r2) / 2, atol=1e-12)
    # sector 1 at 4 m, sector 2 at 2 m: both are <= the running minimum -> both doubled
    v = reactive.reactive_velocity(v_ref, {1: 4.0, 2: 2.0}, 3)
    np.testing.assert_allclose(v, (2 * r1 + 2 * r2) / 2, atol=1e-12)
    # with an initial min_distance of 3 m the 4 m sector is not doubled
    v = reactive.reactive_velocity(v_ref, {1: 4.0, 2: 2.0}, 3, min_distance=3.0)
    np.testing.assert_allclose(v, (r1 + 2 * r2) / 2, atol=1e-12)


def test_algorithm3_output_is_saturated_at_3_mps():
    ctl = reactive.ReactiveController(algorithm=3)
    cmd = ctl.update(make_obs(goal=(20.0, 0.0, 10.0), scan=make_scan({0: 2.0})))
    assert np.linalg.norm(cmd.target) == pytest.approx(3.0, abs=1e-9)
    assert angle_of(cmd.target) == pytest.approx(-45 * DEG, abs=1e-9)


def test_reactive_no_detection_and_unhealthy_sensor_keep_vref():
    ctl = reactive.ReactiveController(algorithm=2)
    cmd = ctl.update(make_obs(stick=(1.0, 0.5, 0.0), scan=make_scan({})))
    np.testing.assert_allclose(cmd.target, [1.0, 0.5, 0.0])
    dead = np.ones(6, dtype=bool)
    dead[0] = False
    cmd = ctl.update(make_obs(stick=(1.0, 0.0, 0.0), scan=make_scan({0: 1.0}, healthy=dead)))
    np.testing.assert_allclose(cmd.target, [1.0, 0.0, 0.0])
    cmd = ctl.update(make_obs(stick=(1.0, 0.0, 0.0), scan=None))
    np.testing.assert_allclose(cmd.target, [1.0, 0.0, 0.0])


def test_reactive_bad_input():
    with pytest.raises(ConfigError, match="algorithm"):
        reactive.ReactiveController(algorithm=4)
    with pytest.raises(ConfigError, match="combine"):
        reactive.ReactiveController(combine="median")
    with pytest.raises(ConfigError, match="k_goal"):
        reactive.ReactiveController(k_goal=-1.0)
    ctl = reactive.ReactiveController(algorithm=3)
    with pytest.raises(InputError, match="boolean"):
        ctl.update(make_obs(stick=(1.0, 0, 0), scan=make_scan({0: 1.0}, mode="boolean")))
    with pytest.raises(InputError, match=r"pilot\.velocity"):
        ctl.update(make_obs(stick=(1.0, np.nan, 0), scan=None))


def test_reactive_factory_reads_filter_table():
    sc = SimpleNamespace(filter={"d_safe": 1.0, "reactive": {"algorithm": 1}})
    assert reactive.make_reactive(sc).algorithm == 1
    with pytest.raises(ConfigError, match="unknown option"):
        reactive.make_reactive(SimpleNamespace(filter={"reactive": {"algo": 1}}))


# ----------------------------------------------------------------------------- VO


def cone_half_angle(center, radius):
    return np.arcsin(radius / np.linalg.norm(np.asarray(center)))


def test_collision_cone_membership_and_time_horizon():
    c = [vo.Circle(np.array([5.0, 0.0]), 1.0)]
    half = cone_half_angle([5.0, 0.0], 1.0)  # 11.54°
    cand = np.array(
        [
            [1.0, 0.0],
            [np.cos(half - 0.01), np.sin(half - 0.01)],
            [np.cos(half + 0.01), np.sin(half + 0.01)],
            [-1.0, 0.0],
            [0.0, 0.0],
        ]
    )
    np.testing.assert_array_equal(
        vo.in_velocity_obstacle(cand, np.zeros(2), c, np.inf), [True, True, False, False, False]
    )
    # T_h = 4 s, d_m = 4 m: speeds <= 1 m/s collide only after the horizon (eq. 4.25)
    slow_fast = np.array([[0.9, 0.0], [1.1, 0.0]])
    np.testing.assert_array_equal(
        vo.in_velocity_obstacle(slow_fast, np.zeros(2), c, 4.0), [False, True]
    )
    # inside an enlarged circle: anything with a component toward the centre is blocked
    inside = vo.in_velocity_obstacle(
        np.array([[0.1, 1.0], [-0.1, 1.0]]), np.array([4.5, 0.0]), c, 4.0
    )
    np.testing.assert_array_equal(inside, [True, False])


def test_circles_from_targets_and_range():
    # drone at (10, 10) facing +y; target straight left in the body (world -x) at 3 m
    scan = make_scan({1: 3.0}, mode="targets", yaw=np.pi / 2, targets={1: [[3.0, 0.0, 1.0, 0.0]]})
    circles = vo.circles_from_scan(scan, np.array([10.0, 10.0, 5.0]), 0.5, 1.3)
    assert len(circles) == 1
    np.testing.assert_allclose(circles[0].center, [10.0 - 3.5, 10.0], atol=1e-12)
    assert circles[0].radius == pytest.approx(1.8)
    # range mode: along the boresight of sensor 0 (nose = world +y)
    scan = make_scan({0: 2.0}, mode="range", yaw=np.pi / 2)
    circles = vo.circles_from_scan(scan, np.array([10.0, 10.0, 5.0]), 0.5, 1.3)
    np.testing.assert_allclose(circles[0].center, [10.0, 12.5], atol=1e-12)
    with pytest.raises(InputError, match="boolean"):
        vo.circles_from_scan(make_scan({0: 1.0}, mode="boolean"), np.zeros(3), 0.5, 1.0)


def fine_vo(**kw) -> vo.VOController:
    base = dict(
        a_max=80.0, n_radial=80, n_angle=720, time_horizon=np.inf, margin=0.7, assumed_radius=0.5
    )
    base.update(kw)
    return vo.VOController(None, **base)


def test_vo_picks_velocity_outside_cone_on_edge_nearest_goal():
    ctl = fine_vo()
    # obstacle straight ahead 3 m (surface), goal behind it slightly to the left (+y)
    obs = make_obs(position=(0.0, 0.0, 10.0), goal=(20.0, 1.5, 10.0), scan=make_scan({0: 3.0}))
    cmd = ctl.update(obs)
    center = np.array([3.5, 0.0])
    radius = 0.5 + 0.3 + 0.7
    v = cmd.target[:2]
    half = cone_half_angle(center, radius)
    assert not vo.in_velocity_obstacle(v[None], np.zeros(2), [vo.Circle(center, radius)], np.inf)[0]
    # on the left edge (angle ≈ +half), within the grid's 0.5° resolution
    assert angle_of(v) == pytest.approx(half, abs=0.6 * DEG)
    # and it is the projection of the desired velocity onto that edge (±0.1 m/s)
    v_des = vo.saturate(np.array([20.0, 1.5]), 3.0)
    edge = np.array([np.cos(half), np.sin(half)])
    np.testing.assert_allclose(v, (v_des @ edge) * edge, atol=0.1)
    assert cmd.diagnostics.n_obstacles == 1 and not cmd.diagnostics.trapped


def test_vo_free_path_keeps_desired_velocity_and_union_of_cones():
    ctl = fine_vo()
    cmd = ctl.update(make_obs(goal=(20.0, 0.0, 10.0), scan=make_scan({})))
    np.testing.assert_allclose(cmd.target, [3.0, 0.0, 0.0], atol=0.05)
    # two obstacles, ahead-left and ahead-right: the choice is outside both cones
    scan = make_scan({0: 3.0, 1: 2.5, 5: 2.5})
    cmd = ctl.update(make_obs(goal=(20.0, 0.0, 10.0), scan=scan))
    circles = vo.circles_from_scan(scan, np.array([0.0, 0.0, 10.0]), 0.5, 1.0)
    assert len(circles) == 3
    assert not vo.in_velocity_obstacle(cmd.target[None, :2], np.zeros(2), circles, np.inf)[0]


def test_vo_reachable_set_limits_the_step_and_trapped_flag():
    ctl = vo.VOController(None, a_max=2.0, time_horizon=np.inf)
    cmd = ctl.update(make_obs(velocity=(1.0, 0.0, 0.0), goal=(0.0, 20.0, 10.0), scan=make_scan({})))
    assert np.linalg.norm(cmd.target[:2] - [1.0, 0.0]) <= 2.0 * 0.05 + 1e-9
    # obstacles all around at 0.5 m: every non-zero reachable velocity is blocked
    ring = make_scan({k: 0.5 for k in range(6)})
    cmd = ctl.update(make_obs(velocity=(0.05, 0.0, 0.0), goal=(20.0, 0.0, 10.0), scan=ring))
    assert cmd.diagnostics.trapped or np.linalg.norm(cmd.target[:2]) < 0.2


def test_vo_bad_options():
    with pytest.raises(ConfigError, match="time_horizon"):
        vo.VOController(None, time_horizon=0.0)
    with pytest.raises(ConfigError, match="n_radial"):
        vo.VOController(None, n_angle=2)
    with pytest.raises(ConfigError, match="margin"):
        vo.VOController(None, margin=-1.0)
    with pytest.raises(ConfigError, match="d_safe"):
        vo.VOController(SimpleNamespace(filter={"d_safe": -2.0}))


def _ring_targets(yaw: float, bearings_deg: list[float], r: float = 3.0) -> RadarScan:
    """Targets scan: one target at range ``r`` per body bearing, in the sensor whose
    60° sector holds it (sensor k covers body azimuths k·60° ± 30°)."""
    targets: dict[int, list[list[float]]] = {}
    for b in bearings_deg:
        k = int(np.round(b / 60.0)) % 6
        u = [np.cos(b * DEG), np.sin(b * DEG), 0.0]
        targets.setdefault(k, []).append([r, *u])
    return make_scan({k: r for k in targets}, mode="targets", yaw=yaw, targets=targets)


def test_vo_view_keeps_only_detections_around_the_heading():
    yaw = 0.7  # the heading is the body x axis at scan time, not world +x
    scan = _ring_targets(yaw, [0.0, 50.0, -70.0, 120.0, 170.0])
    p = np.array([10.0, 10.0, 5.0])

    def bearings(view: float, view_by: str = "bearing") -> list[float]:
        out = vo.circles_from_scan(scan, p, 0.5, 1.0, view=view, view_by=view_by)
        return sorted(
            round(float(np.rad2deg(np.angle(np.exp(1j * (angle_of(c.center - p[:2]) - yaw))))))
            for c in out
        )

    assert bearings(np.pi) == [-70, 0, 50, 120, 170]  # default: every detection
    assert bearings(60 * DEG) == [0, 50]
    assert bearings(75 * DEG) == [-70, 0, 50]
    assert bearings(30 * DEG) == [0]
    # by sector: a sensor counts only if its whole 60° sector lies inside ±view
    # (-70° and 50° are seen by the ∓60° sensors, which span up to ±90°)
    assert bearings(60 * DEG, "sector") == [0]
    assert bearings(90 * DEG, "sector") == [-70, 0, 50]
    assert bearings(150 * DEG, "sector") == [-70, 0, 50, 120]
    # range mode: the boresight direction is the bearing
    rscan = make_scan({0: 2.0, 3: 2.0}, mode="range", yaw=np.pi / 2)
    front = vo.circles_from_scan(rscan, p, 0.5, 1.0, view=60 * DEG)
    assert len(front) == 1
    np.testing.assert_allclose(front[0].center, [10.0, 12.5], atol=1e-12)
    with pytest.raises(ConfigError, match="view_by"):
        vo.circles_from_scan(scan, p, 0.5, 1.0, view_by="cone")


def test_vo_circle_behind_makes_no_cone_with_a_front_view():
    # obstacle 1.5 m behind, goal behind it: the all-around VO steers off the line,
    # a front view (±60°) sees no obstacle and heads straight for the goal
    scan = make_scan({3: 1.5})
    obs = make_obs(position=(0.0, 0.0, 10.0), goal=(-20.0, 0.0, 10.0), scan=scan)
    all_round = fine_vo(view=np.pi).update(obs)
    front = fine_vo(view=60 * DEG).update(obs)
    assert all_round.diagnostics.n_obstacles == 1 and front.diagnostics.n_obstacles == 0
    np.testing.assert_allclose(front.target, [-3.0, 0.0, 0.0], atol=0.05)
    assert abs(angle_of(all_round.target[:2])) < np.pi - 10 * DEG  # off the straight line
    # the same obstacle ahead is seen by the front view
    ahead = fine_vo(view=60 * DEG).update(
        make_obs(goal=(20.0, 0.0, 10.0), scan=make_scan({0: 1.5}))
    )
    assert ahead.diagnostics.n_obstacles == 1


@pytest.mark.parametrize("bad", [0.0, -0.1, np.pi + 0.01, np.nan, "wide"])
def test_vo_bad_view(bad):
    with pytest.raises(ConfigError, match="view"):
        vo.VOController(None, view=bad)


def test_vo_view_from_the_scenario_table_is_in_degrees():
    ctl = vo.make_vo(SimpleNamespace(filter={"vo": {"view": 60.0, "view_by": "sector"}}))
    assert ctl.view == pytest.approx(np.pi / 3) and ctl.view_by == "sector"
    assert vo.make_vo(SimpleNamespace(filter={"vo": {"view": 180}})).view == pytest.approx(np.pi)
    for bad in ({"view": 0}, {"view": 200.0}, {"view": "front"}, {"view_by": "x"}):
        with pytest.raises(ConfigError, match="view"):
            vo.make_vo(SimpleNamespace(filter={"vo": bad}))


# ----------------------------------------------------------------------------- NSB


@settings(max_examples=50, deadline=None)
@given(
    st.floats(-10, 10),
    st.floats(-10, 10),
    st.floats(-5, 5),
    st.floats(-5, 5),
)
def test_null_space_projection_is_orthogonal_to_r_hat(x, y, vx, vy):
    p = np.array([x, y])
    o = np.array([1.0, 10.0])
    if np.linalg.norm(p - o) < 1e-3:
        return
    r_hat = nsb.task1_jacobian(p, o)[0]
    n_mat = nsb.null_space_projector(r_hat)
    v = np.array([vx, vy])
    assert abs(r_hat @ (n_mat @ v)) < 1e-9
    np.testing.assert_allclose(n_mat @ n_mat, n_mat, atol=1e-12)
    np.testing.assert_allclose(n_mat, n_mat.T, atol=1e-15)


def test_task1_jacobian_matches_finite_differences():
    x, o = np.array([2.3, 7.1]), np.array([1.0, 10.0])
    j = nsb.task1_jacobian(x, o)
    h = 1e-6
    fd = [
        (np.linalg.norm(x + h * e - o) - np.linalg.norm(x - h * e - o)) / (2 * h) for e in np.eye(2)
    ]
    np.testing.assert_allclose(j[0], fd, atol=1e-8)
    with pytest.raises(InputError, match="coincides"):
        nsb.task1_jacobian(o, o)


def test_nsb_law_drives_sigma1_at_clik_rate():
    ob = nsb.NSBObstacle(np.array([1.0, 10.0]), 1.0, 2.0)
    x = np.array([2.0, 8.5])
    out = nsb.nsb_velocity(x, np.array([2.0, 18.0]), ob, 6.0, 0.2 * np.eye(2))
    sigma = np.linalg.norm(x - ob.center)
    # J1 v = λ1 (d − σ1): the null-space term does not disturb task 1
    assert nsb.task1_jacobian(x, ob.center)[0] @ out.velocity == pytest.approx(
        6.0 * (2.0 - sigma), abs=1e-12
    )
    np.testing.assert_allclose(out.v2, 0.2 * (np.array([2.0, 18.0]) - x))
    free = nsb.nsb_velocity(x, np.array([2.0, 18.0]), None, 6.0, 0.2 * np.eye(2))
    assert not free.active
    np.testing.assert_allclose(free.velocity, out.v2)


def fly_kinematic(ctl: nsb.NSBController, start, goal, t_end: float, dt: float = 0.05):
    """Single-integrator closed loop (velocity = command): fast, dynamics-free."""
    p = np.asarray(start, float)
    v = np.zeros(3)
    passed_active = []
    min_dist = np.inf
    for _ in range(int(t_end / dt)):
        cmd = ctl.update(make_obs(position=p, velocity=v, goal=goal))
        v = np.asarray(cmd.target)
        p = p + v * dt
        min_dist = min(min_dist, np.linalg.norm(p[:2] - ctl.obstacles[0].center))
        if p[1] > ctl.obstacles[0].center[1] + 0.5:
            passed_active.append(cmd.diagnostics.task1_active)
    return p, passed_active, min_dist


THESIS_OBSTACLE = [nsb.NSBObstacle(np.array([1.0, 10.0]), 1.0, 2.0)]


def test_nsb_without_task_activation_locks_on_threshold_circle():
    ctl = nsb.NSBController(
        lambda1=6.0, lambda2=0.2, activation="distance", obstacles=THESIS_OBSTACLE
    )
    goal = np.array([2.0, 18.0, 18.0])
    p, passed_active, min_dist = fly_kinematic(ctl, [2.0, 2.0, 18.0], goal, 80.0)
    assert np.linalg.norm(p - goal) > 4.0  # stuck, far from the goal
    # stuck on the threshold circle where it is nearest the goal (N v2 = 0)
    ob = THESIS_OBSTACLE[0]
    assert np.linalg.norm(p[:2] - ob.center) == pytest.approx(2.0, abs=0.05)
    lock = ob.center + 2.0 * (goal[:2] - ob.center) / np.linalg.norm(goal[:2] - ob.center)
    np.testing.assert_allclose(p[:2], lock, atol=0.1)
    assert passed_active and all(passed_active)  # never released after passing
    assert min_dist > 1.9


@pytest.mark.parametrize("angle_velocity", ["measured", "task2"])
def test_nsb_with_angle_activation_reaches_goal(angle_velocity):
    ctl = nsb.NSBController(
        lambda1=6.0,
        lambda2=0.2,
        activation="angle",
        angle_velocity=angle_velocity,
        obstacles=THESIS_OBSTACLE,
    )
    goal = np.array([2.0, 18.0, 18.0])
    p, passed_active, min_dist = fly_kinematic(ctl, [2.0, 2.0, 18.0], goal, 80.0)
    assert np.linalg.norm(p - goal) < 0.05
    assert min_dist > 1.0 + 0.3  # never touched the obstacle
    assert passed_active and not passed_active[-1]


def test_nsb_reset_releases_latch_and_bad_input():
    ctl = nsb.NSBController(activation="distance", obstacles=THESIS_OBSTACLE)
    cmd = ctl.update(make_obs(position=(1.0, 8.5, 18.0), goal=(2.0, 18.0, 18.0)))
    assert cmd.diagnostics.task1_active
    cmd = ctl.update(make_obs(position=(6.0, 10.0, 18.0), goal=(2.0, 18.0, 18.0)))
    assert cmd.diagnostics.task1_active  # latched although outside the threshold
    ctl.reset()
    cmd = ctl.update(make_obs(position=(6.0, 10.0, 18.0), goal=(2.0, 18.0, 18.0)))
    assert not cmd.diagnostics.task1_active
    with pytest.raises(InputError, match="goal"):
        ctl.update(make_obs(stick=(1.0, 0, 0)))
    with pytest.raises(ConfigError, match="activation"):
        nsb.NSBController(activation="always")
    with pytest.raises(ConfigError, match="lambda2"):
        nsb.NSBController(lambda2=np.array([[1.0, 0.0], [0.0, -1.0]]))
    with pytest.raises(ConfigError, match="lambda1"):
        nsb.NSBController(lambda1=0.0)


def test_nsb_obstacles_from_world_duck_typed():
    cyl = SimpleNamespace(center=np.array([1.0, 10.0]), radius=1.0)
    world = SimpleNamespace(known_only=lambda: SimpleNamespace(cylinders=[cyl]))
    obs_ = nsb.obstacles_from_world(world, None, 1.0)
    assert len(obs_) == 1 and obs_[0].r_thresh == pytest.approx(2.0)
    with pytest.raises(ConfigError, match="r_thresh"):
        nsb.obstacles_from_world(world, 0.5, 1.0)


# ----------------------------------------------------------------------------- closed loop


def _fly(name: str, controller=None):
    from safefly.scenarios import load_scenario, simulate
    from safefly.sim.metrics import metrics

    sc = load_scenario(name)
    log = simulate(sc, controller=controller)
    return sc, log, metrics(log, sc)


def test_closed_loop_nsb_without_activation_locks_and_with_it_reaches_goal():
    sc, log, m = _fly("thesis-nsb-lock")
    assert m["time_to_goal"] is None and not m["collided"]
    center, goal = np.array([1.0, 10.0]), np.array([2.0, 18.0])
    lock = center + 3.0 * (goal - center) / np.linalg.norm(goal - center)
    np.testing.assert_allclose(log.position[-1, :2], lock, atol=0.1)
    # same scenario, angle task activation (eq. 4.19): reaches the goal
    assert nsb.make_nsb(sc).activation == "distance"
    ctl = nsb.NSBController(sc, lambda1=2.0, lambda2=0.2, r_thresh=3.0, activation="angle")
    _, _, m2 = _fly("thesis-nsb-lock", controller=ctl)
    assert m2["time_to_goal"] is not None and m2["time_to_goal"] < sc.duration
    assert not m2["collided"]


def test_closed_loop_nsb_thesis_tuning_with_task_activation():
    _, _, m = _fly("thesis-nsb")
    assert not m["collided"]
    assert m["time_to_goal"] is not None
    # R_thresh = 4 (3 m beyond the surface) leaves the body at least 0.5 m clear although
    # the drone overshoots the threshold circle (thesis §5.3.2)
    assert m["min_clearance"] > 0.5


def test_closed_loop_reactive_two_obstacles_threatens_safety():
    sc1, _, m1 = _fly("thesis-reactive-1")
    assert m1["time_to_goal"] is not None and m1["min_clearance"] > sc1.d_safe
    sc2, _, m2 = _fly("thesis-reactive-2")
    assert m2["min_clearance"] < sc2.d_safe  # Alg. 2 with two obstacles (§5.4.1)


@pytest.mark.parametrize("name", ["thesis-vo-1", "thesis-vo-3"])
def test_closed_loop_vo_one_and_three_obstacles_keep_the_margin(name):
    sc, _, m = _fly(name)
    assert not m["collided"] and m["time_to_goal"] is not None, name
    # thesis §5.4.2: collision-free with "a decent safety margin determined by the
    # threshold"; the VO flies the (enlarged) cone edge, so it keeps d_safe (-0.05 m)
    # and stays within 0.2 m of it
    assert sc.d_safe - 0.05 <= m["min_clearance"] < sc.d_safe + 0.2, name


def test_closed_loop_vo_four_obstacles_comes_too_close_to_the_third():
    from safefly.scenarios import load_scenario

    sc, log, m = _fly("thesis-vo-4")
    assert not m["collided"]
    assert m["time_to_goal"] is not None  # passes all four
    assert m["min_clearance"] < sc.d_safe - 0.1  # "safety threatened" (measured 0.37 m)
    # the close call is with the third obstacle passed (the one at the largest y of the
    # first three), just after the fourth pushed the drone off its path (§5.4.2)
    centres = np.array([c.center[:2] for c in sc.world.obstacles], dtype=float)
    gaps = np.linalg.norm(log.position[:, None, :2] - centres[None], axis=2).min(axis=0)
    assert int(np.argmin(gaps)) == int(np.argmax(centres[:3, 1]))
    # the mechanism is the front view: an all-round VO keeps the margin here
    all_round = vo.VOController(load_scenario("thesis-vo-4"), view=np.pi)
    _, _, m_all = _fly("thesis-vo-4", controller=all_round)
    assert m_all["min_clearance"] >= sc.d_safe - 0.05


@pytest.mark.parametrize("name", ["thesis-nsb-lock", "thesis-vo-1", "thesis-vo-3", "thesis-vo-4"])
def test_closed_loop_safefly_keeps_the_margin_where_the_baselines_fail(name):
    # the NSB lock, and the VO rows incl. the four-obstacle close call: safefly on the
    # same scenario reaches the goal without entering d_safe (reactive rows with the
    # boolean radar: tests/test_free_space.py)
    from safefly.scenarios import load_scenario, simulate
    from safefly.sim.metrics import metrics

    sc = load_scenario(name)
    m = metrics(simulate(sc, algorithm="safefly"), sc)
    assert not m["collided"] and m["time_to_goal"] is not None, name
    assert m["min_clearance"] >= sc.d_safe - 0.05, name


def test_vo_own_time_step_holds_the_command_and_scales_the_reachable_disc():
    ctl = vo.VOController(None, a_max=2.0, step=0.25, n_radial=4, n_angle=8)
    out = []
    for k in range(7):
        obs = make_obs(goal=(20.0, 0.0, 10.0), scan=make_scan({}))
        obs = Observation(0.05 * k, obs.state, obs.scan, obs.pilot, 0.05)
        out.append(ctl.update(obs).target.copy())
    # a new choice at t = 0 and t = 0.25 s only; each a step of a_max·step = 0.5 m/s
    for k in range(5):
        np.testing.assert_allclose(out[k], [0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(out[5], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(out[6], out[5], atol=1e-12)
    ctl.reset()
    first = ctl.update(make_obs(goal=(20.0, 0.0, 10.0), scan=make_scan({}))).target
    np.testing.assert_allclose(first, [0.5, 0.0, 0.0], atol=1e-12)
    with pytest.raises(ConfigError, match="step"):
        vo.VOController(None, step=0.0)


@pytest.mark.parametrize(("rv_center", "second"), [("command", 0.2), ("measured", 0.1)])
def test_vo_reachable_set_centre(rv_center, second):
    ctl = vo.VOController(None, a_max=2.0, rv_center=rv_center, n_radial=4, n_angle=8)
    obs = make_obs(goal=(20.0, 0.0, 10.0), scan=make_scan({}))
    first = ctl.update(obs).target
    np.testing.assert_allclose(first, [0.1, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(ctl.update(obs).target, [second, 0.0, 0.0], atol=1e-12)
    ctl.reset()
    np.testing.assert_allclose(ctl.update(obs).target, first, atol=1e-12)
    with pytest.raises(ConfigError, match="rv_center"):
        vo.VOController(None, rv_center="both")


def test_nsb_takes_only_known_cylinders_of_the_world():
    from safefly.world import Box, Cylinder, Segment, World

    world = World(
        obstacles=(
            Cylinder((1.0, 10.0), 1.0, (0.0, 20.0)),
            Cylinder((5.0, 5.0), 0.5, (0.0, 20.0), known=False),
            Segment((0.0, 5.0, 15.0), (20.0, 5.0, 15.0), 0.005),
            Box((8.0, 8.0, 0.0), (12.0, 12.0, 4.0)),
        )
    )
    ctl = nsb.NSBController(SimpleNamespace(world=world), r_thresh=3.0)
    assert len(ctl.obstacles) == 1
    np.testing.assert_allclose(ctl.obstacles[0].center, [1.0, 10.0])
    assert ctl.obstacles[0].r_thresh == pytest.approx(3.0)
