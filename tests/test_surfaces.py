"""Planes of the detection memory (``[filter] surfaces``): the fit, its rows, and slides.

A target's bearing cone brakes a slide along a wall (docs/filter.md, "Slides in targets
mode"); with ``surfaces = true`` a detection on a plane of remembered target points gets
the plane's rows instead. The closed-loop tests check true distances from the world.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from safefly import FilterConfig
from safefly.constraints.targets import _plane_rows
from safefly.errors import ConfigError
from safefly.radar.persistence import PlaneFitConfig, _planes
from safefly.scenarios import load_scenario, simulate
from safefly.scenarios.loader import parse_scenario

D_SAFE = 1.0
FIT = PlaneFitConfig()
PILOT_TANGENT = 2.1213  # the 45° stick's component along the wall [m/s]


def _wall(y: float = 5.0, step: float = 0.5) -> np.ndarray:
    """Target points on the plane ``y = const``, x in [0, 4], z in [8, 10]."""
    xs, zs = np.arange(0.0, 4.01, step), np.arange(8.0, 10.01, step)
    return np.array([[x, y, z] for x in xs for z in zs])


P = np.array([2.0, 3.0, 9.0])  # the drone, 2 m in front of the wall y = 5
W = np.array([2.0, 5.0, 9.0])  # a detection on it: the wall's foot, seen square on
NOISE = math.radians(5.0)


def _fit(
    q: np.ndarray,
    owner: np.ndarray,
    w: np.ndarray,
    p: np.ndarray,
    feet: np.ndarray | None = None,
) -> np.ndarray:
    feet = np.array([W]) if feet is None else feet
    dirs = (feet - p) / np.linalg.norm(feet - p, axis=1, keepdims=True)
    out = np.zeros((1, 10))
    _planes(
        q, owner, w[None, :], p, FIT.radius, FIT.min_points, FIT.min_extent, FIT.tolerance,
        feet.reshape(-1, 3), dirs.reshape(-1, 3), NOISE, out,
    )  # fmt: skip
    return out[0]


def test_plane_of_a_wall_and_its_frame() -> None:
    q = _wall()
    frame = _fit(q, np.full(len(q), -1), W, P)
    tol = FIT.tolerance
    assert frame[0] == 1.0
    np.testing.assert_allclose(frame[1:4], [0.0, 1.0, 0.0], atol=1e-12)  # away from the drone
    assert abs(frame[1:4] @ frame[4:7]) < 1e-12 and abs(np.linalg.norm(frame[4:7]) - 1) < 1e-12
    # the longest axis is x (4 m), the other z (2 m), within the 4 m neighbourhood
    spans = sorted([4.0, 2.0])
    np.testing.assert_allclose(sorted(frame[7:9]), [4 * tol / spans[1], 4 * tol / spans[0]])
    assert frame[9] == pytest.approx(2.0 - 2 * tol, abs=1e-12)


@pytest.mark.parametrize(
    "case",
    [
        "target in front",
        "sample in front",
        "line",
        "few",
        "query off",
        "drone at the wall",
        "no foot",
        "foot oblique",
    ],
)
def test_no_plane(case: str) -> None:
    q, p, w, feet = _wall(), P, W, None
    owner = np.full(len(q), -1)
    if case == "target in front":
        q, owner = np.vstack([q, [1.0, 4.8, 9.0]]), np.append(owner, -1)
    elif case == "sample in front":
        q, owner = np.vstack([q, [1.0, 4.8, 9.0]]), np.append(owner, 2)
    elif case == "line":
        q = q[q[:, 2] == 9.0]
        owner = owner[: len(q)]
    elif case == "few":
        q, owner = q[:5], owner[:5]
    elif case == "query off":
        w = W - [0.0, 2 * FIT.tolerance, 0.0]
    elif case == "drone at the wall":
        p = np.array([2.0, 5.0 - 1.5 * FIT.tolerance, 9.0])
    elif case == "no foot":
        feet = np.zeros((0, 3))
    elif case == "foot oblique":  # on the plane, 45° off its normal
        feet = np.array([[4.0, 5.0, 9.0]])
    assert _fit(q, owner, w, p, feet)[0] == 0.0


def test_parallel_edges_of_two_beams_make_no_plane() -> None:
    """Each beam reports its nearest edge, a line of points; two parallel lines are
    coplanar, but no target sees that plane square on (campaign flight 7018: the plane
    through a beam's and a box's edges let the drone to 0.21 m of the box)."""
    xs = np.arange(0.0, 4.01, 0.5)
    q = np.array([[x, 5.0, 8.0] for x in xs] + [[x, 5.6, 8.8] for x in xs])
    owner = np.full(len(q), -1)
    p = np.array([2.0, 6.5, 9.5])  # in front of both edges, seeing them obliquely
    feet = np.array([[2.0, 5.0, 8.0], [2.0, 5.6, 8.8]])
    assert _fit(q, owner, feet[1], p, feet)[0] == 0.0


def test_range_sample_behind_the_plane_keeps_it() -> None:
    q = np.vstack([_wall(), [1.0, 5.5, 9.0]])
    owner = np.append(np.full(len(q) - 1, -1), 3)
    assert _fit(q, owner, W, P)[0] == 1.0


@seed(20261225)
@settings(max_examples=300, deadline=None)
@given(
    axis=st.tuples(*[st.floats(-1, 1)] * 3),
    normal=st.tuples(*[st.floats(-1, 1)] * 3),
    tans=st.tuples(st.floats(0.0, 0.3), st.floats(0.0, 0.3)),
    distance=st.floats(1.3, 5.0),
    v=st.tuples(*[st.floats(-3, 3)] * 3),
    mix=st.tuples(st.floats(-1, 1), st.floats(-1, 1)),
)
def test_plane_rows_bound_every_normal_of_the_cone(axis, normal, tans, distance, v, mix) -> None:
    """A velocity that meets the four rows moves towards the plane at most at ``v_stop``
    along every normal of the cone ``n + α·a + β·(n × a)``, ``|α| ≤ tan_a``, ``|β| ≤ tan_b``.
    """
    n = np.array(normal)
    a = np.cross(n, axis)
    if np.linalg.norm(n) < 0.1 or np.linalg.norm(a) < 0.1:
        return
    n, a = n / np.linalg.norm(n), a / np.linalg.norm(a)
    frame = np.array([1.0, *n, *a, *tans, distance])
    A, ub = np.zeros((4, 3)), np.zeros(4)
    standoff, two_a, at = D_SAFE + 0.25, 6.0, 3.0
    _plane_rows(A, ub, 0, frame, standoff, two_a, at, 0.0, 0.0, 0.0, 0.0)
    vv = np.array(v)
    room = distance - standoff
    v_stop = max(-at + math.sqrt(at * at + two_a * max(room, 0.0)), 0.0)
    assert np.all(np.isfinite(ub)) and np.all(ub >= 0.0)
    if np.all(A @ vv <= ub):
        u = n + mix[0] * tans[0] * a + mix[1] * tans[1] * np.cross(n, a)
        assert u @ vv / np.linalg.norm(u) <= v_stop + 1e-9


@seed(20261225)
@settings(max_examples=300, deadline=None)
@given(
    n=st.integers(0, 40),
    spread=st.floats(0.0, 5.0),
    flat=st.floats(0.0, 0.2),
    draws=st.integers(0, 2**32 - 1),
)
def test_any_cloud_gives_a_finite_frame_or_none(n, spread, flat, draws) -> None:
    """Clouds of any shape (identical points, lines, slabs, noise) and feet anywhere:
    every frame is all zero or a unit normal, a unit axis at right angles to it, finite
    tangents ≥ 0 and a positive distance, with the drone in front of the plane."""
    rng = np.random.default_rng(draws)
    q = rng.normal(size=(n, 3)) * [spread, spread, flat] + [0.0, 0.0, 5.0]
    owner = np.where(rng.random(n) < 0.8, -1, 0)
    p = rng.normal(size=3) * 2.0
    query = np.vstack([q[: min(n, 4)], rng.normal(size=(2, 3))])
    feet = np.vstack([q[: min(n, 3)], rng.normal(size=(1, 3))])
    dirs = (feet - p) / np.maximum(np.linalg.norm(feet - p, axis=1, keepdims=True), 1e-12)
    out = np.zeros((len(query), 10))
    _planes(
        q, owner, query, p, FIT.radius, FIT.min_points, FIT.min_extent, FIT.tolerance,
        feet, dirs, NOISE, out,
    )  # fmt: skip
    assert np.all(np.isfinite(out))
    for f in out:
        if f[0] == 0.0:
            assert not f.any()
            continue
        n_, a_ = f[1:4], f[4:7]
        assert abs(np.linalg.norm(n_) - 1) < 1e-9 and abs(np.linalg.norm(a_) - 1) < 1e-9
        assert abs(n_ @ a_) < 1e-9 and f[7] >= 0 and f[8] >= 0 and f[9] > 0


def test_config_checks() -> None:
    with pytest.raises(ConfigError, match="surface_points"):
        FilterConfig(surface_points=2)
    with pytest.raises(ConfigError, match="surfaces"):
        FilterConfig(surfaces=1)
    with pytest.raises(ConfigError, match="surface_tolerance"):
        FilterConfig(surface_tolerance=0.0)
    with pytest.raises(ConfigError, match="min_points"):
        PlaneFitConfig(min_points=2)


def _long_wall(obstacles: str = "", faults: str = "", surfaces: bool = True) -> object:
    """45° stick into the +y wall of a 40 m long tank (targets + up/down), 12 s."""
    import tomllib

    text = f"""
name = "long-slide"
duration = 12.0
algorithm = "safefly"
[tank]
size = [40.0, 20.0, 20.0]
[drone]
start = [3.0, 12.0, 10.0]
yaw = 45.0
[radar]
mode = "targets"
up_down = true
{faults}
[filter]
d_safe = {D_SAFE}
surfaces = {"true" if surfaces else "false"}
[pilot]
commands = [ {{ t = 0.0, v = [2.1213, 2.1213, 0.0] }} ]
{obstacles}
"""
    return parse_scenario(tomllib.loads(text), "long-slide")


def test_slide_along_a_wall_at_the_pilots_speed() -> None:
    """Over the last 2 s the slide follows ≥ 90 % of the stick's tangential component,
    with the clearance kept (the cones alone: the baseline below)."""
    sc = _long_wall()
    log = simulate(sc)
    last = log.t >= log.t[-1] - 2.0
    speed = float(log.velocity[last, 0].mean())
    assert speed >= 0.9 * PILOT_TANGENT, speed
    assert log.clearance.min() >= D_SAFE - 0.02
    wall = 20.0 - log.position[last, 1] - log.radius
    assert wall.max() <= D_SAFE + 0.5  # along the wall, not pushed off it
    # the numbers docs/filter.md quotes
    assert round(speed, 2) == 2.0 and round(float(wall.mean()), 2) == 1.21
    base = simulate(_long_wall(surfaces=False))
    assert round(float(base.velocity[last, 0].mean()), 2) == 1.56
    assert round(float((20.0 - base.position[last, 1] - base.radius).mean()), 2) == 1.44


FIN = """
[[obstacles]]
type = "box"
name = "fin"
min = [18.0, 18.6, 0.0]
max = [18.1, 20.0, 20.0]
known = false
"""
PIPE = """
[[obstacles]]
type = "cylinder"
name = "pipe"
center = [18.0, 18.5]
radius = 0.3
z = [0.0, 20.0]
known = false
"""


@pytest.mark.parametrize(
    ("what", "obstacles", "clearance"), [("fin", FIN, 1.007), ("pipe", PIPE, 1.007)]
)
def test_slide_stops_for_what_stands_out_of_the_wall(
    what: str, obstacles: str, clearance: float
) -> None:
    """A fin or a pipe standing 1.4–1.5 m out of the wall in the slide's lane: the drone
    gets there 1.9–2.0 s sooner than with the cones alone and stops at d_safe from it (its
    points lie off the wall's plane, so the planes near it fail)."""
    log = simulate(_long_wall(obstacles))
    base = simulate(_long_wall(obstacles, surfaces=False))
    assert round(float(log.clearance.min()), 3) == clearance, what
    assert log.position[:, 0].max() < 18.0 - D_SAFE - 0.25 + 0.05, what

    def at_15(flight: object) -> float:
        return float(flight.t[np.argmax(flight.position[:, 0] > 15.0)])

    assert round(at_15(base) - at_15(log), 1) in (1.9, 2.0), what
    assert round(float(base.clearance.min()), 2) in (1.05, 1.06), what


@pytest.mark.parametrize(
    "faults",
    [
        "p_miss = 0.3",
        "p_outlier = 0.2\noutlier_magnitude = 3.0",
        "noise_std = 0.02",
    ],
)
def test_slide_with_sensor_faults(faults: str) -> None:
    """Misses, outliers and range noise: the planes fail where the points scatter, the
    clearance holds (range noise within its 3σ allowance)."""
    log = simulate(_long_wall(FIN, faults))
    assert log.clearance.min() >= D_SAFE - 0.05, faults


def test_inside_corner_flies_as_with_the_cones() -> None:
    """The corner's two walls are not one plane: ``filter-corner`` flies the same."""
    logs = []
    for surfaces in (True, False):
        sc = load_scenario("filter-corner")
        logs.append(simulate(dataclasses.replace(sc, filter={**sc.filter, "surfaces": surfaces})))
    np.testing.assert_array_equal(logs[0].position, logs[1].position)
    assert logs[0].clearance.min() >= D_SAFE - 0.02
