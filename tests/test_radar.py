"""Radar array: exact pyramid geometry (vs a brute-force oracle), output levels, faults, TTC."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safefly.errors import ConfigError, InputError
from safefly.radar import (
    RadarArray,
    RadarConfig,
    RadarFaults,
    TTCEstimator,
    sensor_specs,
    time_to_collision,
)
from safefly.radar.geometry import build_pyramids
from safefly.state import rotation_zxy
from safefly.world import Box, Cylinder, Segment, Tank, World

CFG = RadarConfig(mode="range", up_down=True)
EMPTY = World(Tank((200.0, 200.0, 200.0)))


def _radar(world: World, **kw) -> RadarArray:
    faults = kw.pop("faults", RadarFaults())
    return RadarArray(RadarConfig(**{"up_down": True, **kw}), faults, world)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


# ---------------------------------------------------------------- brute-force oracle


def _oracle(surface: np.ndarray, rotation: np.ndarray, max_range: float) -> np.ndarray:
    """Min distance over surface samples (relative to the apex) inside each pyramid."""
    cones = build_pyramids(sensor_specs(CFG)).rotated(rotation)
    out = np.full(len(cones.normals), np.inf)
    norms = np.linalg.norm(surface, axis=1)
    near = norms <= max_range + 0.1
    pts, norms = surface[near], norms[near]
    side = (
        (pts @ cones.normals.reshape(-1, 3).T).reshape(len(pts), len(cones.normals), 4).max(axis=2)
    )
    inside = side <= 1e-12  # (N, S)
    for s in range(len(cones.normals)):
        if inside[:, s].any():
            out[s] = norms[inside[:, s]].min()
    return np.where(out <= max_range, out, np.inf)


def _cylinder_surface(c: Cylinder, h: float) -> np.ndarray:
    n_t = int(2 * np.pi * c.radius / h) + 8
    n_z = int((c.z[1] - c.z[0]) / h) + 2
    th, zz = np.meshgrid(np.linspace(0, 2 * np.pi, n_t), np.linspace(*c.z, n_z))
    lat = np.stack([c.center[0] + c.radius * np.cos(th), c.center[1] + c.radius * np.sin(th), zz])
    rr, th2 = np.meshgrid(np.linspace(0, c.radius, int(c.radius / h) + 2), np.linspace(0, 7, n_t))
    caps = [
        np.stack(
            [c.center[0] + rr * np.cos(th2), c.center[1] + rr * np.sin(th2), np.full_like(rr, z)]
        )
        for z in c.z
    ]
    return np.concatenate([x.reshape(3, -1).T for x in [lat, *caps]])


def _box_surface(b: Box, h: float) -> np.ndarray:
    lo, hi = np.array(b.min), np.array(b.max)
    pts = []
    for k in range(3):
        o = [i for i in range(3) if i != k]
        u, v = (np.linspace(lo[i], hi[i], int((hi[i] - lo[i]) / h) + 2) for i in o)
        uu, vv = np.meshgrid(u, v)
        for val in (lo[k], hi[k]):
            p = np.empty((*uu.shape, 3))
            p[..., o[0]], p[..., o[1]], p[..., k] = uu, vv, val
            pts.append(p.reshape(-1, 3))
    return np.concatenate(pts)


def _segment_surface(s: Segment, h: float, rng: np.random.Generator) -> np.ndarray:
    a, b = np.array(s.a), np.array(s.b)
    d = b - a
    e1 = np.cross(d, [1.0, 0, 0] if abs(d[0]) < 0.9 * np.linalg.norm(d) else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d / np.linalg.norm(d), e1)
    n_t = max(int(2 * np.pi * s.radius / h), 16)
    th, tt = np.meshgrid(
        np.linspace(0, 2 * np.pi, n_t), np.linspace(0, 1, int(np.linalg.norm(d) / h) + 2)
    )
    lat = (
        a + tt[..., None] * d + s.radius * (np.cos(th)[..., None] * e1 + np.sin(th)[..., None] * e2)
    )
    u = rng.normal(size=(max(int(4 * np.pi * s.radius**2 / h**2), 200), 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return np.concatenate([lat.reshape(-1, 3), a + s.radius * u, b + s.radius * u])


H = 0.01  # surface sampling step [m]


def _check_against_oracle(world: World, surface: np.ndarray, rng: np.random.Generator) -> int:
    """Compare the exact ranges of primitive row 6 to the oracle for random poses; return #hits."""
    radar = _radar(world)
    hits = 0
    for _ in range(7):
        p = rng.uniform(-3.0, 3.0, 3)
        rot = _random_rotation(rng) if rng.random() < 0.7 else np.eye(3)
        if world.obstacle_distances((p + 100.0)[None])[0, 1] < 0.05:
            continue
        dist, pts = radar.true_hits(p + 100.0, rot)
        exact = dist[6]
        brute = _oracle(surface - p, rot, CFG.max_range)
        # The returned point realises the range: it is on the surface and in the pyramid.
        fin = np.isfinite(exact)
        if fin.any():
            q = pts[6][fin]
            np.testing.assert_allclose(np.linalg.norm(q, axis=1), exact[fin], atol=1e-9)
            on = world.obstacle_distances(q + p + 100.0)[:, 1]
            assert np.max(np.abs(on)) < 1e-6
            cones = radar._pyramids.rotated(rot)
            side = np.einsum("sc,sjc->sj", q, cones.normals[fin])
            assert np.all(side <= 1e-8)
        both = np.isfinite(exact) & np.isfinite(brute)
        # (Closer than 0.5 m the pyramid's cross-section is too small for a 1 cm sampling.)
        far = both & (exact >= 0.5)
        # Exact never exceeds any sampled feasible point (it is a minimum) ...
        assert np.all(exact[both] <= brute[both] + 1e-9)
        # ... and is within the sampling resolution of the oracle.
        assert np.all(brute[far] - exact[far] <= 2.5 * H)
        # Every sampled detection is found; an exact hit missed by sampling is within H of range.
        assert np.all(np.isfinite(exact[np.isfinite(brute)]))
        assert np.all(exact[np.isinf(brute) & np.isfinite(exact)] >= CFG.max_range - 3 * H)
        hits += int(fin.sum())
    return hits


def test_cylinders_match_oracle() -> None:
    rng = np.random.default_rng(11)
    hits = 0
    for _ in range(6):
        c = Cylinder(
            tuple(rng.uniform(-3, 3, 2) + 100.0),
            rng.uniform(0.1, 1.2),
            tuple(np.sort(rng.uniform(-3, 3, 2)) + 100.0),
        )
        hits += _check_against_oracle(World(EMPTY.tank, (c,)), _cylinder_surface(c, H) - 100.0, rng)
    assert hits > 25


def test_boxes_match_oracle() -> None:
    rng = np.random.default_rng(12)
    hits = 0
    for _ in range(6):
        lo = rng.uniform(-3, 2, 3)
        b = Box(tuple(lo + 100.0), tuple(lo + rng.uniform(0.2, 3.0, 3) + 100.0))
        hits += _check_against_oracle(World(EMPTY.tank, (b,)), _box_surface(b, H) - 100.0, rng)
    assert hits > 25


def test_segments_match_oracle() -> None:
    rng = np.random.default_rng(13)
    hits = 0
    for r in (0.005, 0.05, 0.4, 1.0, 0.2, 0.7):
        a, b = rng.uniform(-4, 4, 3) + 100.0, rng.uniform(-4, 4, 3) + 100.0
        s = Segment(tuple(a), tuple(b), r)
        h = min(H, r)
        hits += _check_against_oracle(
            World(EMPTY.tank, (s,)), _segment_surface(s, h, rng) - 100.0, rng
        )
    assert hits > 15


def test_tank_walls_match_direction_oracle() -> None:
    """Walls: compare with min of h / (n·u) over a dense grid of directions in each pyramid."""
    rng = np.random.default_rng(14)
    tank = Tank((6.0, 7.0, 8.0))
    radar = _radar(World(tank))
    specs = sensor_specs(radar.config)
    g = np.linspace(-1.0, 1.0, 301)
    for _ in range(15):
        p = rng.uniform(0.3, 5.7, 3) * np.array([1.0, 7 / 6, 8 / 6])
        rot = _random_rotation(rng)
        ranges = radar.scan(0.0, p, rot).ranges
        brute = np.full(len(specs), np.inf)
        for s, spec in enumerate(specs):
            b = np.asarray(spec.boresight)
            ell = np.cross([0, 0, 1.0], b) if abs(b[2]) < 0.5 else np.array([0, 1.0, 0])
            ell /= np.linalg.norm(ell)
            w = np.cross(b, ell)
            uu, vv = np.meshgrid(g * math.tan(spec.half_width), g * math.tan(spec.half_height))
            u = b + uu[..., None] * ell + vv[..., None] * w
            u = (u / np.linalg.norm(u, axis=-1, keepdims=True)).reshape(-1, 3) @ rot.T
            with np.errstate(divide="ignore"):
                t = np.concatenate(
                    [
                        np.where(u > 0, (np.array(tank.size) - p) / u, np.inf),
                        np.where(u < 0, -p / u, np.inf),
                    ],
                    axis=1,
                ).min(axis=1)
            brute[s] = t.min() if t.min() <= 5.0 else np.inf
        both = np.isfinite(brute)
        assert np.all(np.isfinite(ranges[both]))
        assert np.all(ranges[both] <= brute[both] + 1e-9)
        np.testing.assert_allclose(ranges[both], brute[both], rtol=2e-3)


# ---------------------------------------------------------------- hand-computed cases


def test_wall_straight_ahead_and_through_edge() -> None:
    radar = _radar(World(Tank()))
    s = radar.scan(0.0, np.array([17.0, 10.0, 10.0]), np.eye(3))
    assert s.ranges[0] == pytest.approx(3.0, abs=1e-9)
    # x = 20 wall seen by s2/s6 only through their edge at ±30°: 3 / cos(30°).
    assert s.ranges[1] == pytest.approx(3.0 / math.cos(math.radians(30)), abs=1e-9)
    assert s.ranges[5] == pytest.approx(3.0 / math.cos(math.radians(30)), abs=1e-9)
    assert np.isinf(s.ranges[2:5]).all()
    # y = 0 wall, 2 m to the right, seen by s1 only through its -30° edge: 2 / sin(30°) = 4.
    s = radar.scan(0.0, np.array([10.0, 2.0, 10.0]), np.eye(3))
    assert s.ranges[0] == pytest.approx(4.0, abs=1e-9)
    np.testing.assert_allclose(s.ranges[4:6], 2.0, atol=1e-9)  # s5, s6 contain -90°


def test_sector_azimuth_convention_counter_clockwise() -> None:
    radar = _radar(World(Tank()))
    # Wall y = 20 three metres to the left: s2 (30..90°) and s3 (90..150°) both see it at 3.
    s = radar.scan(0.0, np.array([10.0, 17.0, 10.0]), np.eye(3))
    np.testing.assert_allclose(s.ranges[1:3], 3.0, atol=1e-9)
    assert np.isinf(s.ranges[[0, 3, 4, 5]]).all()
    # Yaw by 90°: now the forward sector looks at it.
    s = radar.scan(0.0, np.array([10.0, 17.0, 10.0]), rotation_zxy(np.array([0, 0, np.pi / 2])))
    assert s.ranges[0] == pytest.approx(3.0, abs=1e-9)


def test_cylinder_ahead_and_through_edge() -> None:
    w = World(Tank(), (Cylinder((5.0, 2.0), 1.0, (0.0, 20.0)),))
    s = _radar(w).scan(0.0, np.array([2.0, 2.0, 10.0]), np.eye(3))
    assert s.ranges[0] == pytest.approx(2.0, abs=1e-9)
    # Centre at 45°, 3 m, r = 1: seen by s1 only through its +30° edge.
    w = World(Tank(), (Cylinder((2.0 + 3 / math.sqrt(2), 2.0 + 3 / math.sqrt(2)), 1.0),))
    s = _radar(w).scan(0.0, np.array([2.0, 2.0, 10.0]), np.eye(3))
    d15 = 3.0 * math.sin(math.radians(15))
    expected = 3.0 * math.cos(math.radians(15)) - math.sqrt(1.0 - d15**2)
    assert s.ranges[0] == pytest.approx(expected, abs=1e-7)
    assert s.ranges[1] == pytest.approx(2.0, abs=1e-7)


def test_thin_wire_is_seen_at_true_range() -> None:
    pos = np.array([5.0, 10.0, 10.0])
    wire = Segment((9.0, 0.0, 10.3), (9.0, 20.0, 10.3), 0.005)
    s = _radar(World(Tank(), (wire,))).scan(0.0, pos, np.eye(3))
    assert s.ranges[0] == pytest.approx(math.hypot(4.0, 0.3) - 0.005, abs=1e-6)
    # Crossing only the corner region of s2 (between 30° and 60°) at 4 m ahead.
    # It enters s2 only through its +30° edge plane; the tube surface point nearest the apex
    # in that plane: min over the tube's cross-section angle of |(x / cos30°, z)|.
    alpha = np.linspace(0.0, 2.0 * np.pi, 200001)
    x, z = 4.0 - 0.005 * np.cos(alpha), 0.3 - 0.005 * np.sin(alpha)
    expected = np.min(np.hypot(x / math.cos(math.radians(30)), z))
    assert s.ranges[1] == pytest.approx(expected, abs=1e-6)
    # Vertical wire 4 m ahead, 0.5 m left: nearest point horizontal.
    vwire = Segment((9.0, 10.5, 0.0), (9.0, 10.5, 20.0), 0.005)
    s = _radar(World(Tank(), (vwire,))).scan(0.0, pos, rotation_zxy(np.array([0.2, -0.1, 0.0])))
    assert s.ranges[0] == pytest.approx(math.hypot(4.0, 0.5) - 0.005, abs=1e-6)
    # Above the vertical FOV (20° > 15°): not seen by the ring.
    high = Segment(
        (9.0, 0.0, 10.0 + 4 * math.tan(math.radians(20))),
        (9.0, 20.0, 10.0 + 4 * math.tan(math.radians(20))),
        0.005,
    )
    s = _radar(World(Tank(), (high,)), up_down=False).scan(0.0, pos, np.eye(3))
    assert np.isinf(s.ranges[[0, 1, 5]]).all()


def test_box_corner_on_the_sector_boundary() -> None:
    w = World(Tank(), (Box((7.0, 7.0, 9.0), (9.0, 9.0, 11.0)),))
    s = _radar(w).scan(0.0, np.array([5.0, 5.0, 10.0]), np.eye(3))
    # Nearest point: the vertical edge at (7, 7, 10), azimuth 45°, inside s2.
    assert s.ranges[1] == pytest.approx(2.0 * math.sqrt(2.0), abs=1e-9)
    # s1 (to +30°) sees the face y = 7 only through its edge: 2 / sin 30° = 4.
    assert s.ranges[0] == pytest.approx(4.0, abs=1e-9)


def test_box_above_the_beam_pokes_into_it() -> None:
    # Nearest point (7, 5, 11) is 26.6° up, outside s1's ±15°; the box's bottom face still
    # enters the pyramid, first at elevation exactly 15°: range 1 / sin 15°.
    w = World(Tank(), (Box((7.0, 4.0, 11.0), (9.0, 6.0, 13.0)),))
    s = _radar(w, up_down=False).scan(0.0, np.array([5.0, 5.0, 10.0]), np.eye(3))
    assert s.ranges[0] == pytest.approx(1.0 / math.sin(math.radians(15)), abs=1e-9)


def test_floor_and_roof_through_up_down() -> None:
    radar = _radar(World(Tank()))
    s = radar.scan(0.0, np.array([10.0, 10.0, 3.0]), np.eye(3))
    assert s.ranges[7] == pytest.approx(3.0, abs=1e-9)
    assert np.isinf(s.ranges[6])
    s = radar.scan(0.0, np.array([10.0, 10.0, 17.0]), np.eye(3))
    assert s.ranges[6] == pytest.approx(3.0, abs=1e-9) and np.isinf(s.ranges[7])
    # Rolled 0.8 rad: the most vertical direction in the down pyramid is 0.8 - 30° off.
    s = radar.scan(0.0, np.array([10.0, 10.0, 3.0]), rotation_zxy(np.array([0.8, 0.0, 0.0])))
    assert s.ranges[7] == pytest.approx(3.0 / math.cos(0.8 - math.radians(30)), abs=1e-9)


def test_nothing_in_range_is_inf() -> None:
    for mode in ("range", "targets"):
        s = _radar(World(Tank()), mode=mode).scan(1.0, np.array([10.0, 10.0, 10.0]), np.eye(3))
        assert np.isinf(s.ranges).all() and not s.detected.any()
    s = _radar(World(Tank()), mode="targets").scan(1.0, np.array([10.0, 10.0, 10.0]), np.eye(3))
    assert all(t.shape == (0, 4) for t in s.targets)


# ---------------------------------------------------------------- output levels


def _scene() -> World:
    return World(Tank(), (Cylinder((5.0, 3.5), 0.5), Box((0.0, 0.0, 0.0), (20.0, 1.0, 20.0))))


def test_output_levels() -> None:
    pos = np.array([2.0, 2.5, 10.0])
    rng_scan = _radar(_scene(), mode="range").scan(0.5, pos, np.eye(3))
    b = _radar(_scene(), mode="boolean").scan(0.5, pos, np.eye(3))
    tg = _radar(_scene(), mode="targets", max_targets=2).scan(0.5, pos, np.eye(3))
    assert np.isnan(b.ranges).all() and b.targets == ()
    np.testing.assert_array_equal(b.detected, np.isfinite(rng_scan.ranges))
    np.testing.assert_array_equal(tg.ranges, rng_scan.ranges)
    assert b.mode == "boolean" and tg.n == 8 and np.all(tg.stamps == 0.5) and tg.healthy.all()
    assert len(tg.targets) == 8
    for i, t in enumerate(tg.targets):
        assert t.shape[1] == 4 and len(t) <= 2
        if len(t):
            assert t[0, 0] == pytest.approx(rng_scan.ranges[i])
            assert np.all(np.diff(t[:, 0]) >= 0)
            np.testing.assert_allclose(np.linalg.norm(t[:, 1:], axis=1), 1.0)
            # range × direction lands on an obstacle surface.
            q = pos + (t[:, :1] * t[:, 1:]) @ np.eye(3).T
            assert np.abs(_scene().distance(q)).max() < 1e-9
    # s1 sees the box (y = 1, 1.5 m to the right, through its edge) and the cylinder.
    assert len(tg.targets[0]) == 2


# ---------------------------------------------------------------- faults


def _many(radar: RadarArray, pos: np.ndarray, n: int, rot: np.ndarray | None = None) -> list:
    rot = np.eye(3) if rot is None else rot
    return [radar.scan(0.05 * k, pos, rot) for k in range(n)]


def test_gaussian_noise_std_and_seed() -> None:
    pos = np.array([17.0, 10.0, 10.0])  # x = 20 wall at 3 m in s1
    radar = _radar(World(Tank()), faults=RadarFaults(noise_std=0.05, seed=7))
    r = np.array([s.ranges[0] for s in _many(radar, pos, 2000)])
    assert np.std(r) == pytest.approx(0.05, rel=0.1)
    assert np.mean(r) == pytest.approx(3.0, abs=0.005)
    again = _radar(World(Tank()), faults=RadarFaults(noise_std=0.05, seed=7))
    np.testing.assert_array_equal(r[:50], [s.ranges[0] for s in _many(again, pos, 50)])
    other = _radar(World(Tank()), faults=RadarFaults(noise_std=0.05, seed=8))
    assert not np.array_equal(r[:50], [s.ranges[0] for s in _many(other, pos, 50)])
    radar.reset()
    np.testing.assert_array_equal(r[:50], [s.ranges[0] for s in _many(radar, pos, 50)])


def test_missed_detections_rate() -> None:
    pos = np.array([17.0, 10.0, 10.0])
    radar = _radar(World(Tank()), faults=RadarFaults(p_miss=0.3, seed=1))
    det = np.array([s.detected[0] for s in _many(radar, pos, 2000)])
    assert 1.0 - det.mean() == pytest.approx(0.3, abs=0.035)


def test_false_returns_rate_and_range() -> None:
    pos = np.array([10.0, 10.0, 10.0])  # nothing within 5 m
    radar = _radar(World(Tank()), mode="targets", faults=RadarFaults(p_false=0.2, seed=2))
    scans = _many(radar, pos, 1000)
    det = np.array([s.detected for s in scans])
    assert det.mean() == pytest.approx(0.2, abs=0.03)
    r = np.concatenate([s.ranges[s.detected] for s in scans])
    assert np.all((r > 0.0) & (r <= 5.0))
    # Spurious targets point inside their sensor's pyramid.
    cones = build_pyramids(radar.sensors)
    for s in scans[:200]:
        for i, t in enumerate(s.targets):
            if len(t):
                assert np.all(t[:, 1:] @ cones.normals[i].T <= 1e-9)


def test_outliers_jump_by_magnitude() -> None:
    pos = np.array([17.0, 10.0, 10.0])
    radar = _radar(World(Tank()), faults=RadarFaults(p_outlier=0.1, outlier_magnitude=1.5, seed=3))
    r = np.array([s.ranges[0] for s in _many(radar, pos, 2000)])
    jumped = np.abs(r - 3.0) > 1e-9
    assert jumped.mean() == pytest.approx(0.1, abs=0.02)
    np.testing.assert_allclose(np.abs(r[jumped] - 3.0), 1.5, atol=1e-9)


def test_angle_noise_in_targets() -> None:
    pos = np.array([17.0, 10.0, 10.0])
    radar = _radar(World(Tank()), mode="targets", faults=RadarFaults(angle_std=0.02, seed=4))
    ang = []
    for s in _many(radar, pos, 1500):
        u = s.targets[0][0, 1:]
        ang.append(math.acos(min(1.0, u[0])))  # true direction is +x
    # Two tangent axes of std σ: RMS angle = σ√2.
    assert math.sqrt(np.mean(np.square(ang))) == pytest.approx(0.02 * math.sqrt(2), rel=0.1)


def test_dead_sector() -> None:
    pos = np.array([17.0, 10.0, 10.0])
    radar = _radar(World(Tank()), mode="targets", faults=RadarFaults(dead=(0,)))
    s = radar.scan(0.0, pos, np.eye(3))
    assert not s.healthy[0] and s.healthy[1:].all()
    assert not s.detected[0] and np.isnan(s.ranges[0]) and s.targets[0].shape == (0, 4)
    assert s.ranges[1] == pytest.approx(3.0 / math.cos(math.radians(30)))


def test_stale_sector_freezes() -> None:
    radar = _radar(World(Tank()), faults=RadarFaults(stale=(0,), stale_after=1.0))
    seen = []
    for k in range(40):
        t = 0.05 * k
        pos = np.array([15.0 + 0.05 * k, 10.0, 10.0])  # approaching the x = 20 wall
        seen.append(radar.scan(t, pos, np.eye(3)))
    last_fresh = seen[19]  # t = 0.95
    for s in seen[20:]:
        assert s.stamps[0] == pytest.approx(0.95)
        assert s.ranges[0] == last_fresh.ranges[0]
        assert s.ages()[0] == pytest.approx(s.t - 0.95)
        assert s.stamps[1] == s.t  # others stay fresh
    assert seen[-1].ranges[1] < last_fresh.ranges[1]


# ---------------------------------------------------------------- time to collision


def test_time_to_collision_vectorised() -> None:
    tc = time_to_collision(
        np.array([2.0, 2.0, np.inf, np.nan, 3.0, 0.0]), np.array([-1.0, 1.0, -1.0, -1.0, 0.0, -2.0])
    )
    np.testing.assert_array_equal(tc, [2.0, np.inf, np.inf, np.inf, np.inf, 0.0])
    with pytest.raises(InputError):
        time_to_collision(np.ones(3), np.ones(2))


def test_ttc_estimator_approaching_wall() -> None:
    radar = _radar(World(Tank()), up_down=False)
    est = TTCEstimator()
    speed = 1.2
    for k in range(10):
        t = 0.05 * k
        s = radar.scan(t, np.array([16.0 + speed * t, 10.0, 10.0]), np.eye(3))
        tc = est.update(s)
    assert tc[0] == pytest.approx(s.ranges[0] / speed, rel=1e-6)
    assert est.range_rate[0] == pytest.approx(-speed, rel=1e-6)
    assert np.isinf(tc[2:5]).all()  # nothing seen behind


# ---------------------------------------------------------------- configuration


@pytest.mark.parametrize(
    "make",
    [
        lambda: RadarConfig(mode="lidar"),
        lambda: RadarConfig(n_sectors=2),
        lambda: RadarConfig(half_height=2.0),
        lambda: RadarConfig(max_range=0.0),
        lambda: RadarConfig(max_targets=0),
        lambda: RadarConfig(up_down="yes"),
        lambda: RadarFaults(p_miss=1.5),
        lambda: RadarFaults(noise_std=-0.1),
        lambda: RadarFaults(dead=(-1,)),
        lambda: RadarArray(RadarConfig(), RadarFaults(dead=(6,)), World()),
        lambda: RadarArray(RadarConfig(), None, World()),
    ],
)
def test_bad_config(make) -> None:
    with pytest.raises(ConfigError):
        make()


def test_bad_scan_input() -> None:
    radar = _radar(World())
    with pytest.raises(InputError):
        radar.scan(0.0, np.zeros(2), np.eye(3))
    with pytest.raises(InputError):
        radar.scan(0.0, np.zeros(3), np.eye(2))
    with pytest.raises(InputError):
        radar.scan(float("nan"), np.zeros(3), np.eye(3))


def test_sensor_specs_layout() -> None:
    specs = sensor_specs(RadarConfig(up_down=True))
    assert [s.name for s in specs] == ["s1", "s2", "s3", "s4", "s5", "s6", "up", "down"]
    np.testing.assert_allclose(specs[1].boresight, [0.5, math.sqrt(3) / 2, 0.0], atol=1e-12)
    assert specs[0].half_width == pytest.approx(math.radians(30))
    assert specs[0].half_height == pytest.approx(math.radians(15))
    np.testing.assert_allclose(specs[7].boresight, [0, 0, -1])
    assert len(sensor_specs(RadarConfig())) == 6


# ---------------------------------------------------------------- fast paths stay exact


def _random_scene(rng: np.random.Generator) -> World:
    obs: list = []
    for _ in range(int(rng.integers(2, 7))):
        kind = int(rng.integers(3))
        if kind == 0:
            z = tuple(np.sort(rng.uniform(0.0, 12.0, 2)))
            obs.append(Cylinder(tuple(rng.uniform(0.0, 12.0, 2)), rng.uniform(0.05, 1.5), z))
        elif kind == 1:
            r = float(rng.choice([0.005, 0.05, 0.3, 1.0]))
            obs.append(Segment(tuple(rng.uniform(0, 12, 3)), tuple(rng.uniform(0, 12, 3)), r))
        else:
            lo = rng.uniform(0.0, 10.0, 3)
            obs.append(Box(tuple(lo), tuple(lo + rng.uniform(0.1, 3.0, 3))))
    return World(Tank((12.0, 12.0, 12.0)), tuple(obs))


def _poses(rng: np.random.Generator, world: World, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    while len(out) < n:
        p = rng.uniform(0.2, 11.8, 3)
        if world.distance(p[None])[0] > 0.05:
            rot = (
                _random_rotation(rng) if rng.random() < 0.5 else rotation_zxy(rng.normal(0, 0.2, 3))
            )
            out.append((p, rot))
    return out


def test_scan_ranges_equal_per_primitive_minimum() -> None:
    """Range scans prune primitives that cannot beat the sensor's best: still the exact min."""
    rng = np.random.default_rng(21)
    seen = 0
    for _ in range(8):
        world = _random_scene(rng)
        radar = _radar(world)
        targets = _radar(world, mode="targets", max_targets=12)
        for p, rot in _poses(rng, world, 10):
            dist, pts = radar.true_hits(p, rot)
            expected = dist.min(axis=0)
            got = radar.scan(0.0, p, rot).ranges
            np.testing.assert_array_equal(np.isfinite(got), np.isfinite(expected))
            fin = np.isfinite(expected)
            np.testing.assert_allclose(got[fin], expected[fin], atol=1e-12)
            np.testing.assert_allclose(targets.scan(0.0, p, rot).ranges[fin], expected[fin])
            # Every finite per-primitive range is realised by its point.
            ok = np.isfinite(dist)
            np.testing.assert_allclose(np.linalg.norm(pts[ok], axis=1), dist[ok], atol=1e-9)
            seen += int(fin.sum())
    assert seen > 150


def test_support_culling_behind_and_just_inside() -> None:
    """An obstacle behind a sector is culled (inf); one poking 1 cm past the edge is found."""
    pos = np.array([10.0, 10.0, 10.0])
    behind = Cylinder((7.0, 10.0), 0.5, (0.0, 20.0))  # 2.5 m behind: only s4 sees it
    s = _radar(World(Tank(), (behind,)), up_down=False).scan(0.0, pos, np.eye(3))
    assert s.ranges[3] == pytest.approx(2.5, abs=1e-9)
    assert np.isinf(s.ranges[[0, 1, 5]]).all()
    # Box whose corner crosses the s1/s2 boundary plane (azimuth 30°) by 1 cm at x = 3.
    t30 = math.tan(math.radians(30))
    box = Box((13.0, 10.0 + 3.0 * t30 - 0.01, 9.0), (14.0, 15.0, 11.0))
    s = _radar(World(Tank(), (box,)), up_down=False).scan(0.0, pos, np.eye(3))
    # Its nearest edge (x = 13, y = 10 + 3 tan30° - 1 cm) is just inside s1 ...
    assert s.ranges[0] == pytest.approx(math.hypot(3.0, 3.0 * t30 - 0.01), abs=1e-9)
    # ... and s2 sees the face x = 13 only through its 30° boundary plane.
    assert s.ranges[1] == pytest.approx(3.0 / math.cos(math.radians(30)), abs=1e-9)
    assert np.isinf(s.ranges[2:]).all()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 6), up_down=st.booleans())
def test_pruned_targets_equal_straightforward(seed: int, k: int, up_down: bool) -> None:
    """Targets with the k-nearest bound equal the full per-pair computation (same order)."""
    rng = np.random.default_rng(seed)
    world = _random_scene(rng)
    radar = _radar(world, mode="targets", max_targets=k, up_down=up_down)
    for p, rot in _poses(rng, world, 4):
        ranges, fast = radar.true_targets(p, rot)
        ref_ranges, ref = radar.true_targets(p, rot, prune=False)
        dist, _ = radar.true_hits(p, rot)
        np.testing.assert_array_equal(ref_ranges, dist.min(axis=0))
        np.testing.assert_array_equal(ranges, ref_ranges)
        assert len(fast) == len(ref) == len(radar.sensors)
        for a, b, col in zip(fast, ref, dist.T, strict=True):
            assert a.shape == b.shape == (min(k, int(np.isfinite(col).sum())), 4)
            np.testing.assert_array_equal(a, b)
            # The straightforward targets are the k smallest per-primitive ranges.
            np.testing.assert_array_equal(b[:, 0], np.sort(col)[: len(b)])
        scan = radar.scan(0.0, p, rot)
        for a, b in zip(scan.targets, fast, strict=True):
            np.testing.assert_array_equal(a, b)
