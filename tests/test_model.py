"""Tests of the quadrotor parameters and casadi model."""

from __future__ import annotations

import numpy as np
import pytest

from safefly.errors import ConfigError, InputError
from safefly.model import (
    PRESET_NAMES,
    QuadParams,
    dynamics_function,
    forces_from_wrench,
    hover_trim,
    integrator_function,
    linearize,
    rotation_zxy,
    rotor_speeds,
)


@pytest.fixture(params=PRESET_NAMES)
def params(request: pytest.FixtureRequest) -> QuadParams:
    return QuadParams.preset(request.param)


def test_presets_are_plausible() -> None:
    small, big = QuadParams.meam620(), QuadParams.inspection()
    assert 0.17 <= small.mass <= 0.2 and small.arm_length == pytest.approx(0.086)
    assert big.mass == pytest.approx(1.5) and 2.0 <= big.thrust_to_weight <= 2.5
    assert small.gamma == pytest.approx(1.5e-9 / 6.11e-8)
    assert small.radius == pytest.approx(0.3)


def test_unknown_preset_and_bad_values_raise() -> None:
    with pytest.raises(ConfigError, match="unknown QuadParams preset"):
        QuadParams.preset("nope")
    base = QuadParams.meam620()
    with pytest.raises(ConfigError, match="mass"):
        base.with_(mass=-1.0)
    with pytest.raises(ConfigError, match="lift"):
        base.with_(f_max=0.1)
    with pytest.raises(ConfigError, match="f_min"):
        base.with_(f_min=1.0)
    with pytest.raises(ConfigError, match="positive definite"):
        base.with_(inertia=np.diag([1e-4, -1e-4, 1e-4]))
    with pytest.raises(ConfigError, match="symmetric"):
        base.with_(inertia=np.array([[1e-4, 1e-5, 0], [0, 1e-4, 0], [0, 0, 1e-4]]))
    with pytest.raises(ConfigError, match="radius"):
        base.with_(radius=0.0)


def test_hover_trim_is_equilibrium(params: QuadParams) -> None:
    trim = hover_trim(params, np.array([2.0, 2.0, 18.0]), yaw=0.7)
    xdot = np.array(dynamics_function(params)(trim.x, trim.forces)).ravel()
    assert np.abs(xdot).max() < 1e-12
    np.testing.assert_allclose(trim.wrench, [params.mass * params.g, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(forces_from_wrench(params, trim.wrench), trim.forces)
    with pytest.raises(InputError):
        hover_trim(params, np.array([1.0, 2.0]))


def test_rotor_speeds(params: QuadParams) -> None:
    omega = rotor_speeds(params, np.full(4, params.hover_force))
    np.testing.assert_allclose(params.k_f * omega**2, params.hover_force, rtol=1e-12)
    with pytest.raises(InputError):
        rotor_speeds(params, np.array([1.0, -1.0, 1.0, 1.0]))


def _random_state(rng: np.random.Generator) -> np.ndarray:
    x = np.concatenate(
        [
            rng.uniform(0, 20, 3),
            rng.uniform(-3, 3, 3),
            rng.uniform(-0.6, 0.6, 3) * np.array([1, 1, 5]),
            rng.uniform(-3, 3, 3),
        ]
    )
    return x


def test_jacobians_match_central_differences(params: QuadParams) -> None:
    rng = np.random.default_rng(1)
    f = dynamics_function(params, clip=False)
    for _ in range(5):
        x0 = _random_state(rng)
        u0 = rng.uniform(params.f_min, params.f_max, 4)
        a, b = linearize(params, x0, u0)
        a_fd, b_fd = np.zeros_like(a), np.zeros_like(b)
        for i in range(12):
            h = 1e-6 * max(1.0, abs(x0[i]))
            e = np.zeros(12)
            e[i] = h
            a_fd[:, i] = (np.array(f(x0 + e, u0)) - np.array(f(x0 - e, u0))).ravel() / (2 * h)
        for i in range(4):
            h = 1e-7
            e = np.zeros(4)
            e[i] = h
            b_fd[:, i] = (np.array(f(x0, u0 + e)) - np.array(f(x0, u0 - e))).ravel() / (2 * h)
        assert np.linalg.norm(a - a_fd) / np.linalg.norm(a) < 1e-5
        assert np.linalg.norm(b - b_fd) / np.linalg.norm(b) < 1e-5


def test_euler_kinematics_consistent_with_rotation(params: QuadParams) -> None:
    """R' = R S(omega): checks the Z-X-Y Euler-rate matrix against eq. 3.18."""
    rng = np.random.default_rng(2)
    f = dynamics_function(params)
    for _ in range(5):
        x = _random_state(rng)
        euler_dot = np.array(f(x, np.full(4, params.hover_force))).ravel()[6:9]
        h = 1e-6
        r_dot = (rotation_zxy(x[6:9] + h * euler_dot) - rotation_zxy(x[6:9] - h * euler_dot)) / (
            2 * h
        )
        w = x[9:12]
        skew = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        np.testing.assert_allclose(r_dot, rotation_zxy(x[6:9]) @ skew, atol=1e-7)


def test_linearisation_at_hover_has_double_integrator_structure(params: QuadParams) -> None:
    psi = 0.4
    trim = hover_trim(params, np.array([1.0, 2.0, 3.0]), yaw=psi)
    a, b = linearize(params, trim.x, trim.wrench, wrt="wrench")
    g = params.g
    np.testing.assert_allclose(a[0:3, 3:6], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(a[6:9, 9:12], np.eye(3), atol=1e-12)
    # eq. 3.48: r1'' = g(dtheta cos psi + dphi sin psi), r2'' = g(dtheta sin psi - dphi cos psi)
    expected = g * np.array([[np.sin(psi), np.cos(psi)], [-np.cos(psi), np.sin(psi)]])
    np.testing.assert_allclose(a[3:5, 6:8], expected, atol=1e-12)
    mask = np.ones_like(a, dtype=bool)
    mask[0:3, 3:6] = mask[6:9, 9:12] = mask[3:5, 6:8] = False
    assert np.abs(a[mask]).max() < 1e-12
    np.testing.assert_allclose(b[5], [1 / params.mass, 0, 0, 0], atol=1e-12)
    inv = np.linalg.inv(params.inertia)
    np.testing.assert_allclose(b[9:12, 1:4], inv, rtol=1e-9, atol=1e-9 * np.abs(inv).max())


def test_thrust_limits_clip(params: QuadParams) -> None:
    f = dynamics_function(params)
    x = hover_trim(params, np.zeros(3)).x
    over = np.array(f(x, np.full(4, 10 * params.f_max))).ravel()
    at_max = np.array(f(x, np.full(4, params.f_max))).ravel()
    np.testing.assert_allclose(over, at_max)
    under = np.array(f(x, np.full(4, -5.0))).ravel()
    assert under[5] == pytest.approx(4 * params.f_min / params.mass - params.g)


def test_rk4_integrator_matches_free_fall_and_converges(params: QuadParams) -> None:
    x0 = hover_trim(params, np.array([0.0, 0.0, 10.0])).x
    x0[3] = 1.0
    step = integrator_function(params, 0.5, substeps=5)
    x1 = np.array(step(x0, np.zeros(4))).ravel()
    fall = 4 * params.f_min / params.mass - params.g
    assert x1[2] == pytest.approx(10.0 + 0.5 * fall * 0.25, abs=1e-12)
    assert x1[0] == pytest.approx(0.5, abs=1e-12)
    # spinning and tilted: 1 vs 10 substeps agree to RK4 order
    x0[6:12] = [0.2, -0.1, 0.3, 1.0, -2.0, 0.5]
    forces = np.array([0.3, 0.25, 0.2, 0.27]) * params.f_max
    coarse = np.array(integrator_function(params, 0.01, 1)(x0, forces)).ravel()
    fine = np.array(integrator_function(params, 0.01, 10)(x0, forces)).ravel()
    assert np.abs(coarse - fine).max() < 1e-6
    with pytest.raises(ConfigError):
        integrator_function(params, -0.1)


def test_rotations_of_many_attitudes_are_the_single_ones():
    from safefly.state import rotations_zxy

    euler = np.random.default_rng(3).uniform(-3.0, 3.0, size=(40, 3))
    got = rotations_zxy(euler)
    assert got.shape == (40, 3, 3)
    for e, r in zip(euler, got, strict=True):
        np.testing.assert_array_equal(r, rotation_zxy(e))
