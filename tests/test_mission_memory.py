"""Waypoint missions of the default campaign that once fell below ``d_safe − 0.05 m``.

The files the campaign wrote (``tests/data/campaign``), flown by the hybrid controller;
distances are the world's.

* Flights 39 and 786, ``range`` radar past unmapped obstacles: without the detection
  memory 0.66 m (under a beam that leaves the ±15° band above the path, no up/down
  sensors) and 0.47 m (28 % missed readings); with it they keep the margin.
* Flights 4170 and 7088, ``targets`` radar with a frozen sector: the filter steered
  around the frozen sector's block into a mapped tank wall that it had been handed out of
  its scan (4170: at 1.4 m/s, 0.014 m; 7088: 0.751 m); with the known map's rows among its
  hard rows (``KnownMapRows``) they keep the margin.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from safefly.algorithms import make_controller
from safefly.hybrid.controller import HybridController
from safefly.scenarios import load_scenario, simulate
from safefly.sim.metrics import metrics

DATA = Path(__file__).parent / "data" / "campaign"


@pytest.mark.parametrize(("flight", "quoted"), [("flight-000039", 1.10), ("flight-000786", 1.64)])
def test_range_mission_keeps_d_safe_with_the_memory(flight, quoted):
    sc = load_scenario(str(DATA / f"{flight}.toml"))
    assert sc.radar.mode == "range" and "persistence" not in sc.filter
    log = simulate(sc)
    m = metrics(log, sc)
    assert not m["collided"]
    assert m["min_clearance"] >= sc.d_safe - 0.05
    assert m["min_clearance"] == pytest.approx(quoted, abs=0.01)  # as docs/safety.md quotes it


def test_the_hybrid_filter_remembers_in_every_mode():
    sc = load_scenario(str(DATA / "flight-000039.toml"))
    ctl = make_controller("safefly", sc)
    assert isinstance(ctl, HybridController) and ctl.filter.config.persistence


@pytest.mark.parametrize(("flight", "quoted"), [("flight-004170", 1.59), ("flight-007088", 1.15)])
def test_the_filters_detour_keeps_the_known_maps_limits(flight, quoted):
    sc = load_scenario(str(DATA / f"{flight}.toml"))
    assert sc.radar.mode == "targets" and sc.radar_faults.stale
    m = metrics(simulate(sc), sc)
    assert not m["collided"]
    assert m["min_clearance"] >= sc.d_safe - 0.05
    assert m["min_clearance"] == pytest.approx(quoted, abs=0.01)  # as the docs quote it
