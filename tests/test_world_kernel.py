"""The compiled distances of :meth:`World.obstacle_distances` against the numpy formulas.

The reference is the world's numpy query (``World._query``, which :meth:`World.nearest`
uses): the same formulas, vectorised. The kernel evaluates them operation by operation in
the same order, so every float must be the same bits, on random worlds of every primitive
type and on points placed where the formulas switch branches: on the surfaces, axes, end
points, corners and faces, inside the obstacles and outside the tank.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safefly.errors import InputError
from safefly.world import Box, Cylinder, Obstacle, Segment, Tank, World

# Parameters are drawn without -0.0 (``+ 0.0`` turns it into 0.0): see
# test_negative_zero_coordinates_give_equal_values.
coord = st.one_of(
    st.sampled_from([0.0, 1.0, 2.5, 5.0, 10.0, 20.0]),
    st.floats(-5.0, 25.0, allow_nan=False).map(lambda v: v + 0.0),
)
length = st.one_of(st.sampled_from([0.5, 1.0, 2.0]), st.floats(1e-3, 12.0).map(lambda v: v + 0.0))


@st.composite
def cylinders(draw: st.DrawFn) -> Cylinder:
    z0 = draw(coord)
    return Cylinder((draw(coord), draw(coord)), draw(length), (z0, z0 + draw(length)))


@st.composite
def segments(draw: st.DrawFn) -> Segment:
    a = np.array([draw(coord), draw(coord), draw(coord)])
    if draw(st.booleans()):  # along an axis (a pipe, a stiffener)
        d = np.zeros(3)
        d[draw(st.integers(0, 2))] = draw(length) * draw(st.sampled_from([-1.0, 1.0]))
    else:
        d = np.array([draw(st.floats(-10.0, 10.0)) for _ in range(3)])
        if np.linalg.norm(d) < 1e-6:
            d = np.array([1.0, 0.0, 0.0])
    return Segment(tuple(a), tuple(a + d), draw(length))


@st.composite
def boxes(draw: st.DrawFn) -> Box:
    lo = np.array([draw(coord), draw(coord), draw(coord)])
    return Box(tuple(lo), tuple(lo + np.array([draw(length) for _ in range(3)])))


@st.composite
def worlds(draw: st.DrawFn) -> World:
    size = tuple(draw(st.sampled_from([1.0, 5.0, 20.0]) | st.floats(0.5, 30.0)) for _ in range(3))
    obstacles = draw(st.lists(st.one_of(cylinders(), segments(), boxes()), max_size=7))
    return World(Tank(size), tuple(obstacles))


def _features(o: Obstacle) -> list[np.ndarray]:
    """Points where the distance formulas of ``o`` switch branches or degenerate."""
    if isinstance(o, Cylinder):
        (cx, cy), r, (z0, z1) = o.center, o.radius, o.z
        zc = 0.5 * (z0 + z1)
        return [
            np.array(p)
            for p in [
                (cx, cy, zc),  # on the axis, inside
                (cx, cy, z0),
                (cx, cy, z1),  # on the axis, on the caps
                (cx, cy, z1 + 1.0),
                (cx, cy, z0 - 1.0),  # on the axis, outside
                (cx + r, cy, zc),
                (cx, cy - r, z1),  # on the side and on the rim
                (cx + 2.0 * r, cy, z1 + r),  # outside the rim
                (cx + 0.5 * r, cy, zc + 0.25 * (z1 - z0)),  # inside, off the axis
            ]
        ]
    if isinstance(o, Segment):
        a, b = np.array(o.a), np.array(o.b)
        d = b - a
        normal = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 * np.linalg.norm(d) else [1, 0, 0])
        normal *= o.radius / np.linalg.norm(normal)
        return [
            a,
            b,
            0.5 * (a + b),  # on the axis
            a - d,
            b + 0.5 * d,  # on the axis beyond the ends
            a + 0.3 * d + normal,  # on the surface
            a + 0.7 * d + 0.5 * normal,  # inside
            b + 3.0 * normal,
            a - normal,
        ]
    lo, hi = np.array(o.min), np.array(o.max)
    mid = 0.5 * (lo + hi)
    return [
        lo,
        hi,
        mid,  # corners and the centre
        np.array([lo[0], mid[1], mid[2]]),
        np.array([mid[0], hi[1], mid[2]]),  # on faces
        np.array([hi[0], hi[1], mid[2]]),  # on an edge
        np.array([mid[0], mid[1], hi[2] + 1.0]),
        hi + 1.0,
        lo - 0.5,  # outside
        0.75 * lo + 0.25 * hi,  # inside, off the centre
    ]


def _points(world: World, seed: int) -> np.ndarray:
    """Random points around and beyond the tank, the features of every primitive and of the
    tank, and the same jittered by tiny and small offsets."""
    size = np.array(world.tank.size)
    rng = np.random.default_rng(seed)
    uniform = rng.uniform(-0.3 * size, 1.3 * size, (300, 3))
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)]) * size
    faces = np.array([[0.0, 0.5, 0.5], [1.0, 0.5, 0.5], [0.5, 0.0, 0.5], [0.5, 0.5, 1.0]])
    tank = np.vstack([corners, faces * size, 0.5 * size, [[0.0, 0.0, 0.5 * size[2]]]])
    special = np.vstack([tank, *[_features(o) for o in world.obstacles]])
    jitter = [special + rng.normal(scale=s, size=special.shape) for s in (1e-12, 1e-6, 1e-2)]
    return np.vstack([uniform, special, *jitter])


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


@settings(max_examples=300, deadline=None)
@given(worlds(), st.integers(0, 2**32 - 1))
def test_kernel_equals_numpy_bit_for_bit(world: World, seed: int) -> None:
    """Every distance of the kernel is the numpy formulas' float, bit for bit."""
    p = _points(world, seed)
    dist = world.obstacle_distances(p)
    assert _same_bits(dist, world._query(p)[0])
    # a point at a time (the size of the hybrid's callers) gives the same rows
    assert _same_bits(np.vstack([world.obstacle_distances(q) for q in p[:40]]), dist[:40])


def test_every_primitive_type_and_column_order() -> None:
    """Columns follow ``obstacles`` when the types are interleaved (each type's columns
    are scattered by the kernel), including worlds with no obstacles."""
    prims: list[Obstacle] = [
        Box((1.0, 1.0, 0.0), (3.0, 2.0, 4.0)),
        Cylinder((6.0, 6.0), 0.5, (0.0, 8.0)),
        Segment((0.0, 9.0, 5.0), (10.0, 9.0, 5.0), 0.1),
        Cylinder((2.0, 7.0), 1.5, (2.0, 3.0)),
        Box((7.0, 1.0, 1.0), (9.0, 3.0, 2.0)),
        Segment((5.0, 5.0, 9.0), (5.0, 5.0, 9.5), 0.3),  # vertical
    ]
    p = _points(World(Tank((10.0, 10.0, 10.0)), tuple(prims)), 7)
    for k in range(len(prims) + 1):
        w = World(Tank((10.0, 10.0, 10.0)), tuple(prims[:k]))
        dist = w.obstacle_distances(p)
        assert dist.shape == (len(p), k + 1)
        assert _same_bits(dist, w._query(p)[0])


def test_negative_zero_coordinates_give_equal_values() -> None:
    """A coordinate of -0.0 gives the same values, but the sign of a zero distance to the
    tank or to a box is not pinned: it is the sign that numpy's ``min`` over the six walls
    or faces keeps when -0.0 and 0.0 tie, which its vectorised reduction leaves to the
    CPU's minimum instruction."""
    w = World(Tank((1.0, 1.0, 1.0)), (Box((0.0, 0.0, 0.0), (0.5, 0.5, 0.5)),))
    v = [-0.0, 0.0, 0.25, 1.0]
    p = np.array([[x, y, z] for x in v for y in v for z in v])
    np.testing.assert_array_equal(w.obstacle_distances(p), w._query(p)[0])


@pytest.mark.parametrize(
    "points",
    [
        np.zeros((0, 3)),
        np.array([1.0, 2.0, 3.0]),
        [[1, 2, 3], [4, 5, 6]],
        np.arange(24.0).reshape(4, 6)[:, 1:4],  # not contiguous
        np.asfortranarray(np.full((5, 3), 2.0)),
        np.full((2, 3), 2.0, dtype=np.float32),
    ],
)
def test_any_array_of_points(points: object) -> None:
    w = World(Tank(), (Cylinder((5.0, 5.0), 1.0), Segment((0, 0, 1), (1, 1, 1), 0.1)))
    ro = np.array(points, dtype=float)
    ro.setflags(write=False)
    dist = w.obstacle_distances(points)
    assert dist.shape == (ro.reshape(-1, 3).shape[0], 3)
    assert _same_bits(w.obstacle_distances(ro), dist)
    assert _same_bits(dist, w._query(points)[0])
    d, c = w.nearest(points)
    assert d.shape == (len(dist),) and c.shape == (len(dist), 3)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_points_raise(bad: float) -> None:
    w = World(Tank(), (Box((1.0, 1.0, 1.0), (2.0, 2.0, 2.0)),))
    p = np.ones((5, 3))
    p[3, 2] = bad
    with pytest.raises(InputError, match="finite"):
        w.obstacle_distances(p)
    with pytest.raises(InputError, match="finite"):
        w.nearest(p)
