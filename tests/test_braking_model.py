"""The braking model measured from the vehicle, and the controller's defaults against it."""

from __future__ import annotations

import numpy as np
import pytest

from safefly.calibrate.braking import (
    DEFAULT_SPEEDS,
    BrakingSample,
    approach_overshoot,
    fit_braking,
    measure_braking,
)
from safefly.control import LowLevelStack
from safefly.errors import InputError
from safefly.filter.config import FilterConfig
from safefly.model import QuadParams

DEFAULTS = FilterConfig()


@pytest.fixture(scope="module")
def stack() -> LowLevelStack:
    return LowLevelStack(QuadParams.preset("meam620"))


@pytest.fixture(scope="module")
def samples(stack: LowLevelStack) -> tuple[BrakingSample, ...]:
    """Stops from 0.2..3 m/s, horizontally and vertically (up, down)."""
    out: list[BrakingSample] = []
    for direction in ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0)):
        out.extend(measure_braking(stack, DEFAULT_SPEEDS, direction))
    return tuple(out)


def test_measured_stops_are_physical(samples: tuple[BrakingSample, ...]) -> None:
    horizontal = samples[: len(DEFAULT_SPEEDS)]
    v = np.array([s.speed for s in horizontal])
    d = np.array([s.distance for s in horizontal])
    assert np.all(np.diff(d) > 0)  # faster -> longer
    # at least the one-tick hold (v·0.05 s) and never shorter than v²/(2·a_max) + hold
    assert np.all(d >= v * 0.05 + v**2 / (2 * 3.0) - 1e-9)
    # the fast velocity loop: from 3 m/s the vehicle stops within 2.1 m (measured 1.98 m)
    assert d[-1] < 2.1
    assert all(0.0 < s.time < 2.0 for s in horizontal)


def test_fit_is_conservative_with_stated_margin(samples: tuple[BrakingSample, ...]) -> None:
    fit = fit_braking(samples, margin=0.01, rel_margin=0.05)
    v = np.array([s.speed for s in samples])
    d = np.array([s.distance for s in samples])
    assert np.all(fit.distance(v) >= d * 1.05 + 0.01 - 1e-12)
    # tight: some sample sits on the bound
    assert np.min(fit.distance(v) - (d * 1.05 + 0.01)) < 1e-9
    assert fit.worst_excess == pytest.approx(np.min(fit.distance(v) - d))


def test_fit_recovers_an_exact_model() -> None:
    a, t = 2.0, 0.3
    v = np.linspace(0.2, 3.0, 8)
    samples = [BrakingSample(float(s), float(s * t + s * s / (2 * a)), 1.0) for s in v]
    fit = fit_braking(samples, margin=0.0, rel_margin=0.0, a_grid=np.linspace(1.0, 3.0, 201))
    assert fit.a_brake == pytest.approx(a, abs=1e-9)
    assert fit.t_delay == pytest.approx(t, abs=1e-9)
    fit = fit_braking(samples, margin=0.0, rel_margin=0.0, min_t_delay=0.8)
    assert fit.t_delay >= 0.8
    assert np.all(fit.distance(v) >= [s.distance for s in samples])


def test_defaults_still_conservative_for_the_current_stack(
    stack: LowLevelStack, samples: tuple[BrakingSample, ...]
) -> None:
    """Re-measures the stack: a change that lengthens braking must fail here.

    The ``FilterConfig`` defaults must (1) cover every measured stop by ≥ 5 % + 1 cm and
    (2) approach a margin from 1, 2 and 3 m/s without passing it (1-D braking-law loop).
    """
    a, t = DEFAULTS.a_brake, DEFAULTS.t_delay
    v = np.array([s.speed for s in samples])
    d = np.array([s.distance for s in samples])
    assert np.all(v * t + v**2 / (2 * a) >= d * 1.05 + 0.01)
    for speed in (1.0, 2.0, 3.0):
        assert approach_overshoot(stack, a, t, speed) <= 0.005
    # the reachable-velocity rows allow at least the reference's acceleration
    assert DEFAULTS.a_max >= stack.reference.velocity_a_max


def test_short_delay_rings_past_the_margin(stack: LowLevelStack) -> None:
    """Why t_delay is longer than the stops alone need: with 0.4 s the approach passes."""
    assert approach_overshoot(stack, 3.0, 0.4, 3.0) > 0.05


def test_bad_input(stack: LowLevelStack) -> None:
    with pytest.raises(InputError, match="speeds"):
        measure_braking(stack, [0.0, 1.0])
    with pytest.raises(InputError, match="v_max"):
        measure_braking(stack, [5.0])
    with pytest.raises(InputError, match="direction"):
        measure_braking(stack, [1.0], direction=(0.0, 0.0, 0.0))
    with pytest.raises(InputError, match="distinct"):
        fit_braking([BrakingSample(1.0, 0.5, 1.0)])
    with pytest.raises(InputError, match="margin"):
        fit_braking([BrakingSample(1.0, 0.5, 1.0), BrakingSample(2.0, 1.0, 1.0)], margin=-1.0)
