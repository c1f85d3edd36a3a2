"""Symbolic (casadi) control laws: position PD (eq. 3.53–3.61) and attitude PD (eq. 3.51).

All functions take and return casadi SX/MX expressions so that they can be composed into
one graph per high-level tick (see :mod:`safefly.control.stack`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from safefly.control.gains import AttitudeGains, PositionGains
from safefly.model.params import QuadParams


def wrap_angle_sym(angle: ca.SX) -> ca.SX:
    """Angle wrapped to (−π, π] [rad], smooth away from ±π."""
    return ca.atan2(ca.sin(angle), ca.cos(angle))


def _clip(x: ca.SX, lo: float | ca.SX, hi: float | ca.SX) -> ca.SX:
    return ca.fmin(ca.fmax(x, lo), hi)


@dataclass(frozen=True)
class PositionOutput:
    """Symbolic outputs of the position PD (held for one position period).

    Attributes
    ----------
    u1 : SX, scalar
        Total thrust [N].
    roll_des, pitch_des : SX, scalar
        Desired roll and pitch [rad].
    yaw0 : SX, scalar
        Yaw at the sample [rad] (the yaw setpoint ramps from here).
    yaw_rate_des : SX, scalar
        Desired yaw rate [rad/s].
    acc_des : SX, shape (3,)
        Commanded acceleration [m/s²] after the tilt limit.
    """

    u1: ca.SX
    roll_des: ca.SX
    pitch_des: ca.SX
    yaw0: ca.SX
    yaw_rate_des: ca.SX
    acc_des: ca.SX


def position_pd_sym(
    params: QuadParams, gains: PositionGains, x: ca.SX, xr: ca.SX, yaw_target: ca.SX
) -> PositionOutput:
    """Position PD at one sample.

    Parameters
    ----------
    params : QuadParams
        Vehicle parameters (mass, g, thrust limits).
    gains : PositionGains
        Gains and limits; ``gains.form`` picks hover or trajectory form.
    x : SX, shape (12,)
        Vehicle state.
    xr : SX, shape (12,)
        Reference ``[pos, vel, acc, jerk]``.
    yaw_target : SX, scalar
        Heading setpoint [rad] (any winding; the error is wrapped).
    """
    kp, kd = ca.DM(gains.kp), ca.DM(gains.kd)
    r, v, yaw = x[0:3], x[3:6], x[8]
    err = xr[0:3] - r
    if gains.form == "hover":
        acc = kp * err - kd * v
    else:
        v_t = _clip(xr[3:6], -gains.v_max, gains.v_max)
        # eq. 3.59 with a smooth hand-over to hover: the tangential part of the error is
        # removed with weight |v_T|² / (|v_T|² + v_blend²).
        e_pos = err - ca.dot(err, v_t) * v_t / (ca.dot(v_t, v_t) + gains.v_blend**2)
        acc = xr[6:9] + kd * (v_t - v) + kp * e_pos
    a_h_max = params.g * np.tan(gains.tilt_max)
    a_h = ca.sqrt(acc[0] ** 2 + acc[1] ** 2 + 1e-12)
    scale = ca.fmin(1.0, a_h_max / a_h)
    a1, a2 = acc[0] * scale, acc[1] * scale
    a3 = _clip(acc[2], -params.g, 4.0 * params.f_max / params.mass - params.g)
    sy, cy = ca.sin(yaw), ca.cos(yaw)
    roll = _clip((a1 * sy - a2 * cy) / params.g, -gains.tilt_max, gains.tilt_max)
    pitch = _clip((a1 * cy + a2 * sy) / params.g, -gains.tilt_max, gains.tilt_max)
    u1 = params.mass * (params.g + a3)
    if gains.tilt_compensation:
        u1 = u1 / (ca.cos(x[6]) * ca.cos(x[7]))
    u1 = _clip(u1, 4.0 * params.f_min, 4.0 * params.f_max)
    yaw_err = wrap_angle_sym(yaw_target - yaw)
    yaw_rate = _clip(yaw_err / gains.yaw_time_constant, -gains.yaw_rate_max, gains.yaw_rate_max)
    return PositionOutput(u1, roll, pitch, yaw, yaw_rate, ca.vertcat(a1, a2, a3))


def attitude_pd_sym(
    params: QuadParams,
    gains: AttitudeGains,
    x: ca.SX,
    euler_des: ca.SX,
    omega_des: ca.SX,
) -> ca.SX:
    """Attitude PD eq. 3.51: body torques u2 (3,) [N m]; the yaw error is wrapped."""
    err = euler_des - x[6:9]
    err = ca.vertcat(err[0], err[1], wrap_angle_sym(err[2]))
    acc = ca.DM(gains.kp) * err + ca.DM(gains.kd) * (omega_des - x[9:12])
    return ca.mtimes(ca.DM(params.inertia), acc)


def mix_sym(params: QuadParams, u1: ca.SX, u2: ca.SX) -> ca.SX:
    """Rotor thrusts (4,) [N] from u = [u1, u2] via M^-1 (eq. 3.44), clipped to the limits."""
    forces = ca.mtimes(ca.DM(np.linalg.inv(params.mixer())), ca.vertcat(u1, u2))
    return _clip(forces, params.f_min, params.f_max)
