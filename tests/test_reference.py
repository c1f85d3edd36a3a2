"""Tests of the saturated 4th-order reference filter."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safefly.errors import ConfigError, InputError
from safefly.reference import ReferenceConfig, ReferenceFilter

FILTER = ReferenceFilter(ReferenceConfig())


def test_gains_reproduce_eq_4_4_polynomial() -> None:
    cfg = ReferenceConfig(zeta=0.8, omega0=2.5)
    k = cfg.gains
    # linear cascade: s^4 + k4 s^3 + k3 k4 s^2 + k2 k3 k4 s + k1 k2 k3 k4
    z, w = cfg.zeta, cfg.omega0
    np.testing.assert_allclose(
        [k.k4, k.k3 * k.k4, k.k2 * k.k3 * k.k4, k.k1 * k.k2 * k.k3 * k.k4],
        [4 * z * w, (2 + 4 * z**2) * w**2, 4 * z * w**3, w**4],
        rtol=1e-12,
    )


def test_bad_config_raises() -> None:
    with pytest.raises(ConfigError, match="v_max"):
        ReferenceConfig(v_max=0.0)
    with pytest.raises(ConfigError, match="omega0"):
        ReferenceConfig(omega0=float("nan"))
    with pytest.raises(InputError, match="mode"):
        FILTER.run(np.zeros(12), "hover", np.zeros(3), 10)
    with pytest.raises(InputError, match="target"):
        FILTER.run(np.zeros(12), "position", np.zeros(2), 10)


def _limits_hold(out: np.ndarray, cfg: ReferenceConfig, velocity_mode: bool = False) -> None:
    tol = 1e-12
    a_max = cfg.velocity_a_max if velocity_mode else cfg.a_max
    j_max = cfg.velocity_j_max if velocity_mode else cfg.j_max
    assert np.abs(out[3:6]).max() <= cfg.v_max + tol
    assert np.abs(out[6:9]).max() <= a_max + tol
    assert np.abs(out[9:12]).max() <= j_max + tol


@settings(max_examples=25, deadline=None)
@given(
    target=st.lists(st.floats(-30, 30), min_size=3, max_size=3),
    start_vel=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    velocity_mode=st.booleans(),
)
def test_limits_never_exceeded(
    target: list[float], start_vel: list[float], velocity_mode: bool
) -> None:
    cfg = FILTER.config
    xr = FILTER.initial_state(np.array([10.0, 10.0, 10.0]))
    xr[3:6] = start_vel
    out = FILTER.run(xr, "velocity" if velocity_mode else "position", np.array(target), 4000)
    _limits_hold(out, cfg, velocity_mode)


def test_position_mode_converges_without_overshoot() -> None:
    xr = FILTER.initial_state(np.array([2.0, 2.0, 18.0]))
    goal = np.array([5.0, 18.0, 12.0])
    out = FILTER.run(xr, "position", goal, 20000)
    np.testing.assert_allclose(out[0:3, -1], goal, atol=1e-3)
    assert np.abs(out[3:12, -1]).max() < 1e-3
    # critically damped: y never passes the goal by more than 1 cm
    assert out[1].max() <= goal[1] + 0.01
    # the 16 m y-step saturates at v_max
    assert out[4].max() == pytest.approx(FILTER.config.v_max, abs=1e-9)


def test_velocity_mode_tracks_constant_velocity() -> None:
    xr = FILTER.initial_state(np.array([0.0, 0.0, 0.0]))
    v = np.array([1.0, -2.0, 0.5])
    out = FILTER.run(xr, "velocity", v, 6000)
    np.testing.assert_allclose(out[3:6, -1], v, atol=1e-4)
    # position is the integral of velocity: slope over the last second equals v
    np.testing.assert_allclose((out[0:3, -1] - out[0:3, -1001]) / 1.0, v, atol=1e-3)
    # targets above v_max are saturated per axis
    out = FILTER.run(xr, "velocity", np.array([10.0, 0.0, -10.0]), 6000)
    np.testing.assert_allclose(out[3:6, -1], [3.0, 0.0, -3.0], atol=1e-4)


def test_velocity_gains_give_a_triple_pole() -> None:
    cfg = ReferenceConfig(velocity_omega0=7.0)
    k = cfg.velocity_gains
    # velocity path: s^3 + k4 s^2 + k3 k4 s + k2 k3 k4 = (s + w)^3
    np.testing.assert_allclose(
        [k.k4, k.k3 * k.k4, k.k2 * k.k3 * k.k4], [3 * 7.0, 3 * 7.0**2, 7.0**3], rtol=1e-12
    )
    roots = np.roots([1.0, k.k4, k.k3 * k.k4, k.k2 * k.k3 * k.k4])
    np.testing.assert_allclose(roots.real, -7.0, atol=1e-3)
    with pytest.raises(ConfigError, match="velocity_omega0"):
        ReferenceConfig(velocity_omega0=-1.0)
    with pytest.raises(ConfigError, match="velocity_j_max"):
        ReferenceConfig(velocity_j_max=float("inf"))


def test_velocity_mode_step_is_fast_and_monotone() -> None:
    """Small step (linear regime): the triple pole's 90 % rise 5.32/ω, no overshoot."""
    cfg = FILTER.config
    xr = FILTER.initial_state(np.zeros(3))
    out = FILTER.run(xr, "velocity", np.array([0.0, 0.2, 0.0]), 2000)
    vy = out[4] / 0.2
    t = np.arange(1, vy.size + 1) * cfg.dt
    rise = t[np.argmax(vy >= 0.9)]
    assert rise == pytest.approx(5.3223 / cfg.velocity_omega0, rel=0.02)
    assert vy.max() <= 1.0 + 1e-9
    assert np.all(np.diff(vy) >= -1e-12)
    # large step: acceleration-limited at velocity_a_max, still no overshoot
    out = FILTER.run(xr, "velocity", np.array([0.0, 3.0, 0.0]), 3000)
    assert np.abs(out[7]).max() == pytest.approx(cfg.velocity_a_max, abs=1e-9)
    assert out[4].max() <= 3.0 + 1e-9
    # position mode keeps the slower position-step limits
    out = FILTER.run(xr, "position", np.array([0.0, 16.0, 0.0]), 3000)
    assert np.abs(out[7]).max() == pytest.approx(cfg.a_max, abs=1e-9)
