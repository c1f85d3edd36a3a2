"""Closed-loop demonstrations of the safety filter (thesis ch. 6, issue items 7–9).

Every test flies the real loop: casadi quadrotor + PD cascade + reference filter,
the exact radar model and :class:`~safefly.filter.controller.SafetyController`.
They assert distances kept, not signs. Tolerances (no radar noise):

* minimum clearance ≥ d_safe − 0.05 m (:data:`TOL`);
* clearance at rest after a straight push ≤ d_safe + 0.3 m (stops close to d_safe).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safefly.scenarios import load_scenario, simulate
from safefly.sim.log import FlightLog
from safefly.sim.metrics import metrics

D_SAFE = 1.0
TOL = 0.05
"""Allowed dip below d_safe without radar noise [m]."""


@pytest.fixture(scope="module")
def flights() -> dict[str, tuple[object, FlightLog]]:
    """Each ``filter-*`` scenario flown once (shared by the tests of this module)."""
    out: dict[str, tuple[object, FlightLog]] = {}
    for name in (
        "filter-wall",
        "filter-valve",
        "filter-wire",
        "filter-sideways",
        "filter-slide",
        "filter-corner",
        "filter-roof-pipe",
        "filter-wallfollow",
    ):
        sc = load_scenario(name)
        out[name] = (sc, simulate(sc))
    return out


def _at(log: FlightLog, t: float) -> int:
    """Row index of the sample at time ``t`` [s]."""
    return int(np.searchsorted(log.t, t - 1e-9))


def _window(log: FlightLog, t0: float, t1: float) -> slice:
    return slice(_at(log, t0), _at(log, t1))


@pytest.mark.parametrize(
    ("name", "t_rest"),
    [("filter-wall", 8.9), ("filter-valve", 9.95), ("filter-wire", 9.95)],
)
def test_straight_push_stops_at_d_safe_range_mode(flights: dict, name: str, t_rest: float) -> None:
    """Full stick (3 m/s) at a wall, a 1 m valve and a 5 mm wire (range radar)."""
    sc, log = flights[name]
    assert sc.radar.mode == "range"
    m = metrics(log, sc)
    assert not m["collided"]
    push = _window(log, 0.0, t_rest)
    assert log.clearance[push].min() >= D_SAFE - TOL
    k = _at(log, t_rest)
    assert log.clearance[k] <= D_SAFE + 0.3  # not 1 m short
    assert np.linalg.norm(log.velocity[k]) < 0.1  # at rest
    assert log.velocity[push, 1].max() > 1.0  # it did fly towards it


def test_backward_stick_after_wall_stop_moves_away(flights: dict) -> None:
    _sc, log = flights["filter-wall"]
    y_stop = log.position[_at(log, 9.0), 1]
    assert y_stop - log.position[-1, 1] > 1.0
    assert log.clearance.min() >= D_SAFE - TOL


def test_sideways_and_backward_stick_at_the_wall(flights: dict) -> None:
    """After stopping at the wall, +x stick moves along it and −y stick moves back."""
    _sc, log = flights["filter-sideways"]
    k8, k12 = _at(log, 8.0), _at(log, 12.0)
    assert log.clearance[k8] <= D_SAFE + 0.3
    assert log.position[k12, 0] - log.position[k8, 0] > 1.0
    assert log.position[k12, 1] - log.position[-1, 1] > 1.0
    assert log.clearance.min() >= D_SAFE - TOL


def test_slide_along_wall_at_45_degrees(flights: dict) -> None:
    """Stick at 45° into the +y wall: moves along +x while keeping the clearance."""
    _sc, log = flights["filter-slide"]
    assert log.clearance.min() >= D_SAFE - TOL
    near = log.position[:, 1] > 20.0 - 0.3 - 2.0  # within 2 m clearance of the wall
    assert near.any()
    first = int(np.flatnonzero(near)[0])
    assert log.position[-1, 0] - log.position[first, 0] > 3.0
    wall_clear = 20.0 - log.position[first:, 1] - log.radius
    assert wall_clear.max() < D_SAFE + 1.2  # stays along the wall, not pushed off it
    # the slide speed docs/filter.md quotes ("Slides in targets mode"): within d_safe +
    # 0.5 m of the wall and 2.5 m of the end wall, 1.79 m/s along it (84 % of 2.12 m/s,
    # braking for the end wall included) with the memory's planes; 1.32 m/s (62 %) with
    # the cones alone
    _check_slide(log, seconds=3.3, speed=1.79)


def test_slide_with_the_cones_alone() -> None:
    """``[filter] surfaces = false``: the slide docs/filter.md quotes for the cones."""
    sc = load_scenario("filter-slide")
    log = simulate(dataclasses.replace(sc, filter={**sc.filter, "surfaces": False}))
    assert log.clearance.min() >= D_SAFE - TOL
    _check_slide(log, seconds=5.4, speed=1.32)


def _check_slide(log: FlightLog, seconds: float, speed: float) -> None:
    """Within d_safe + 0.5 m of the wall and 2.5 m of the end wall: that long [s], at that
    mean speed along the wall [m/s], at 1.2 m of clearance or more, mean below 1.5 m."""
    wall = 20.0 - log.position[:, 1] - log.radius
    end = 20.0 - log.position[:, 0] - log.radius
    sliding = (wall <= D_SAFE + 0.5) & (end >= D_SAFE + 1.5)
    assert round(sliding.sum() * log.dt_att, 1) == seconds
    assert round(float(log.velocity[sliding, 0].mean()), 2) == speed
    assert 1.2 <= float(log.clearance[sliding].min()) and float(wall[sliding].mean()) < 1.5


def test_inside_corner_no_oscillation_not_stuck(flights: dict) -> None:
    """PX4's failure: ping-pong or lock-up in an inside corner."""
    _sc, log = flights["filter-corner"]
    assert log.clearance.min() >= D_SAFE - TOL
    rows = log.tick_rows()
    t = log.t[rows]
    bis = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    push = rows[(t > 1.0) & (t < 8.0)]
    along = log.target[push] @ bis
    flips = np.count_nonzero(np.diff(np.sign(np.where(np.abs(along) < 1e-3, 0.0, along))) != 0)
    assert flips <= 1
    across = log.target[push] @ np.array([1.0, -1.0, 0.0]) / np.sqrt(2.0)
    assert np.abs(across).max() < 0.1  # no sideways ping-pong between the walls
    k8 = _at(log, 8.0)
    assert log.clearance[k8] <= D_SAFE + 0.5  # reached the corner
    out = (log.position[k8] - log.position[-1]) @ bis
    assert out > 1.0  # pulling out along the bisector moves out


def test_roof_pipe_stops_below(flights: dict) -> None:
    """3D: full stick up under a 0.3 m pipe at z = 17 (up-looking sensor)."""
    _sc, log = flights["filter-roof-pipe"]
    assert log.clearance.min() >= D_SAFE - TOL
    assert log.position[:, 2].max() < 17.0 - 0.15 - log.radius - D_SAFE + TOL
    assert log.clearance[-1] <= D_SAFE + 0.3
    assert log.velocity[:, 2].max() > 1.0


def test_wall_follow_holds_distance_passes_objects_stops_at_end(flights: dict) -> None:
    sc, log = flights["filter-wallfollow"]
    m = metrics(log, sc)
    assert m["wall_distance_rms"] is not None and m["wall_distance_rms"] <= 0.1
    assert m["min_clearance"] >= D_SAFE - TOL
    assert m["filter_us"] is not None and m["filter_us"]["p50"] > 0.0
    y = log.position[:, 1]
    assert y.max() > 28.0 + 1.0  # passed the beam (y 14) and the valve (y 28)
    end_clear = 45.0 - y[-1] - log.radius
    assert D_SAFE - TOL <= end_clear <= D_SAFE + 0.3  # stopped at the end wall
    assert np.linalg.norm(log.velocity[-1]) < 0.05
    # returned to the set distance after the valve
    k = _at(log, 40.0)
    assert abs(log.position[k, 0] - log.radius - 2.0) < 0.05


def test_ttc_override_recorded(flights: dict) -> None:
    """Thesis §4.2.2: override when the command changed and TTC < t_safe, with magnitude."""
    _sc, log = flights["filter-wall"]
    rows = log.tick_rows()
    t = log.t[rows]
    ov = log.override[rows]
    inter = log.intervention[rows]
    pilot = log.pilot_velocity[rows]
    cmd = log.target[rows]
    np.testing.assert_allclose(inter, np.linalg.norm(cmd - pilot, axis=1), atol=1e-9)
    # wall 12 m ahead at the start (beyond the 5 m radar): no override
    assert not ov[t < 1.0].any()
    # braking at the wall with the stick still pushed: override with a large intervention
    braking = (t > 6.0) & (t < 8.9)
    assert ov[braking].all()
    assert inter[braking].max() > 2.5
    assert np.all(inter[ov] > 1e-3)
    # valve push: no override in open space, override all through the stop
    _sc2, log2 = flights["filter-valve"]
    rows2 = log2.tick_rows()
    assert not log2.override[rows2][log2.t[rows2] < 1.0].any()
    assert log2.override[rows2][log2.t[rows2] > 6.0].all()
