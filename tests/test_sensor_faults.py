"""Closed-loop flights with real sensor faults (``docs/safety.md``).

Every flight is the real loop (casadi quadrotor, control stack, exact radar geometry with
the radar's own seeded fault models, :class:`~safefly.filter.controller.SafetyController`)
and every distance is the world's, not the filter's. Asserted for each fault class of the
fault model, at the rate it names, with full stick (3 m/s) at a wall, a 0.8 m valve and a
5 mm wire 7 m ahead (4.5 m for the miss bursts: a burst before the first sighting must
leave the drone room to stop), in ``range`` and ``targets`` mode: no collision, clearance
never below ``d_safe − 0.05 m``, and the drone gets within ``d_safe + 0.5 m`` plus its
noise margin (it stops at the obstacle, it does not refuse to fly).

The default run flies one case of each class; ``python -m pytest -m slow`` flies the
whole matrix (every class × obstacle × mode, every elevation with and without up/down).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from safefly.scenarios import simulate
from safefly.scenarios.faults import FAULT_CLASSES, PUSH_OBSTACLES, push_scenario
from safefly.scenarios.loader import parse_scenario
from safefly.sim.metrics import metrics

D_SAFE = 1.0
TOL = 0.05
"""Allowed dip below d_safe [m] (the suite's closed-loop tolerance; no extra for noise)."""

#: How close the drone must get [m]: d_safe + 0.5 m, plus the declared noise margin.
REACH = {"noise 0.1 m (declared)": D_SAFE + 0.5 + 0.3}
#: Outliers nearer than the truth hold the drone back (conservative, see docs/safety.md).
REACH_OUTLIERS = 3.0


#: The lag-compensated law of docs/filter.md ("Lag compensation").
LAG = {"t_delay": 0.5, "t_lag": 0.25}


def fly_push(fault: str, obstacle: str, mode: str, filter_keys: dict | None = None) -> None:
    sc = push_scenario(fault, obstacle, mode, filter_keys)
    log = simulate(sc)
    m = metrics(log, sc)
    assert not m["collided"]
    assert m["min_clearance"] >= D_SAFE - TOL, m["min_clearance"]
    reach = REACH_OUTLIERS if fault.startswith("outliers") else REACH.get(fault, D_SAFE + 0.5)
    assert log.clearance[-1] <= reach, log.clearance[-1]


#: One flight per fault class in the default run (obstacles and modes alternate).
SAMPLE = [
    (fault, sorted(PUSH_OBSTACLES)[i % 3], ("range", "targets")[i % 2])
    for i, fault in enumerate(sorted(FAULT_CLASSES))
]


@pytest.mark.parametrize(("fault", "obstacle", "mode"), SAMPLE)
def test_full_stick_with_each_fault_class_keeps_d_safe(fault, obstacle, mode) -> None:
    fly_push(fault, obstacle, mode)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["range", "targets"])
@pytest.mark.parametrize("obstacle", sorted(PUSH_OBSTACLES))
@pytest.mark.parametrize("fault", sorted(FAULT_CLASSES))
def test_full_stick_with_faults_keeps_d_safe(fault: str, obstacle: str, mode: str) -> None:
    fly_push(fault, obstacle, mode)


@pytest.mark.parametrize("obstacle", sorted(PUSH_OBSTACLES))
def test_the_lag_law_keeps_d_safe_with_misses(obstacle: str) -> None:
    # the tightest class with the lag law (docs/safety.md): 0.995-0.996 m in range mode
    fly_push("misses 60 %", obstacle, "range", LAG)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["range", "targets"])
@pytest.mark.parametrize("obstacle", sorted(PUSH_OBSTACLES))
@pytest.mark.parametrize("fault", sorted(FAULT_CLASSES))
def test_the_lag_law_keeps_d_safe_with_faults(fault: str, obstacle: str, mode: str) -> None:
    fly_push(fault, obstacle, mode, LAG)


def test_without_the_memory_misses_break_the_margin() -> None:
    """The same 60 % misses without the detection memory: the drone gets too close."""
    sc = push_scenario("misses 60 %", "valve", "range", {"persistence": False})
    assert metrics(simulate(sc), sc)["min_clearance"] < D_SAFE - 0.3


def diagonal(kind: str, elevation_deg: float, up_down: bool, distance: float = 4.0) -> Any:
    """Full stick straight at a horizontal wire or pipe ``elevation_deg`` above or below."""
    start = np.array([6.0, 10.0, 10.0])
    e = math.radians(elevation_deg)
    u = np.array([math.cos(e), 0.0, math.sin(e)])
    c = start + distance * u
    obstacle = {
        "type": "segment",
        "a": [c[0], 0.0, c[2]],
        "b": [c[0], 20.0, c[2]],
        "radius": 0.0025 if kind == "wire" else 0.25,
        "known": False,
    }
    data = {
        "name": f"diagonal-{kind}",
        "duration": 5.0,
        "algorithm": "safefly",
        "tank": {"size": [20.0, 20.0, 20.0]},
        "obstacles": [obstacle],
        "drone": {"start": start.tolist(), "yaw": 0.0},
        "radar": {"mode": "range", "up_down": up_down, "seed": 1},
        "filter": {"d_safe": D_SAFE},
        "pilot": {"commands": [{"t": 0.0, "v": (3.0 * u).tolist()}]},
    }
    return parse_scenario(data, "test_sensor_faults"), u


def fly_diagonal(kind: str, elevation: float, up_down: bool) -> None:
    sc, u = diagonal(kind, elevation, up_down)
    log = simulate(sc)
    m = metrics(log, sc)
    assert not m["collided"] and m["min_clearance"] >= D_SAFE - TOL
    moved = log.position - log.position[0]
    assert float((moved @ u).max()) <= 0.05  # never more than 5 cm towards the stick


@pytest.mark.parametrize(
    ("kind", "elevation", "up_down"),
    [("wire", 35.0, True), ("pipe", -20.0, False), ("wire", 55.0, False), ("pipe", -55.0, True)],
)
def test_diagonal_push_into_a_blind_zone_does_not_approach(kind, elevation, up_down) -> None:
    """A stick pointing between the sensors' views: the drone does not move towards it."""
    fly_diagonal(kind, elevation, up_down)


@pytest.mark.slow
@pytest.mark.parametrize("up_down", [True, False])
@pytest.mark.parametrize("elevation", [20.0, 35.0, 55.0, -20.0, -35.0, -55.0])
@pytest.mark.parametrize("kind", ["wire", "pipe"])
def test_diagonal_pushes_all(kind, elevation, up_down) -> None:
    fly_diagonal(kind, elevation, up_down)


@pytest.mark.parametrize(("mode", "height"), [("range", 0.6), ("targets", 1.0), ("range", -1.0)])
def test_wire_that_leaves_the_band_above_or_below_is_remembered(mode, height) -> None:
    """Full stick level under (or over) a wire: it is seen in the ±15° band from afar,
    leaves every sensor's view as the drone closes in, and the drone still keeps d_safe."""
    wire = {
        "type": "segment",
        "a": [12.0, 0.0, 10.0 + height],
        "b": [12.0, 20.0, 10.0 + height],
        "radius": 0.0025,
        "known": False,
    }
    data = {
        "name": "under-wire",
        "duration": 8.0,
        "algorithm": "safefly",
        "tank": {"size": [20.0, 20.0, 20.0]},
        "obstacles": [wire],
        "drone": {"start": [4.0, 10.0, 10.0], "yaw": 0.0},
        "radar": {"mode": mode, "up_down": False, "seed": 1},
        "filter": {"d_safe": D_SAFE},
        "pilot": {"commands": [{"t": 0.0, "v": [3.0, 0.0, 0.0]}]},
    }
    sc = parse_scenario(data, "test_sensor_faults")
    m = metrics(simulate(sc), sc)
    assert not m["collided"] and m["min_clearance"] >= D_SAFE - TOL, m["min_clearance"]


def test_without_the_memory_the_wire_above_is_flown_under() -> None:
    data = {
        "duration": 8.0,
        "obstacles": [
            {"type": "segment", "a": [12.0, 0.0, 11.0], "b": [12.0, 20.0, 11.0], "radius": 0.0025}
        ],
        "drone": {"start": [4.0, 10.0, 10.0], "yaw": 0.0},
        "radar": {"mode": "range", "up_down": False},
        "filter": {"d_safe": D_SAFE, "persistence": False},
        "pilot": {"commands": [{"t": 0.0, "v": [3.0, 0.0, 0.0]}]},
    }
    off = parse_scenario(data, "test_sensor_faults")
    assert metrics(simulate(off), off)["min_clearance"] < D_SAFE - 0.2  # 0.7 m under it


@pytest.mark.parametrize("fault", ["dead", "stale"])
def test_dead_or_stale_sensor_ahead_stops_the_push(fault: str) -> None:
    """The forward sector dead (or frozen from t = 0) while the pilot pushes at the valve:
    the drone treats it as blocked, so it does not fly forward (it may slide or back off).
    A frozen reading counts as stale after ``stale_timeout`` (0.25 s), so the drone moves
    what it flies in that time: with nothing in range the stick's 3 m/s passes and the
    reference accelerates at its 3 m/s² until the sensor counts as stale, then brakes
    (0.31 m measured)."""
    radar = {"dead": [0]} if fault == "dead" else {"stale": [0], "stale_after": 0.0}
    sc = push_scenario(None, "valve", "range", radar_keys=radar)
    log = simulate(sc)
    m = metrics(log, sc)
    assert not m["collided"] and m["min_clearance"] >= D_SAFE - TOL
    limit = 0.05 if fault == "dead" else 0.35
    assert float(log.position[:, 0].max() - log.position[0, 0]) <= limit


# ---------------------------------------------------------------- the memory itself
def _memory(skip_explained: bool = False) -> Any:
    from safefly.constraints.coverage import face_normals, sample_grid
    from safefly.radar import RadarConfig, sensor_specs
    from safefly.radar.persistence import PointMemory, PointMemoryConfig

    sensors = sensor_specs(RadarConfig())
    grids = [sample_grid(s) for s in sensors]
    mem = PointMemory(
        np.array([face_normals(s) for s in sensors]),
        np.array([g for g, _ in grids]),
        np.array([a for _, a in grids]),
        PointMemoryConfig(skip_explained=skip_explained),
    )
    return mem, np.array([s.max_range for s in sensors])


def _points(mem: Any) -> int:
    return len(mem)


def _add(mem: Any, q: np.ndarray, ang: np.ndarray, owner: np.ndarray, m: int, t: float) -> None:
    """Add points ``q`` to the memory, in groups of ``m`` with the radius ``ang`` and the
    owner of each group, as a scan's readings add theirs."""
    from safefly.radar.persistence import _add_points

    bufs = (mem._q, mem._owner, mem._clear, mem._t, mem._ang, mem._keys, mem._sorted)
    mem._n = _add_points(
        np.ascontiguousarray(q, dtype=float),
        np.asarray(ang, dtype=float),
        np.asarray(owner, dtype=np.int64),
        m,
        1.0 / mem.config.voxel,
        t,
        len(mem),
        *bufs,
    )


def _drop(mem: Any, keep: np.ndarray) -> None:
    """Keep only the memory's points ``keep`` (increasing indices), as the judge drops
    cleared or expired ones."""
    from safefly.radar.persistence import _compact

    n = len(mem)
    gone = np.ones(n, dtype=bool)
    gone[keep] = False
    bufs = (mem._q, mem._owner, mem._clear, mem._t, mem._ang, mem._keys, mem._sorted)
    mem._n = _compact(gone, *(b[:n] for b in bufs))


@pytest.mark.parametrize("skip_explained", [False, True])
def test_memory_adds_a_reading_once_and_holds_a_miss_at_it(skip_explained: bool) -> None:
    """A wall read at 3 m by the forward sector: one patch of samples (one per 0.5 m
    voxel). 0.1 m to the side the same reading puts three samples in new voxels, unless
    ``skip_explained`` (the remembered samples explain it: nothing added); a reading 0.5 m
    nearer adds a new patch; a miss is held at the nearest remembered sample."""
    mem, rmax = _memory(skip_explained)
    n = len(rmax)
    usable = np.ones(n, dtype=bool)
    p, R = np.array([10.0, 10.0, 10.0]), np.eye(3)
    r = np.full(n, np.inf)
    r[0] = 3.0
    mem.update(0.0, r, usable, rmax, p, R)
    first = _points(mem)
    assert 10 <= first <= 45
    mem.update(0.05, r, usable, rmax, p + np.array([0.0, 0.1, 0.0]), R)
    assert _points(mem) == first + (0 if skip_explained else 3)
    r[0] = 2.5
    mem.update(0.1, r, usable, rmax, p, R)
    assert _points(mem) > first
    r[0] = np.inf
    out, held = mem.update(0.15, r, usable, rmax, p, R)
    assert held[0] and not held[1:].any()
    assert 2.5 - 0.3 <= out[0] <= 2.5 + 0.3


def _voxel_keys(q: np.ndarray, voxel: float) -> np.ndarray:
    """Voxel indices ``floor(x / voxel)`` packed as digits of base 2²¹, shape (k,)."""
    ijk = np.floor(q / voxel).astype(np.int64)
    return ijk[:, 0] * (1 << 42) + ijk[:, 1] * (1 << 21) + ijk[:, 2]


def test_memory_points_take_their_groups_radius_and_owner() -> None:
    """A range reading's samples come in groups (one per sensor): each new point gets its
    group's radius and owner and the key of its voxel, also at negative coordinates."""
    mem, _ = _memory()
    q = np.array([[-0.2, 0.1, 3.0], [1.2, -3.7, 0.0], [2.6, 2.6, 2.6]])
    q = np.concatenate([q, q + 10.0])  # two groups of three, six voxels
    _add(mem, q, np.array([0.1, 0.4]), np.array([3, -1]), 3, 0.5)
    assert mem.keys.tolist() == _voxel_keys(q, mem.config.voxel).tolist()
    assert mem._owner[:6].tolist() == [3, 3, 3, -1, -1, -1]
    assert mem._ang[:6].tolist() == [0.1, 0.1, 0.1, 0.4, 0.4, 0.4]
    assert mem._t[:6].tolist() == [0.5] * 6


def test_memory_enclosing_cones_hold_their_pyramids() -> None:
    """The cone that spares a point the face tests of a pyramid it is not in holds every
    direction of that pyramid (corners and random directions inside, for the default
    arrays and random sensors), and is no wider than its widest corner."""
    from safefly.constraints.coverage import face_normals
    from safefly.radar import RadarConfig, sensor_specs
    from safefly.radar.persistence import _enclosing_cones
    from safefly.radar.scan import SensorSpec

    rng = np.random.default_rng(4)
    sensors = list(sensor_specs(RadarConfig(up_down=True)))
    sensors += [
        SensorSpec(f"r{k}", rng.normal(size=3), *rng.uniform(0.1, 1.5, 2), 5.0) for k in range(40)
    ]
    normals = np.array([face_normals(s) for s in sensors])
    cones = _enclosing_cones(normals)
    for nf, (ax, ay, az, cos) in zip(normals, cones, strict=True):
        x = rng.normal(size=(20000, 3))
        x = x[(x @ nf.T <= 0.0).all(axis=1)]  # inside the pyramid
        assert len(x) > 0
        np.testing.assert_allclose(np.linalg.norm([ax, ay, az]), 1.0, atol=1e-12)
        assert (x @ np.array([ax, ay, az]) >= cos * np.linalg.norm(x, axis=1)).all()
        widest = (x @ np.array([ax, ay, az]) / np.linalg.norm(x, axis=1)).min()
        assert cos <= widest and cos > widest - 0.2


def test_memory_voxel_lookup_matches_a_list_of_keys() -> None:
    """Batches of points (repeats within and across batches) with drops in between, a
    small ``max_points``: the memory keeps exactly the voxels a plain insertion-ordered
    list keeps (one point per voxel, the first sample of a voxel wins, oldest evicted)."""
    from safefly.radar.persistence import PointMemoryConfig

    mem, _ = _memory()
    mem.config = PointMemoryConfig(max_points=200)
    mem.reset()
    rng = np.random.default_rng(3)
    ref: list[int] = []
    for k in range(80):
        q = rng.uniform(0.0, 6.0, (60, 3))
        q[30:] = q[:30] + rng.uniform(-0.2, 0.2, (30, 3))  # near repeats
        keys = _voxel_keys(q, mem.config.voxel).tolist()
        _add(mem, q, np.full(60, 0.1), np.zeros(60, dtype=np.int64), 1, 0.1 * k)
        for key in keys:
            if key not in ref:
                ref.append(key)
        ref = ref[-200:]
        assert mem.keys.tolist() == ref
        if k % 3 == 2:  # drop some points, as cleared or expired ones are
            keep = np.flatnonzero(rng.random(len(ref)) < 0.8)
            _drop(mem, keep)
            ref = [ref[i] for i in keep]
        assert np.array_equal(mem._sorted[: len(mem)], np.sort(mem.keys))


def test_memory_judges_every_point_as_a_direct_reading_of_the_rules_does() -> None:
    """Random points around a tilted drone, random readings (misses, matches, beyond,
    unusable sensors, target points and other sensors' samples): the compiled pass gives
    each sensor's nearest own point in view, the blind points, the contradiction counts
    and the seen stamps that the rules of the module doc give point by point."""
    from safefly.radar.persistence import PointMemoryConfig
    from safefly.state import rotation_zxy

    mem, rmax = _memory()
    n = len(rmax)
    rng = np.random.default_rng(11)
    normals = mem._normals
    for trial in range(40):
        mem.config = PointMemoryConfig(clear_scans=2 if trial % 4 == 1 else 20)
        mem.reset()
        p = rng.uniform(3.0, 17.0, 3)
        R = rotation_zxy(rng.uniform(-0.4, 0.4, 3) * [1, 1, 8])
        m = 300
        q = p + rng.normal(size=(m, 3)) * rng.uniform(0.5, 4.0, (m, 1))
        _add(mem, q, np.full(m, 0.1), rng.integers(-1, n, m), 1, 0.0)
        m = len(mem)
        mem._clear[:m] = rng.integers(0, 3, m) * (trial % 2)
        owner, clear0 = mem._owner[:m].copy(), mem._clear[:m].copy()
        body = (mem.points - p) @ R  # (m, 3) body frame
        dist = np.linalg.norm(body, axis=1)
        inside = (np.einsum("sfc,jc->jsf", normals, body) <= 0.0).all(axis=2)  # (m, n)
        # readings near some points in view, so that matches happen
        r = rng.uniform(0.5, 6.0, n)
        for s in range(n):
            j = np.flatnonzero(inside[:, s])
            if len(j) and rng.random() < 0.6:
                r[s] = dist[rng.choice(j)] + rng.uniform(-0.2, 0.2)
        r[rng.random(n) < 0.2] = np.inf
        usable = rng.random(n) < 0.85
        out, held = mem.update(1.0, r, usable, rmax, p, R)
        nearest = np.full(n, np.inf)
        beyond, seen = np.zeros(m, bool), np.zeros(m, bool)
        reach = rmax.max() + mem.config.reach_margin
        for j in range(m):
            if dist[j] > reach:
                continue
            for s in np.flatnonzero(inside[j] & usable & (dist[j] <= rmax)):
                if owner[j] < 0 or owner[j] == s:
                    nearest[s] = min(nearest[s], dist[j])
                beyond[j] |= r[s] - dist[j] > 0.3
                seen[j] |= abs(r[s] - dist[j]) <= 0.3
        expect_held = usable & ~(r <= nearest + 0.3)
        np.testing.assert_array_equal(held, expect_held)
        np.testing.assert_allclose(out[held], nearest[held], rtol=0, atol=1e-12)
        clear = np.where(seen, 0, clear0 + beyond)
        keep = clear < mem.config.clear_scans
        kept = int(keep.sum())  # the kept points come first, the reading's new ones after
        np.testing.assert_array_equal(mem._clear[:kept], clear[keep])
        np.testing.assert_array_equal(mem._t[:kept][seen[keep]], 1.0)
        blind = (dist <= reach) & ~inside.any(axis=1) & keep
        d = mem._blind[0]
        np.testing.assert_allclose(np.sort(d), np.sort(dist[blind]), rtol=0, atol=1e-12)


def test_home_sensor_is_the_deepest_pyramid_over_the_remembered_attitudes() -> None:
    """The compiled home search against a direct numpy reading of the rule: depth of the
    command in pyramid s at attitude j is −max over faces of n·(R_jᵀ d); the deepest
    wins unless the previous home is within the hysteresis at its own best attitude."""
    from safefly.constraints.coverage import HOME_HYSTERESIS, Coverage
    from safefly.radar.scan import default_sensors
    from safefly.state import rotation_zxy

    cov = Coverage(default_sensors(up_down=True))
    rng = np.random.default_rng(7)
    flips = 0
    for _ in range(400):
        Rs = np.array([rotation_zxy(rng.uniform(-0.4, 0.4, 3) * [1, 1, 8]) for _ in range(5)])
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        previous = int(rng.integers(len(cov.normals)))
        depth = -np.einsum("sfc,jc->jsf", cov.normals, d @ Rs).max(axis=2)  # (j, s)
        j, k = np.unravel_index(int(np.argmax(depth)), depth.shape)
        jp = int(np.argmax(depth[:, previous]))
        keep = depth[jp, previous] >= depth[j, k] - HOME_HYSTERESIS
        want = (jp, previous) if keep else (int(j), int(k))
        got = cov.home(d, Rs, previous)
        assert got[:2] == want
        assert got[2] == pytest.approx(depth.max(), abs=1e-12)
        flips += not keep
    assert 50 < flips < 350  # both branches of the hysteresis are exercised


@pytest.mark.parametrize(
    ("config", "blind"),
    [
        ({}, 0.75),  # six ±15° sectors
        ({"up_down": True}, 0.59),  # with the ±30° up/down pyramids
        # examples/campaign_wide_fov.toml's array: ±45° sectors, ±60° up/down
        (
            {
                "up_down": True,
                "half_height": math.radians(45),
                "up_down_half_angle": math.radians(60),
            },
            0.0,
        ),
    ],
)
def test_blind_share_of_the_arrays_the_docs_name(config: dict, blind: float) -> None:
    """docs/safety.md: the share of all directions no sensor of the array sees."""
    from safefly.constraints.coverage import Coverage
    from safefly.radar import RadarConfig, sensor_specs

    share = 1.0 - float(Coverage(sensor_specs(RadarConfig(**config))).covered.mean())
    assert share == pytest.approx(blind, abs=0.005)
