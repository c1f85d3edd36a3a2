"""GridPlanner: clearance-weighted search, clearance-preserving smoothing, lookahead."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from safefly.errors import ConfigError, InputError
from safefly.hybrid.planner import GridPlanner, PlannerConfig
from safefly.world import Cylinder, Tank, World

R = 0.3  # body radius [m]


def cylinders(*centres: tuple[float, float], size: float = 30.0) -> World:
    """A tank with known 1 m vertical cylinders at ``centres`` (x, y) [m]."""
    obs = tuple(Cylinder(c, 1.0, (0.0, 20.0), True) for c in centres)
    return World(Tank((size, size, 20.0)), obs)


def gap_pair(gap: float) -> World:
    """Two cylinders side by side on y = 15 whose surfaces are ``gap`` apart [m]."""
    half = 1.0 + gap / 2.0
    return cylinders((15.0 - half, 15.0), (15.0 + half, 15.0))


START = np.array([15.0, 8.0, 10.0])
GOAL = np.array([15.0, 22.0, 10.0])


def x_at_gap(path: np.ndarray, y: float = 15.0) -> float:
    """x [m] where ``path`` (k, 3) crosses the line y = ``y`` (linear interpolation)."""
    i = int(np.flatnonzero(path[:, 1] >= y)[0])
    a, b = path[i - 1], path[i]
    s = (y - a[1]) / (b[1] - a[1])
    return float(a[0] + s * (b[0] - a[0]))


# ---------------------------------------------------------------- config
def test_config_rejects_bad_values_by_name():
    for name, val in (("prefer", -0.1), ("weight", math.nan), ("cell", 0.0), ("tolerance", "x")):
        with pytest.raises(ConfigError, match=name):
            PlannerConfig(**{name: val})


def test_cost_factor_is_one_when_clear_and_one_plus_weight_at_the_minimum():
    cfg = PlannerConfig(clearance=1.2, prefer=0.6, weight=3.0)
    f = cfg.cost_factor(np.array([5.0, 1.8, 1.5, 1.2, 0.5]))
    np.testing.assert_allclose(f, [1.0, 1.0, 1.0 + 3.0 * 0.25, 4.0, 4.0], rtol=1e-12)
    assert np.all(PlannerConfig(prefer=0.0).cost_factor(np.array([0.0, 9.0])) == 1.0)


# ---------------------------------------------------------------- search
def test_narrow_gap_is_taken_and_flown_through_its_middle():
    # surfaces 3.9 m apart: a centred path keeps 1.65 m, more than the 1.15 m minimum but
    # less than the preferred 1.75 m; going around costs far more, so the gap is taken
    pl = GridPlanner(gap_pair(3.9), PlannerConfig(clearance=1.15, radius=R, prefer=0.6))
    plan = pl.plan(START, GOAL)
    assert plan.ok
    assert plan.length < 14.0 * 1.1  # straight line is 14 m
    assert x_at_gap(plan.path) == pytest.approx(15.0, abs=0.3)
    c = pl.clearance(plan.path[1:-1])
    assert c.min() >= 1.15 - 1e-9
    assert c.min() > 1.4  # not pulled to either side (grid nodes are 0.25 m off-centre)


def test_gap_below_the_minimum_is_closed_and_the_path_goes_around():
    # centred clearance 1.0 m < 1.15 m: not usable
    pl = GridPlanner(gap_pair(2.6), PlannerConfig(clearance=1.15, radius=R))
    plan = pl.plan(START, GOAL)
    assert plan.ok
    assert abs(x_at_gap(plan.path) - 15.0) > 3.0  # outside the pair
    assert pl.clearance(plan.path[1:-1]).min() >= 1.15 - 1e-9


def test_wide_detour_preferred_over_hugging_when_it_costs_little():
    # one cylinder 1.6 m left of the straight line: the straight path keeps 0.3 m clearance;
    # the weighted path keeps at least the preferred clearance where there is room
    pl = GridPlanner(cylinders((13.4, 15.0)), PlannerConfig(clearance=1.0, radius=R))
    plan = pl.plan(START, GOAL)
    assert plan.ok
    c = pl.clearance(plan.path)
    assert c.min() >= pl.config.preferred - 0.1
    assert plan.length < 14.0 + 2.0


def test_weight_zero_hugs_the_minimum_and_weight_buys_clearance():
    world = cylinders((13.4, 15.0))
    lean = GridPlanner(world, PlannerConfig(clearance=1.0, radius=R, prefer=0.6, weight=0.0))
    wide = GridPlanner(world, PlannerConfig(clearance=1.0, radius=R, prefer=0.6, weight=6.0))
    a, b = lean.plan(START, GOAL), wide.plan(START, GOAL)
    assert a.ok and b.ok
    ca, cb = lean.clearance(a.path).min(), wide.clearance(b.path).min()
    assert ca < 1.3 and cb > 1.5 and cb > ca + 0.3
    assert a.length <= b.length + 1e-9


def test_unreachable_goal_gives_a_failed_plan_with_the_goal():
    # a wall of local points across the tank
    pts = np.array([[x, 15.0, z] for x in np.arange(0.0, 30.01, 0.25) for z in range(0, 21)])
    pl = GridPlanner(cylinders(), PlannerConfig(clearance=1.15, radius=R, slab=1.0))
    plan = pl.plan(START, GOAL, pts)
    assert not plan.ok and math.isinf(plan.length) and plan.path.shape == (0, 3)
    np.testing.assert_array_equal(plan.waypoint, GOAL)


def test_bad_start_goal_and_empty_path_raise():
    pl = GridPlanner(cylinders())
    with pytest.raises(InputError, match="finite"):
        pl.plan(np.array([1.0, np.nan, 2.0]), GOAL)
    with pytest.raises(InputError, match="finite"):
        pl.plan(START, np.zeros(2))
    with pytest.raises(InputError, match="empty"):
        pl.lookahead(START, np.zeros((0, 3)))


# ---------------------------------------------------------------- smoothing
def test_smoothing_straightens_a_zigzag_in_free_space_and_resamples():
    pl = GridPlanner(cylinders(), PlannerConfig(cell=0.5))
    zig = np.array([[5.0 + (i % 2) * 0.5, 5.0 + i * 0.5, 10.0] for i in range(21)])
    zig[-1] = [5.0, 15.0, 10.0]
    out = pl.smooth(zig)
    np.testing.assert_allclose(out[0], zig[0])
    np.testing.assert_allclose(out[-1], zig[-1])
    np.testing.assert_allclose(out[:, 0], 5.0, atol=1e-12)  # one straight segment
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert steps.max() <= 0.5 + 1e-9


def test_smoothing_does_not_pull_a_gap_path_to_the_edge():
    pl = GridPlanner(gap_pair(3.4), PlannerConfig(clearance=1.15, radius=R))
    # hand-made path: approach off-centre, cross the gap in its middle, leave off-centre
    raw = np.array([[13.0, 8.0, 10.0], [15.0, 13.0, 10.0], [15.0, 15.0, 10.0],
                    [15.0, 17.0, 10.0], [17.0, 22.0, 10.0]])  # fmt: skip
    out = pl.smooth(raw)
    c_raw = pl.clearance(raw[1:-1]).min()
    assert pl.clearance(out).min() >= c_raw - pl.config.tolerance - 1e-6
    assert x_at_gap(out) == pytest.approx(15.0, abs=0.05)


@settings(max_examples=25, deadline=None)
@given(
    st.floats(12.0, 18.0),
    st.floats(12.0, 18.0),
    st.floats(3.0, 5.0),
)
def test_smoothed_plans_never_go_below_the_minimum_clearance(x0, x1, gap):
    pl = GridPlanner(gap_pair(gap), PlannerConfig(clearance=1.15, radius=R))
    plan = pl.plan(np.array([x0, 8.0, 10.0]), np.array([x1, 22.0, 10.0]))
    assert plan.ok
    # sampled densely along every segment, not only at the vertices
    dense = pl._resample(plan.path) if plan.path.shape[0] else plan.path
    fine = np.vstack([a + s * (b - a) for a, b in itertools.pairwise(dense)
                      for s in np.linspace(0, 1, 6)[:, None]])  # fmt: skip
    assert pl.clearance(fine).min() >= 1.15 - 0.02
    assert not pl.blocked(plan.path[0], plan.waypoint)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([math.inf, 2.6, 0.7]), st.booleans())
def test_clearance_to_local_points_is_the_nearest_within_reach_as_a_kd_tree_finds_it(
    seed, reach, on_grid
):
    # the planner's search of its x-sorted points against scipy's k-d tree query with the
    # same distance bound, bit for bit (points and positions on a grid give ties)
    rng = np.random.default_rng(seed)
    points = rng.uniform(0.0, 30.0, (int(rng.integers(1, 150)), 3))
    x = rng.uniform(0.0, 30.0, (int(rng.integers(1, 200)), 3))
    if on_grid:
        points, x = np.round(points * 4.0) / 4.0, np.round(x * 2.0) / 2.0
    pl = GridPlanner(World(Tank((30.0, 30.0, 30.0)), ()), PlannerConfig(radius=R))
    walls = np.minimum.reduce([x[:, 0], x[:, 1], 30.0 - x[:, 0], 30.0 - x[:, 1], 30.0 - x[:, 2]])
    want = np.minimum(walls, cKDTree(points).query(x, distance_upper_bound=reach)[0]) - R
    np.testing.assert_array_equal(pl._clearance(x, pl.index(points), reach), want)


def _keeps(pl: GridPlanner, a, b, need: float, points) -> bool:
    """The shortcut rule by its definition: every clearance sampled every ``step`` along
    ``a``–``b`` keeps ``need``, or (from a start inside it) does not get closer."""
    n = max(2, math.ceil(float(np.linalg.norm(b - a)) / pl.config.step) + 1)
    c = pl.clearance(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a), points)
    return bool(np.all(c[1:] >= min(float(c[0]), need) - 1e-6))


def _need(pl: GridPlanner, kept: float) -> float:
    cfg = pl.config
    return max(cfg.clearance, min(kept - cfg.tolerance, cfg.preferred))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(8, 30))
def test_batched_shortcuts_and_lookahead_pick_the_farthest_vertex_the_rule_allows(seed, k):
    # a random walk through random local points, smoothed and looked ahead on by the planner
    # (segments checked in batches, far points not searched for) and by the definition
    rng = np.random.default_rng(seed)
    points = rng.uniform([10.0, 10.0, 9.0], [20.0, 20.0, 11.0], (40, 3))
    path = np.cumsum(np.vstack([[10.0, 10.0, 10.0], rng.normal(0.4, 0.3, (k, 3)) * [1, 1, 0.1]]), 0)
    pl = GridPlanner(cylinders((14.0, 17.0)), PlannerConfig(clearance=1.0, radius=R))
    c = pl.clearance(path, points)
    keep, i, last = [0], 0, path.shape[0] - 1
    while i < last:
        need = [_need(pl, float(c[i + 1 : j].min())) for j in range(last, i + 1, -1)]
        ok = [j for j, n in zip(range(last, i + 1, -1), need, strict=True)
              if _keeps(pl, path[i], path[j], n, points)]  # fmt: skip
        i = ok[0] if ok else i + 1
        keep.append(i)
    np.testing.assert_array_equal(pl.smooth(path, points), pl._resample(path[keep]))
    # from the first vertex: the farthest vertex within the horizon the rule allows
    want = path[1]
    for j in range(last, 0, -1):
        kept = float(pl.clearance(path[1 : j + 1], points).min())
        near = np.linalg.norm(path[j] - path[0]) <= pl.config.horizon
        if near and _keeps(pl, path[0], path[j], _need(pl, kept), points):
            want = path[j]
            break
    np.testing.assert_array_equal(pl.lookahead(path[0], path, points), want)


# ---------------------------------------------------------------- lookahead
def test_lookahead_sees_past_vertices_but_not_through_the_obstacle():
    pl = GridPlanner(cylinders((15.0, 15.0)), PlannerConfig(clearance=1.0, radius=R, horizon=6.0))
    plan = pl.plan(START, GOAL)
    assert plan.ok
    wp = plan.waypoint
    d = float(np.linalg.norm(wp - START))
    assert 2.0 < d <= 6.0 + 1e-9  # far ahead, within the horizon
    assert not pl.blocked(START, wp)
    # from halfway along, the lookahead is a later vertex than from the start
    mid = plan.path[plan.path.shape[0] // 2]
    wp2 = pl.lookahead(mid, plan.path)
    assert wp2[1] > wp[1]
    assert not pl.blocked(mid, wp2)


def test_lookahead_of_a_one_vertex_path_is_that_vertex():
    pl = GridPlanner(cylinders())
    np.testing.assert_array_equal(pl.lookahead(START, GOAL[None, :]), GOAL)


# ---------------------------------------------------------------- level legs, turning back
def band_of_points(y: float, x0: float, x1: float, z0: float, z1: float) -> np.ndarray:
    """Local points filling the plane y = ``y`` between x0..x1 and z0..z1 [m], (k, 3)."""
    xs, zs = np.arange(x0, x1 + 1e-9, 0.25), np.arange(z0, z1 + 1e-9, 0.25)
    return np.array([[x, y, z] for x in xs for z in zs])


def test_level_leg_goes_around_at_its_height_not_over():
    # an 8 m wide, 1 m tall unmapped obstacle across the line: over it (≈ 2 m up) is
    # shorter than around it (≈ 5.5 m aside), but a level leg stays at its height
    pl = GridPlanner(cylinders(), PlannerConfig(clearance=1.2, radius=R))
    pts = band_of_points(15.0, 11.0, 19.0, 9.5, 10.5)
    plan = pl.plan(START, GOAL, pts)
    assert plan.ok
    np.testing.assert_allclose(plan.path[:, 2], 10.0, atol=1e-9)
    assert pl.clearance(plan.path[1:-1], pts).min() >= 1.2 - 1e-9
    # a slab search that prices climbing like flat flight goes over it instead
    cfg = PlannerConfig(clearance=1.2, radius=R, level_band=0.1, climb_cost=1.0)
    over = GridPlanner(cylinders(), cfg)
    plan2 = over.plan(START, GOAL + np.array([0.0, 0.0, 0.3]), pts)
    assert plan2.ok and plan2.path[:, 2].max() > 11.0
    # a level leg blocked wall to wall at its height still finds the way over or under
    wall = band_of_points(15.0, 0.0, 30.0, 10.0, 10.0)
    plan3 = pl.plan(START, GOAL, wall)
    assert plan3.ok and np.abs(plan3.path[:, 2] - 10.0).max() >= 1.5  # over or under


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_turning_back_costs_the_braking_distance(side):
    # a cylinder squarely on the line: both ways round are equally long; a drone already
    # moving to one side keeps to it, whichever side that is
    pl = GridPlanner(cylinders((15.0, 15.0)), PlannerConfig(clearance=1.0, radius=R))
    start = np.array([15.0, 11.0, 10.0])
    v = np.array([2.0 * side, 0.5, 0.0])
    plan = pl.plan(start, GOAL, velocity=v)
    assert plan.ok
    assert np.sign(x_at_gap(plan.path) - 15.0) == side
    assert np.sign(plan.waypoint[0] - 15.0) == side
    # at rest there is no entry cost: the same plan as without a velocity
    rest = pl.plan(start, GOAL, velocity=np.zeros(3))
    np.testing.assert_array_equal(rest.path, pl.plan(start, GOAL).path)
