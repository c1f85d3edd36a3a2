"""Lag compensation in closed loop: ``t_delay = 0.5``, ``t_lag = 0.25`` on our vehicle.

The default law (``t_delay`` 1 s, no lag term) is damped by its long delay. With the lag
term the delay can come down to 0.5 s (the vehicle's stops need 0.38 s): full stick at a
wall, a valve and a 5 mm wire still stops at ``d_safe`` (1.000 m, the world's distances),
and the drone gets within ``d_safe + 0.05 m`` 0.47–0.60 s sooner. Without the lag term
the same 0.5 s delay passes ``d_safe`` by 4 cm. The hybrid mission's landing (whose speed
law carries the same term) ends on the floor, not 4 cm below it as with ``t_lag = 0.2``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safefly.calibrate.braking import min_approach_lag
from safefly.control import LowLevelStack
from safefly.model import QuadParams
from safefly.scenarios import load_scenario, simulate
from safefly.sim.metrics import metrics

D_SAFE = 1.0
LAG = {"t_delay": 0.5, "t_lag": 0.25}


def fly(name: str, **filter_values: float):
    sc = load_scenario(name)
    sc = dataclasses.replace(sc, filter={**sc.filter, **filter_values})
    log = simulate(sc)
    return log, metrics(log, sc)


def reach_time(log) -> float:
    """First time the body is within ``d_safe + 0.05 m`` of a surface [s]."""
    near = np.flatnonzero(np.asarray(log.clearance) < D_SAFE + 0.05)
    return float(log.t[near[0]])


@pytest.mark.parametrize("name", ["filter-wall", "filter-valve", "filter-wire", "valve-push"])
def test_the_lag_term_stops_at_d_safe_sooner(name):
    log, m = fly(name, **LAG)
    assert not m["collided"]
    assert round(m["min_clearance"], 3) >= D_SAFE
    base, _ = fly(name)
    assert 0.45 <= reach_time(base) - reach_time(log) <= 0.62  # README: 0.47-0.60 s


def test_the_short_delay_alone_overshoots():
    _, m = fly("filter-valve", t_delay=0.5)
    assert m["min_clearance"] == pytest.approx(D_SAFE - 0.04, abs=0.01)


def test_the_one_dimensional_calibration_is_enough_for_the_stops():
    # min_approach_lag's 1-D loop picks 0.14 s: full stick keeps d_safe within 1 mm and
    # reaches the margin 1 s sooner than the defaults (the landing needs 0.25 s, below)
    t_lag = min_approach_lag(LowLevelStack(QuadParams.preset("meam620")), 3.0, 0.5)
    assert t_lag == pytest.approx(0.14, abs=0.01)
    log, m = fly("filter-valve", t_delay=0.5, t_lag=t_lag)
    assert D_SAFE - 0.001 <= m["min_clearance"] <= D_SAFE
    base, _ = fly("filter-valve")
    assert reach_time(log) <= reach_time(base) - 0.9


def lowest(log) -> float:
    """The body's lowest point over the flight [m] (the floor is z = 0)."""
    return float((np.asarray(log.position)[:, 2] - log.radius).min())


def test_the_landing_ends_on_the_floor():
    log, _ = fly("mission-short", **LAG)
    assert lowest(log) >= -1e-3
    assert np.linalg.norm(log.position[-1] - np.array([2.0, 2.0, 0.3])) < 0.05
    sinks, _ = fly("mission-short", t_delay=0.5, t_lag=0.2)  # too little lag for it
    assert lowest(sinks) == pytest.approx(-0.04, abs=0.01)
