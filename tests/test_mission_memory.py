"""Waypoint missions keep the detection memory in ``range`` mode (``docs/safety.md``).

Two flights of the default campaign (``tests/data/campaign``, the files the campaign
wrote): hybrid waypoint missions with a ``range`` radar past unmapped obstacles. Without
the memory they fell below ``d_safe − 0.05 m`` (0.66 m under a beam that leaves the ±15°
band above the path with no up/down sensors; 0.47 m with 28 % missed readings); with it
they keep the margin. Distances are the world's.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from safefly.algorithms import make_controller
from safefly.hybrid.controller import HybridController
from safefly.scenarios import load_scenario, simulate
from safefly.sim.metrics import metrics

DATA = Path(__file__).parent / "data" / "campaign"


@pytest.mark.parametrize("flight", ["flight-000039", "flight-000786"])
def test_range_mission_keeps_d_safe_with_the_memory(flight):
    sc = load_scenario(str(DATA / f"{flight}.toml"))
    assert sc.radar.mode == "range" and "persistence" not in sc.filter
    log = simulate(sc)
    m = metrics(log, sc)
    assert not m["collided"]
    assert m["min_clearance"] >= sc.d_safe - 0.05


def test_the_hybrid_filter_remembers_in_every_mode():
    sc = load_scenario(str(DATA / "flight-000039.toml"))
    ctl = make_controller("safefly", sc)
    assert isinstance(ctl, HybridController) and ctl.filter.config.persistence
