"""Metrics and FlightLog on hand-made logs."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pytest

from safefly.errors import InputError
from safefly.scenarios import Scenario
from safefly.sim.log import FlightLog
from safefly.sim.metrics import metrics, path_length, time_to_goal
from safefly.sim.pilots import StickSpec, WallFollowSpec, WaypointSpec
from safefly.world import Cylinder, Tank, World


def make_log(position: np.ndarray, dt: float = 0.01, **over: object) -> FlightLog:
    p = np.asarray(position, dtype=float)
    n = p.shape[0]
    z3 = np.zeros((n, 3))
    kw: dict[str, object] = dict(
        t=np.arange(n) * dt,
        tick=np.arange(n) // 5,
        position=p,
        velocity=z3,
        euler=z3,
        omega=z3,
        ref_position=p,
        ref_velocity=z3,
        pilot_velocity=np.full((n, 3), np.nan),
        pilot_goal=np.full((n, 3), np.nan),
        target=p,
        target_is_velocity=np.zeros(n, dtype=bool),
        status=np.array(["pass"] * n),
        intervention=np.full(n, np.nan),
        solve_us=np.full(n, np.nan),
        override=np.zeros(n, dtype=bool),
        clearance=np.full(n, 3.0),
        forces=np.ones((n, 4)),
        scenario="hand",
        algorithm="none",
        dt_tick=5 * dt,
        dt_att=dt,
        sim_wall_s=0.5,
        radius=0.3,
    )
    kw.update(over)
    return FlightLog(**kw)  # type: ignore[arg-type]


def make_scenario(
    pilot: object, world: World | None = None, d_safe: float | None = None
) -> Scenario:
    return Scenario(
        name="hand",
        description="",
        duration=1.0,
        algorithm="pid",
        world=world or World(Tank((20.0, 20.0, 20.0)), ()),
        start=np.array([2.0, 2.0, 18.0]),
        start_yaw=math.pi / 2,
        radar=None,
        radar_faults=None,
        filter=MappingProxyType({} if d_safe is None else {"d_safe": d_safe}),
        pilot=pilot,  # type: ignore[arg-type]
        quad="meam620",
        source="hand",
    )


def test_path_length_of_known_polyline() -> None:
    p = np.array([[0, 0, 0], [3, 4, 0], [3, 4, 12], [3, 4, 12]], dtype=float)
    assert path_length(p) == pytest.approx(5.0 + 12.0)
    assert path_length(p[:1]) == 0.0


def test_time_to_goal_first_entry_within_tolerance() -> None:
    y = np.linspace(0.0, 10.0, 101)  # 0.1 m per sample
    p = np.column_stack([np.zeros_like(y), y, np.zeros_like(y)])
    log = make_log(p)
    # within 0.1 m of y = 5.0 first at y = 4.9 (sample 49), up to float rounding
    t = time_to_goal(log, np.array([0.0, 5.0, 0.0]))
    assert t == pytest.approx(0.49, abs=0.011)
    assert time_to_goal(log, np.array([0.0, 20.0, 0.0])) is None
    assert time_to_goal(log, None) is None
    sc = make_scenario(WaypointSpec(np.array([[0.0, 1.0, 0.0], [0.0, 10.0, 0.0]])))
    m = metrics(log, sc)
    assert m["time_to_goal"] == pytest.approx(0.99, abs=0.011)
    assert m["path_length"] == pytest.approx(10.0)


def test_d_safe_violation_and_collision() -> None:
    p = np.zeros((10, 3))
    clearance = np.linspace(2.5, 0.4, 10)
    log = make_log(p, clearance=clearance)
    m = metrics(log, make_scenario(StickSpec(np.array([0.0]), np.zeros((1, 3))), d_safe=2.0))
    assert m["min_clearance"] == pytest.approx(0.4)
    assert m["d_safe_violation"] == pytest.approx(1.6)
    assert m["collided"] is False
    log2 = make_log(p, clearance=clearance - 1.0)
    m2 = metrics(log2, make_scenario(StickSpec(np.array([0.0]), np.zeros((1, 3)))))
    assert m2["collided"] is True
    assert m2["d_safe_violation"] == pytest.approx(1.0 + 0.6)  # default d_safe 1.0
    json.dumps(m2)  # JSON-serialisable


def test_intervention_filter_us_and_realtime() -> None:
    n = 20
    p = np.zeros((n, 3))
    inter = np.repeat([0.0, 1.0, 2.0, 3.0], 5)  # one value per tick of 5 rows
    solve = np.repeat([10.0, 20.0, 30.0, 1000.0], 5)
    log = make_log(p, intervention=inter, solve_us=solve, sim_wall_s=0.019)  # 0.19 s simulated
    m = metrics(log, make_scenario(StickSpec(np.array([0.0]), np.zeros((1, 3)))))
    assert m["mean_intervention"] == pytest.approx(1.5)  # per tick, not per row
    assert m["filter_us"]["p50"] == pytest.approx(25.0)
    assert m["filter_us"]["p99"] == pytest.approx(30.0 + 0.97 * 970.0)
    assert m["realtime_factor"] == pytest.approx(10.0)
    none = metrics(make_log(p), make_scenario(StickSpec(np.array([0.0]), np.zeros((1, 3)))))
    assert none["filter_us"] is None and none["mean_intervention"] is None
    assert none["wall_distance_rms"] is None


def test_wall_distance_rms_uses_geometry_and_skips_obstacles() -> None:
    # heading +y (yaw 90 deg): the right-hand wall is x = 20
    spec = WallFollowSpec("right", 2.0, 1.0)
    y = np.linspace(2.0, 18.0, 161)
    x = 20.0 - 0.3 - 2.0 + 0.1 * np.sin(y)  # clearance 2 - 0.1 sin(y)
    p = np.column_stack([x, y, np.full_like(y, 10.0)])
    log = make_log(p)
    sc = make_scenario(spec)
    err = -0.1 * np.sin(y)
    # exclude samples within 5 m of the y = 0 and y = 20 walls
    keep = (y - 0.3 > 5.0) & (20.0 - y - 0.3 > 5.0)
    m = metrics(log, sc)
    assert m["wall_distance_rms"] == pytest.approx(float(np.sqrt(np.mean(err[keep] ** 2))))
    # a cylinder near the middle removes more samples
    world = World(Tank((20.0, 20.0, 20.0)), (Cylinder((14.0, 10.0), 0.5, (0.0, 20.0)),))
    m2 = metrics(log, make_scenario(spec, world))
    d_cyl = np.hypot(x - 14.0, y - 10.0) - 0.5 - 0.3
    keep2 = keep & (d_cyl > 5.0)
    assert m2["wall_distance_rms"] == pytest.approx(float(np.sqrt(np.mean(err[keep2] ** 2))))
    assert keep2.sum() < keep.sum()


def test_flightlog_validates_shapes() -> None:
    with pytest.raises(InputError, match="euler"):
        make_log(np.zeros((5, 3)), euler=np.zeros((5, 2)))
    with pytest.raises(InputError, match="clearance"):
        make_log(np.zeros((5, 3)), clearance=np.zeros(4))


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_flightlog_round_trip(tmp_path: Path, suffix: str) -> None:
    rng = np.random.default_rng(1)
    n = 15
    p = rng.normal(size=(n, 3))
    status = np.array(["pass", "", "override"] * 5)
    pv = rng.normal(size=(n, 3))
    pv[:3] = np.nan
    log = make_log(
        p,
        status=status,
        pilot_velocity=pv,
        intervention=rng.random(n),
        override=np.arange(n) % 2 == 0,
        stopped_early=True,
    )
    path = log.save(tmp_path / f"log{suffix}")
    back = FlightLog.load(path)
    for name in ("t", "position", "pilot_velocity", "intervention", "forces", "clearance"):
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name))
    np.testing.assert_array_equal(back.tick, log.tick)
    np.testing.assert_array_equal(back.status, log.status)
    np.testing.assert_array_equal(back.override, log.override)
    assert back.meta() == log.meta()
    df = log.to_pandas()
    assert len(df) == n and "position_y" in df.columns and df.attrs["scenario"] == "hand"


def test_flightlog_load_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        FlightLog.load(tmp_path / "x.npz")
    bad = tmp_path / "x.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="not a safefly flight log"):
        FlightLog.load(bad)
    with pytest.raises(InputError, match=r"npz or \.csv"):
        make_log(np.zeros((2, 3))).save(tmp_path / "x.txt")
