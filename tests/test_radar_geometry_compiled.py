"""The compiled range kernels against an independent reference: rays marched through the pyramid.

The reference knows nothing of the kernels' candidates (nearest point, in-plane
minimum, edge-ray entry): it marches rays in many directions of each pyramid through
the world's own signed distance (:meth:`World.obstacle_distances`, exact Euclidean
distance, so sphere tracing never steps through a surface), takes the nearest hit and
zooms in around it. Every marched hit is a point of the obstacle inside the pyramid,
so the exact range can never exceed it, and the zoomed search comes within a
millimetre of the minimum.
"""

from __future__ import annotations

import numpy as np
import pytest

from safefly.radar import RadarConfig, sensor_specs
from safefly.radar.geometry import (
    box_ranges,
    build_pyramids,
    cylinder_ranges,
    halfspace_ranges,
    segment_ranges,
)
from safefly.state import rotation_zxy
from safefly.world import Box, Cylinder, Segment, Tank, World

MAX_RANGE = 5.0
OFFSET = np.array([50.0, 50.0, 50.0])  # the apex in the reference world [m]
CONES = build_pyramids(sensor_specs(RadarConfig(up_down=True)))


def _directions(edges: np.ndarray, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Unit directions (n, 3) at bilinear weights ``(s, t)`` of the four edge rays (4, 3)."""
    u = (
        ((1 - s) * (1 - t))[:, None] * edges[0]
        + (s * (1 - t))[:, None] * edges[1]
        + (s * t)[:, None] * edges[2]
        + ((1 - s) * t)[:, None] * edges[3]
    )
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def _march(sd, u: np.ndarray) -> np.ndarray:
    """Entry distance (n,) along the unit rays ``u`` from the apex by sphere tracing (inf: miss)."""
    t = np.zeros(len(u))
    hit = np.zeros(len(u), dtype=bool)
    live = np.ones(len(u), dtype=bool)
    for _ in range(400):
        d = sd(t[live, None] * u[live])
        idx = np.flatnonzero(live)
        done = d <= 1e-10
        hit[idx[done]] = True
        t[idx[~done]] += d[~done]
        live[idx[done | (t[idx] > MAX_RANGE + 0.5)]] = False
        if not live.any():
            break
    return np.where(hit, t, np.inf)


def _reference(sd, edges: np.ndarray, n: int = 33, levels: int = 4) -> float:
    """Nearest marched hit in the pyramid of the edge rays ``edges`` (4, 3), zooming in."""
    lo_s, hi_s, lo_t, hi_t = 0.0, 1.0, 0.0, 1.0
    best = np.inf
    for _ in range(levels):
        s, t = (
            g.ravel() for g in np.meshgrid(np.linspace(lo_s, hi_s, n), np.linspace(lo_t, hi_t, n))
        )
        dist = _march(sd, _directions(edges, s, t))
        k = int(np.argmin(dist))
        if not np.isfinite(dist[k]):
            return best
        best = min(best, float(dist[k]))
        hs, ht = 2 * (hi_s - lo_s) / (n - 1), 2 * (hi_t - lo_t) / (n - 1)
        lo_s, hi_s = max(s[k] - hs, 0.0), min(s[k] + hs, 1.0)
        lo_t, hi_t = max(t[k] - ht, 0.0), min(t[k] + ht, 1.0)
    return best


def _random_obstacle(rng: np.random.Generator, kind: str):
    """An obstacle near the apex, world frame with the apex at :data:`OFFSET`."""
    c = OFFSET + rng.uniform(-4.0, 4.0, 3)
    if kind == "cylinder":
        z0 = c[2] - rng.uniform(0.0, 3.0)
        return Cylinder((c[0], c[1]), rng.uniform(0.05, 1.2), (z0, z0 + rng.uniform(0.3, 5.0)))
    if kind == "segment":
        d = rng.normal(size=3)
        d *= rng.uniform(0.1, 6.0) / np.linalg.norm(d)
        return Segment(tuple(c - d / 2), tuple(c + d / 2), rng.uniform(0.05, 0.8))
    half = rng.uniform(0.1, 2.0, 3)
    return Box(tuple(c - half), tuple(c + half))


def _exact(obstacle, cones):
    """The compiled ranges (S,) and points (S, 3) of one obstacle, apex-centred."""
    if isinstance(obstacle, Cylinder):
        center = np.array([obstacle.center]) - OFFSET[:2]
        z = np.array([obstacle.z]) - OFFSET[2]
        d, p = cylinder_ranges(center, np.array([obstacle.radius]), z, cones, MAX_RANGE)
    elif isinstance(obstacle, Segment):
        a, b = np.array([obstacle.a]) - OFFSET, np.array([obstacle.b]) - OFFSET
        d, p = segment_ranges(a, b, np.array([obstacle.radius]), cones, MAX_RANGE)
    else:
        lo, hi = np.array([obstacle.min]) - OFFSET, np.array([obstacle.max]) - OFFSET
        d, p = box_ranges(lo, hi, cones, MAX_RANGE)
    return d[0], p[0]


def _check(exact: np.ndarray, points: np.ndarray, sd, cones) -> int:
    """Compare one obstacle's exact ranges with the reference per sensor; return #hits."""
    hits = 0
    for k in range(len(exact)):
        ref = _reference(sd, cones.edges[k])
        ref = ref if ref <= MAX_RANGE else np.inf
        if np.isfinite(exact[k]):
            hits += 1
            q = points[k]
            assert abs(np.linalg.norm(q) - exact[k]) <= 1e-9
            assert abs(sd(q[None])[0]) <= 1e-7  # on the surface
            assert np.all(cones.normals[k] @ q <= 1e-8 * (1 + exact[k]))  # in the pyramid
            # never beyond a marched hit, and within the zoomed search's resolution of it
            assert exact[k] <= ref + 1e-7
            if np.isfinite(ref):
                assert ref - exact[k] <= 2e-3, (k, exact[k], ref)
            else:
                assert exact[k] >= MAX_RANGE - 2e-3
        else:
            assert not np.isfinite(ref), (k, ref)
    return hits


@pytest.mark.parametrize("kind", ["cylinder", "segment", "box"])
def test_primitive_kernels_match_marched_rays(kind: str) -> None:
    rng = np.random.default_rng({"cylinder": 1, "segment": 2, "box": 3}[kind])
    hits = 0
    for case in range(12):
        obstacle = _random_obstacle(rng, kind)
        world = World(Tank((100.0, 100.0, 100.0)), (obstacle,))
        if world.obstacle_distances(OFFSET[None])[0, 1] < 0.05:
            continue  # the apex inside or touching it
        euler = np.zeros(3) if case % 3 == 0 else rng.uniform(-0.6, 0.6, 3) * [1, 1, 5]
        cones = CONES.rotated(rotation_zxy(euler))
        exact, points = _exact(obstacle, cones)

        def sd(x: np.ndarray, world: World = world) -> np.ndarray:
            return world.obstacle_distances(x + OFFSET)[:, 1]

        hits += _check(exact, points, sd, cones)
    assert hits >= 6  # the cases see something


def test_wall_kernel_matches_marched_rays() -> None:
    rng = np.random.default_rng(4)
    normals = np.vstack([-np.eye(3), np.eye(3)])
    hits = 0
    for _ in range(6):
        size = rng.uniform(3.0, 9.0, 3)
        apex = rng.uniform(0.3, 1.0, 3) * size * rng.uniform(0.5, 1.0)
        tank = World(Tank(tuple(size)))
        cones = CONES.rotated(rotation_zxy(rng.uniform(-0.6, 0.6, 3) * [1, 1, 5]))
        h = np.concatenate([apex, size - apex])
        dist, points = halfspace_ranges(normals, h, cones)
        exact = np.where(dist <= MAX_RANGE, dist, np.inf).min(axis=0)
        nearest = np.argmin(dist, axis=0)
        best_points = points[nearest, np.arange(len(exact))]

        def sd(x: np.ndarray, tank: World = tank, apex: np.ndarray = apex) -> np.ndarray:
            return tank.obstacle_distances(x + apex)[:, 0]  # > 0 inside the tank

        hits += _check(exact, best_points, sd, cones)
    assert hits >= 6
