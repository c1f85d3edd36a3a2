"""World primitives and exact distance queries."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safefly.errors import ConfigError, InputError, SafeflyError
from safefly.world import Box, Cylinder, Segment, Tank, World


def _world() -> World:
    return World(
        Tank((20.0, 20.0, 20.0)),
        (
            Cylinder((5.0, 5.0), 1.0, (0.0, 10.0), name="valve"),
            Segment((0.0, 15.0, 10.0), (20.0, 15.0, 10.0), 0.2, known=False),
            Box((8.0, 8.0, 0.0), (12.0, 12.0, 4.0)),
        ),
    )


def test_hand_computed_distances() -> None:
    w = _world()
    pts = np.array(
        [
            [1.0, 2.0, 3.0],  # nearest: wall x = 0 at 1
            [5.0, 7.5, 5.0],  # cylinder side: 2.5 - 1 = 1.5
            [5.0, 5.0, 12.0],  # cylinder top cap: 2
            [10.0, 15.0, 11.0],  # segment: 1 - 0.2 = 0.8
            [10.0, 10.0, 5.0],  # box top: 1
            [13.0, 13.0, 5.0],  # box top edge corner: sqrt(1+1+1)
        ]
    )
    d = w.distance(pts)
    np.testing.assert_allclose(d, [1.0, 1.5, 2.0, 0.8, 1.0, np.sqrt(3.0)], atol=1e-12)
    per = w.obstacle_distances(pts)
    assert per.shape == (6, 4)
    np.testing.assert_allclose(per[0, 0], 1.0)
    np.testing.assert_allclose(per[2, 1], 2.0)


def test_distances_with_and_without_closest_points_agree() -> None:
    """``distance`` (no closest points) and ``nearest`` (with them) give the same values."""
    w = _world()
    pts = np.random.default_rng(5).uniform(-2.0, 22.0, (400, 3))
    np.testing.assert_array_equal(w.nearest(pts)[0], w.distance(pts))
    np.testing.assert_array_equal(w.obstacle_distances(pts), w._query(pts)[0])


def test_signed_inside_and_outside() -> None:
    w = _world()
    pts = np.array([[5.0, 5.5, 5.0], [10.0, 10.0, 2.0], [10.0, 15.0, 10.1], [-1.0, 5.0, 5.0]])
    d = w.distance(pts)
    np.testing.assert_allclose(d, [-0.5, -2.0, -0.1, -1.0], atol=1e-12)


def test_nearest_points_lie_on_surfaces() -> None:
    w = _world()
    rng = np.random.default_rng(3)
    pts = rng.uniform(-1.0, 21.0, (500, 3))
    dist, closest = w.nearest(pts)
    # The closest point is at |dist| from the query point ...
    np.testing.assert_allclose(np.linalg.norm(pts - closest, axis=1), np.abs(dist), atol=1e-9)
    # ... and on the surface of some primitive.
    on_surface = np.abs(w.obstacle_distances(closest)).min(axis=1)
    assert np.max(on_surface) < 1e-9


@settings(max_examples=60, deadline=None)
@given(
    st.tuples(*[st.floats(0.5, 19.5)] * 3),
    st.floats(0.05, 2.0),
)
def test_distance_is_exact_against_sampling(p: tuple[float, float, float], r: float) -> None:
    """Distance to a capsule equals the minimum over a dense surface sample (within resolution)."""
    seg = Segment((3.0, 4.0, 5.0), (15.0, 12.0, 9.0), r)
    w = World(Tank(), (seg,))
    d = w.obstacle_distances(np.array([p]))[0, 1]
    a, b = np.array(seg.a), np.array(seg.b)
    t = np.linspace(0.0, 1.0, 4001)
    axis = a + t[:, None] * (b - a)
    brute = np.linalg.norm(axis - np.array(p), axis=1).min() - r
    assert abs(d - brute) < 2e-3


def test_known_only_and_lipschitz() -> None:
    w = _world()
    k = w.known_only()
    assert len(k.obstacles) == 2 and all(o.known for o in k.obstacles)
    assert k.tank == w.tank
    # Distance fields are 1-Lipschitz.
    rng = np.random.default_rng(0)
    p = rng.uniform(0.0, 20.0, (200, 3))
    q = p + rng.normal(0.0, 0.1, p.shape)
    assert np.all(np.abs(w.distance(p) - w.distance(q)) <= np.linalg.norm(p - q, axis=1) + 1e-12)


@pytest.mark.parametrize(
    "make",
    [
        lambda: Tank((20.0, -1.0, 20.0)),
        lambda: Tank((20.0, 20.0)),
        lambda: Cylinder((1.0, 2.0), 0.0),
        lambda: Cylinder((1.0, 2.0), 1.0, (5.0, 5.0)),
        lambda: Cylinder((1.0, np.nan), 1.0),
        lambda: Segment((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.1),
        lambda: Segment((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), -0.1),
        lambda: Box((0.0, 0.0, 0.0), (1.0, 0.0, 1.0)),
        lambda: Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), known="yes"),
        lambda: World(Tank(), (Tank(),)),
        lambda: World("tank", ()),
    ],
)
def test_bad_config_raises(make) -> None:
    with pytest.raises(ConfigError):
        make()


def test_bad_points_raise() -> None:
    w = _world()
    with pytest.raises(InputError):
        w.distance(np.zeros((4, 2)))
    with pytest.raises(SafeflyError):
        w.distance(np.array([[np.nan, 1.0, 1.0]]))


def test_primitives_are_hashable_values() -> None:
    c1 = Cylinder(np.array([1.0, 2.0]), 0.5)
    c2 = Cylinder((1, 2), 0.5)
    assert c1 == c2 and hash(c1) == hash(c2)
    assert isinstance(c1.center, tuple)
