"""Casadi model of the quadrotor: x' = f(x, F) (thesis eq. 3.33–3.44).

State ``x`` (12,) = ``[p(3), v(3), euler(3), omega(3)]`` (see :mod:`safefly.state`),
input ``F`` (4,) = rotor thrusts [N], clipped to ``[f_min, f_max]`` inside the model.

Equations (world frame z up, body frame x forward, y left, z up)::

    p'     = v
    m v'   = [0, 0, -m g] + R(euler) [0, 0, u1]                  (eq. 3.37)
    euler' = W(euler)^-1 omega                                     (Z-X-Y kinematics)
    I w'   = u2 - omega x (I omega)                                (eq. 3.38)
    [u1, u2] = M F                                                 (eq. 3.44)

``W`` maps Z-X-Y Euler rates to body rates, ``omega = W [phi', theta', psi']`` with
``W = [[c_theta, 0, -c_phi s_theta], [0, 1, s_phi], [s_theta, 0, c_phi c_theta]]``.
(The thesis prints the Z-Y-X matrix in eq. 3.19; the Z-X-Y one is used here because it
is the one consistent with the rotation of eq. 3.18.  It is singular at roll = ±90°.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from safefly.errors import ConfigError, InputError
from safefly.model.params import QuadParams
from safefly.state import STATE_SIZE

N_ROTORS = 4


def rotation_zxy_sym(euler: ca.SX) -> ca.SX:
    """Symbolic body-to-world rotation of eq. 3.18; ``euler`` (3,) -> (3, 3)."""
    phi, theta, psi = euler[0], euler[1], euler[2]
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, st = ca.cos(theta), ca.sin(theta)
    cp, sp = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(cp * ct - sf * sp * st, -cf * sp, cp * st + ct * sf * sp),
        ca.horzcat(ct * sp + cp * sf * st, cf * cp, sp * st - cp * ct * sf),
        ca.horzcat(-cf * st, sf, cf * ct),
    )


def euler_rates_sym(euler: ca.SX, omega: ca.SX) -> ca.SX:
    """Z-X-Y Euler-angle rates [rad/s] (3,) from body rates ``omega`` (3,) [rad/s]."""
    phi, theta = euler[0], euler[1]
    ct, st = ca.cos(theta), ca.sin(theta)
    phi_dot = ct * omega[0] + st * omega[2]
    psi_dot = (-st * omega[0] + ct * omega[2]) / ca.cos(phi)
    theta_dot = omega[1] - ca.sin(phi) * psi_dot
    return ca.vertcat(phi_dot, theta_dot, psi_dot)


def clip_forces_sym(params: QuadParams, forces: ca.SX) -> ca.SX:
    """Rotor thrusts clipped elementwise to ``[f_min, f_max]`` [N]."""
    return ca.fmin(ca.fmax(forces, params.f_min), params.f_max)


def state_derivative_sym(params: QuadParams, x: ca.SX, forces: ca.SX, clip: bool = True) -> ca.SX:
    """Symbolic x' (12,) for state ``x`` (12,) and rotor thrusts ``forces`` (4,) [N].

    Parameters
    ----------
    params : QuadParams
        Vehicle parameters.
    x : casadi SX or MX, shape (12,)
        State.
    forces : casadi SX or MX, shape (4,)
        Commanded rotor thrusts [N].
    clip : bool
        Clip the thrusts to ``[f_min, f_max]`` (the physical rotor limits) first.
    """
    f = clip_forces_sym(params, forces) if clip else forces
    wrench = ca.mtimes(ca.DM(params.mixer()), f)
    u1, u2 = wrench[0], wrench[1:4]
    v, euler, omega = x[3:6], x[6:9], x[9:12]
    rot = rotation_zxy_sym(euler)
    acc = ca.vertcat(0.0, 0.0, -params.g) + rot[:, 2] * u1 / params.mass
    inertia = ca.DM(params.inertia)
    inertia_inv = ca.DM(np.linalg.inv(params.inertia))
    omega_dot = ca.mtimes(inertia_inv, u2 - ca.cross(omega, ca.mtimes(inertia, omega)))
    return ca.vertcat(v, acc, euler_rates_sym(euler, omega), omega_dot)


def rk4_sym(params: QuadParams, x: ca.SX, forces: ca.SX, dt: float, substeps: int = 1) -> ca.SX:
    """``substeps`` classical RK4 steps of total length ``dt`` [s] with ``forces`` held."""
    h = dt / substeps
    forces = clip_forces_sym(params, forces)
    for _ in range(substeps):
        k1 = state_derivative_sym(params, x, forces, clip=False)
        k2 = state_derivative_sym(params, x + 0.5 * h * k1, forces, clip=False)
        k3 = state_derivative_sym(params, x + 0.5 * h * k2, forces, clip=False)
        k4 = state_derivative_sym(params, x + h * k3, forces, clip=False)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def dynamics_function(params: QuadParams, clip: bool = True) -> ca.Function:
    """Casadi ``Function`` ``f(x (12,), F (4,)) -> xdot (12,)``."""
    x = ca.SX.sym("x", STATE_SIZE)
    forces = ca.SX.sym("F", N_ROTORS)
    return ca.Function(
        "quad_f",
        [x, forces],
        [state_derivative_sym(params, x, forces, clip)],
        ["x", "F"],
        ["xdot"],
    )


def integrator_function(params: QuadParams, dt: float, substeps: int = 1) -> ca.Function:
    """Casadi ``Function`` ``step(x (12,), F (4,)) -> x_next (12,)``.

    ``substeps`` RK4 steps of ``dt / substeps`` each, the (clipped) rotor thrusts held
    constant over ``dt`` [s].

    Raises
    ------
    ConfigError
        If ``dt`` is not positive or ``substeps`` < 1.
    """
    if not np.isfinite(dt) or dt <= 0.0:
        raise ConfigError(f"integrator dt must be positive, got {dt!r}")
    if int(substeps) != substeps or substeps < 1:
        raise ConfigError(f"integrator substeps must be an integer >= 1, got {substeps!r}")
    x = ca.SX.sym("x", STATE_SIZE)
    forces = ca.SX.sym("F", N_ROTORS)
    return ca.Function(
        "quad_rk4",
        [x, forces],
        [rk4_sym(params, x, forces, float(dt), int(substeps))],
        ["x", "F"],
        ["x_next"],
    )


@dataclass(frozen=True)
class HoverTrim:
    """Hover equilibrium (thesis eq. 3.45–3.47).

    Attributes
    ----------
    x : ndarray, shape (12,)
        Hover state: position, zero velocity, zero roll/pitch, yaw, zero rates.
    forces : ndarray, shape (4,)
        Rotor thrusts m g / 4 each [N].
    wrench : ndarray, shape (4,)
        ``[u1, u2]`` = ``[m g, 0, 0, 0]`` [N, N m].
    """

    x: np.ndarray
    forces: np.ndarray
    wrench: np.ndarray


def hover_trim(params: QuadParams, position: np.ndarray, yaw: float = 0.0) -> HoverTrim:
    """Hover equilibrium at ``position`` (3,) [m] with heading ``yaw`` [rad]."""
    p = np.asarray(position, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InputError(f"hover_trim position must be a finite (3,) array, got {position!r}")
    if not np.isfinite(yaw):
        raise InputError(f"hover_trim yaw must be finite, got {yaw!r}")
    x = np.zeros(STATE_SIZE)
    x[0:3] = p
    x[8] = float(yaw)
    forces = np.full(N_ROTORS, params.hover_force)
    return HoverTrim(x=x, forces=forces, wrench=params.mixer() @ forces)


def rotor_speeds(params: QuadParams, forces: np.ndarray) -> np.ndarray:
    """Rotor speeds Ω = sqrt(F / kF) [rad/s] for thrusts ``forces`` (..., 4) [N].

    Raises
    ------
    InputError
        If a thrust is negative or not finite.
    """
    f = np.asarray(forces, dtype=float)
    if f.shape[-1:] != (N_ROTORS,) or not np.all(np.isfinite(f)) or np.any(f < 0.0):
        raise InputError(f"rotor thrusts must be finite, >= 0, shape (..., 4); got {forces!r}")
    return np.sqrt(f / params.k_f)


def forces_from_wrench(params: QuadParams, wrench: np.ndarray) -> np.ndarray:
    """Rotor thrusts F = M^-1 u [N] (4,) for ``wrench`` u = [u1, u2] (4,) (no clipping)."""
    return np.linalg.solve(params.mixer(), np.asarray(wrench, dtype=float))


def linearize(
    params: QuadParams,
    x0: np.ndarray,
    u0: np.ndarray,
    wrt: Literal["forces", "wrench"] = "forces",
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``A = df/dx`` (12, 12) and ``B = df/du`` (12, 4) from casadi.

    Parameters
    ----------
    params : QuadParams
        Vehicle parameters.
    x0 : ndarray, shape (12,)
        Operating state.
    u0 : ndarray, shape (4,)
        Operating input: rotor thrusts [N] if ``wrt == "forces"``, or the wrench
        ``[u1, u2]`` [N, N m] of eq. 3.44 if ``wrt == "wrench"`` (then ``B`` is the
        ``B`` of eq. 3.48–3.50).

    Notes
    -----
    The rotor-limit clipping is left out of the Jacobian (it is the derivative of the
    unclipped model; identical wherever no rotor is saturated).
    """
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    u0 = np.asarray(u0, dtype=float).reshape(-1)
    if x0.shape != (STATE_SIZE,) or u0.shape != (N_ROTORS,):
        raise InputError(f"linearize needs x0 (12,) and u0 (4,), got {x0.shape}, {u0.shape}")
    if wrt not in ("forces", "wrench"):
        raise InputError(f"linearize wrt must be 'forces' or 'wrench', got {wrt!r}")
    x = ca.SX.sym("x", STATE_SIZE)
    u = ca.SX.sym("u", N_ROTORS)
    forces = u if wrt == "forces" else ca.mtimes(ca.DM(np.linalg.inv(params.mixer())), u)
    xdot = state_derivative_sym(params, x, forces, clip=False)
    jac = ca.Function("quad_jacobians", [x, u], [ca.jacobian(xdot, x), ca.jacobian(xdot, u)])
    a, b = jac(x0, u0)
    return np.array(a), np.array(b)
