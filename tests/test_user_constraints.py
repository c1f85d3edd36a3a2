"""User constraints and standing tasks: defined here, outside the package, and flown."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safefly import FilterConfig, SafetyFilter
from safefly.braking_law import lagged_range
from safefly.constraints import Constraint, FilterTick, RowBlock, stopping_speed
from safefly.errors import ConfigError, InputError
from safefly.filter.controller import SafetyController
from safefly.radar import RadarConfig, RadarScan
from safefly.scenarios import load_scenario, simulate
from safefly.tasks import TaskRow

D_SAFE = 1.0
#: Six sectors and up/down, nothing within range, level.
OPEN = RadarScan.from_ranges({}, RadarConfig(up_down=True))


class NoGoBox(Constraint):
    """Stay ``d_safe`` out of the box ``[lo, hi]``: brake along the nearest-point normal."""

    kind = "no_go"
    m = 1

    def __init__(
        self, lo: np.ndarray, hi: np.ndarray, config: FilterConfig, lag: bool = True
    ) -> None:
        self.lo, self.hi, self.cfg = np.asarray(lo, float), np.asarray(hi, float), config
        self.lag = lag  # the lag term of the config's law (docs/extending.md)

    def distance(self, p: np.ndarray) -> np.ndarray:
        """Centre-to-box distance of points ``p`` (k, 3) [m]."""
        return np.linalg.norm(np.clip(p, self.lo, self.hi) - p, axis=-1)

    def rows(self, tick: FilterTick) -> RowBlock:
        A, ub = np.zeros((1, 3)), np.array([np.inf])
        if tick.state is not None:
            p = np.asarray(tick.state.position, dtype=float)
            gap = np.clip(p, self.lo, self.hi) - p
            D = float(np.linalg.norm(gap))
            c = self.cfg
            A[0] = gap / D
            t_lag = c.t_lag if self.lag else 0.0
            D = lagged_range(D, float(A[0] @ tick.state.velocity), t_lag)
            ub[0] = stopping_speed(D, c.d_safe, c.radius, c.a_brake, c.t_delay)
        return RowBlock(self.kind, A, np.array([-np.inf]), ub, np.array([-1]))


class Rows(Constraint):
    """Returns whatever block it was given (to test the contract)."""

    kind = "given"

    def __init__(self, block: object, m: int = 1) -> None:
        self.block, self.m = block, m

    def rows(self, tick: FilterTick) -> object:
        return self.block


def _row(A, lb, ub) -> RowBlock:
    return RowBlock(
        "given", np.array([A], float), np.array([lb], float), np.array([ub], float), np.array([-1])
    )


def fly_box(filter_values: dict, lag: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """valve-push (3 m/s at a valve 10 m ahead) with a no-go box 4 m ahead of the start:
    the body's clearance to the box and to the world [m] over the flight."""
    scenario = load_scenario("valve-push")
    scenario = dataclasses.replace(scenario, filter={**scenario.filter, **filter_values})
    ctl = SafetyController(scenario)
    box = NoGoBox(np.array([8.0, 6.0, 0.0]), np.array([12.0, 7.0, 20.0]), ctl.config, lag)
    ctl = SafetyController(scenario, constraints=[box])
    log = simulate(scenario, controller=ctl, duration=8.0)
    clearance = box.distance(np.asarray(log.position)) - ctl.config.radius  # true body gap
    return clearance, np.asarray(log.clearance)


@pytest.mark.parametrize("law", [{}, {"t_delay": 0.5, "t_lag": 0.25}])
def test_no_go_box_is_kept_d_safe_away_under_full_stick_in_flight(law: dict) -> None:
    clearance, world = fly_box(law)
    assert clearance.min() >= D_SAFE - 0.02
    assert clearance[-1] <= D_SAFE + 0.1  # it flew up to the margin: not frozen far away
    assert not world.min() < D_SAFE - 0.02  # nor into anything else


def test_a_box_row_without_the_lag_term_overshoots_with_the_lag_law() -> None:
    # docs/extending.md: a user's braking row should carry the lag term too
    clearance, _ = fly_box({"t_delay": 0.5, "t_lag": 0.25}, lag=False)
    assert clearance.min() == pytest.approx(D_SAFE - 0.066, abs=0.005)


def test_user_rows_change_the_answer_and_name_their_kind() -> None:
    scan = OPEN
    f = SafetyFilter(constraints=[Rows(_row([0.0, 0.0, 1.0], -0.4, 0.4))])
    res = f.filter(np.array([0.0, 0.0, 2.0]), scan)
    assert res.velocity[2] == pytest.approx(0.4, abs=1e-6) and res.active == ("given",)
    assert SafetyFilter().filter(np.array([0.0, 0.0, 2.0]), scan).velocity[2] == pytest.approx(2)
    # the rows the tick solved, including the user's two one-sided rows
    names = res.rows.names
    k = names.index("given")
    assert names[k : k + 2] == ("given", "given")
    assert res.rows.margin(res.velocity).min() >= -1e-6


def test_a_bound_that_excludes_stopping_is_widened_to_zero() -> None:
    f = SafetyFilter(constraints=[Rows(_row([0.0, 0.0, 1.0], 0.5, 1.0))])  # "climb ≥ 0.5"
    res = f.filter(np.array([0.0, 0.0, 0.0]), OPEN)
    assert np.allclose(res.velocity, 0.0)


@pytest.mark.parametrize(
    ("block", "m", "error", "match"),
    [
        (None, 1, InputError, "RowBlock"),
        ("rows", 2, InputError, "expected \\(2, 3\\)"),
        ("nan", 1, InputError, "NaN"),
        ("rows", 0, ConfigError, "m must be"),
    ],
)
def test_bad_constraints_are_programmer_errors(block, m, error, match) -> None:
    if block == "rows":
        block = _row([0.0, 0.0, 1.0], -1.0, 1.0)
    elif block == "nan":
        block = _row([0.0, 0.0, 1.0], -1.0, np.nan)
    with pytest.raises(error, match=match):
        SafetyFilter(constraints=[Rows(block, m)]).filter(np.zeros(3), OPEN)


def test_standing_tasks_run_every_tick() -> None:
    class Sink:
        name = "sink"

        def row(self, scan, state) -> TaskRow:
            return TaskRow("sink", np.array([0.0, 0.0, 1.0]), -0.2)

    res = SafetyFilter(tasks=[Sink()]).filter(np.array([1.0, 0.0, 0.0]), OPEN)
    assert res.velocity[2] == pytest.approx(-0.2, abs=1e-4)
    assert res.velocity[0] == pytest.approx(1.0, abs=1e-4)
