"""A vehicle slower than ours: its own braking model keeps the approach at ``d_safe``.

The low-level stack with the velocity path's bandwidth halved (``velocity_omega0`` 5 rad/s
instead of 10) lags its command about twice as long. With the default ``[filter]``
values (``t_delay`` 1 s, fitted to our vehicle) full stick at a wall, a valve and a 5 mm
wire passes ``d_safe`` by ≈ 0.17 m; with ``vehicle_braking_model`` of that stack (``t_delay``
≈ 1.6 s) the drone stops within 1 cm of it; with ``t_delay`` 0.5 s and the lag term that
``min_approach_lag`` picks for it, at it and sooner. Distances are the world's.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safefly.calibrate.braking import min_approach_lag, vehicle_braking_model
from safefly.control import LowLevelStack
from safefly.model import QuadParams
from safefly.reference.config import ReferenceConfig
from safefly.scenarios import load_scenario, simulate
from safefly.sim.metrics import metrics

SCENARIOS = ("filter-wall", "filter-valve", "filter-wire")
D_SAFE = 1.0


@pytest.fixture(scope="module")
def slow() -> LowLevelStack:
    ref = ReferenceConfig()
    ref = dataclasses.replace(ref, velocity_omega0=ref.velocity_omega0 / 2.0)
    return LowLevelStack(QuadParams.preset("meam620"), reference=ref)


def fly(name: str, stack: LowLevelStack, **filter_values: float):
    sc = load_scenario(name)
    assert sc.d_safe == D_SAFE
    sc = dataclasses.replace(sc, filter={**sc.filter, **filter_values})
    return simulate(sc, stack=stack), sc


def clearance(name: str, stack: LowLevelStack, **filter_values: float) -> float:
    log, sc = fly(name, stack, **filter_values)
    m = metrics(log, sc)
    assert not m["collided"]
    return m["min_clearance"]


def reach_time(log) -> float:
    """First time the body is within ``d_safe + 0.05 m`` of a surface [s]."""
    return float(log.t[np.flatnonzero(np.asarray(log.clearance) < D_SAFE + 0.05)[0]])


def test_the_default_braking_model_overshoots_on_a_slower_vehicle(slow):
    # why the model is the vehicle's: ours (t_delay 1 s) is too optimistic for this one
    assert clearance("filter-wall", slow) == pytest.approx(D_SAFE - 0.17, abs=0.02)


def test_the_slower_vehicles_own_model_stops_it_at_d_safe(slow):
    fit = vehicle_braking_model(slow)
    assert fit.t_delay == pytest.approx(1.59, abs=0.01)  # it lags longer than ours (1.0 s)
    for name in SCENARIOS:
        got = clearance(name, slow, a_brake=fit.a_brake, t_delay=fit.t_delay)
        assert D_SAFE - 0.01 <= got <= D_SAFE + 0.1, (name, got)


def test_the_lag_term_calibrated_for_it_stops_it_at_d_safe_sooner(slow):
    # docs/filter.md, "Lag compensation": the 1-D loop picks t_lag for t_delay 0.5 s
    t_lag = min_approach_lag(slow, 3.0, 0.5)
    assert t_lag == pytest.approx(0.375, abs=0.01)
    fit = vehicle_braking_model(slow)
    for name in SCENARIOS:
        lagged, sc = fly(name, slow, t_delay=0.5, t_lag=t_lag)
        m = metrics(lagged, sc)
        assert not m["collided"]
        assert D_SAFE <= round(m["min_clearance"], 3) <= D_SAFE + 0.002, (name, m)
        fitted, _ = fly(name, slow, a_brake=fit.a_brake, t_delay=fit.t_delay)
        assert reach_time(lagged) <= reach_time(fitted) - 0.8
