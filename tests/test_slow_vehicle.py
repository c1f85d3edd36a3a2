"""A vehicle slower than ours: its own braking model keeps the approach at ``d_safe``.

The low-level stack with the velocity path's bandwidth halved (``velocity_omega0`` 5 rad/s
instead of 10) lags its command about twice as long. With the default ``[filter]``
values (``t_delay`` 1 s, fitted to our vehicle) full stick at a wall, a valve and a 5 mm
wire passes ``d_safe`` by ≈ 0.17 m; with ``vehicle_braking_model`` of that stack (``t_delay``
≈ 1.6 s) the drone stops within 1 cm of it. Distances are the world's.
"""

from __future__ import annotations

import dataclasses

import pytest

from safefly.calibrate.braking import vehicle_braking_model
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


def clearance(name: str, stack: LowLevelStack, **filter_values: float) -> float:
    sc = load_scenario(name)
    assert sc.d_safe == D_SAFE
    sc = dataclasses.replace(sc, filter={**sc.filter, **filter_values})
    m = metrics(simulate(sc, stack=stack), sc)
    assert not m["collided"]
    return m["min_clearance"]


def test_the_default_braking_model_overshoots_on_a_slower_vehicle(slow):
    # why the model is the vehicle's: ours (t_delay 1 s) is too optimistic for this one
    assert clearance("filter-wall", slow) == pytest.approx(D_SAFE - 0.17, abs=0.02)


def test_the_slower_vehicles_own_model_stops_it_at_d_safe(slow):
    fit = vehicle_braking_model(slow)
    assert fit.t_delay == pytest.approx(1.59, abs=0.01)  # it lags longer than ours (1.0 s)
    for name in SCENARIOS:
        got = clearance(name, slow, a_brake=fit.a_brake, t_delay=fit.t_delay)
        assert D_SAFE - 0.01 <= got <= D_SAFE + 0.1, (name, got)


def test_the_lag_term_removes_the_slower_vehicles_overshoot(slow):
    # docs/filter.md, "Lag compensation": its own t_delay plus a lag term keeps d_safe
    fit = vehicle_braking_model(slow)
    for name in SCENARIOS:
        got = clearance(name, slow, a_brake=fit.a_brake, t_delay=fit.t_delay, t_lag=0.2)
        assert D_SAFE + 0.005 <= got <= D_SAFE + 0.02, (name, got)
        short = clearance(name, slow, t_delay=0.5, t_lag=0.5)
        assert D_SAFE <= round(short, 3) <= D_SAFE + 0.002, (name, short)
