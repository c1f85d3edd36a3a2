"""Saturated 4th-order reference filter in casadi (thesis eq. 4.5).

State ``xr`` (12,) = ``[pos(3), vel(3), acc(3), jerk(3)]`` (world frame, SI units)::

    tau1 = sat(k1 (x_d - pos), v_max)      position mode (x_d: waypoint [m])
    tau1 = sat(v_d, v_max)                 velocity mode (v_d: velocity target [m/s])
    tau2 = sat(k2 (tau1 - vel), a_max)
    tau3 = sat(k3 (tau2 - acc), j_max)
    snap = k4 (tau3 - jerk)

``sat`` is per axis.  Velocity mode uses its own k2..k4, a_max and j_max
(``ReferenceConfig.velocity_gains``, ``velocity_a_max``, ``velocity_j_max``): a triple pole
at ``-velocity_omega0`` instead of the position-step tuning.

The filter is integrated with RK4 at ``ReferenceConfig.dt``; after each step velocity,
acceleration and jerk are projected onto the active mode's boxes, so the limits hold
exactly (the linear inner loops would otherwise overshoot them by a few percent).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from safefly.errors import InputError
from safefly.reference.config import ReferenceConfig

REFERENCE_SIZE = 12
MODES: tuple[str, ...] = ("position", "velocity")


def mode_flag(mode: str) -> float:
    """Numeric mode flag used inside casadi graphs: 0.0 position, 1.0 velocity."""
    if mode not in MODES:
        raise InputError(f"reference mode must be one of {MODES}, got {mode!r}")
    return float(MODES.index(mode))


def _sat(x: ca.SX, limit: float | ca.SX) -> ca.SX:
    return ca.fmin(ca.fmax(x, -limit), limit)


def reference_derivative_sym(cfg: ReferenceConfig, xr: ca.SX, flag: ca.SX, target: ca.SX) -> ca.SX:
    """Symbolic xr' (12,) for state ``xr`` (12,), mode ``flag`` (0/1) and ``target`` (3,)."""
    k, kv = cfg.gains, cfg.velocity_gains
    pos, vel, acc, jerk = xr[0:3], xr[3:6], xr[6:9], xr[9:12]
    is_vel = flag > 0.5
    tau1_pos = _sat(k.k1 * (target - pos), cfg.v_max)
    tau1_vel = _sat(target, cfg.v_max)
    tau1 = ca.if_else(is_vel, tau1_vel, tau1_pos)
    k2 = ca.if_else(is_vel, kv.k2, k.k2)
    k3 = ca.if_else(is_vel, kv.k3, k.k3)
    k4 = ca.if_else(is_vel, kv.k4, k.k4)
    a_lim, j_lim = _limits(cfg, is_vel)
    tau2 = _sat(k2 * (tau1 - vel), a_lim)
    tau3 = _sat(k3 * (tau2 - acc), j_lim)
    snap = k4 * (tau3 - jerk)
    return ca.vertcat(vel, acc, jerk, snap)


def _limits(cfg: ReferenceConfig, is_vel: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(acceleration, jerk) limits of the active mode [m/s², m/s³]."""
    return (
        ca.if_else(is_vel, cfg.velocity_a_max, cfg.a_max),
        ca.if_else(is_vel, cfg.velocity_j_max, cfg.j_max),
    )


def reference_step_sym(cfg: ReferenceConfig, xr: ca.SX, flag: ca.SX, target: ca.SX) -> ca.SX:
    """One RK4 step of length ``cfg.dt`` followed by the projection onto the limits."""
    h = cfg.dt
    k1 = reference_derivative_sym(cfg, xr, flag, target)
    k2 = reference_derivative_sym(cfg, xr + 0.5 * h * k1, flag, target)
    k3 = reference_derivative_sym(cfg, xr + 0.5 * h * k2, flag, target)
    k4 = reference_derivative_sym(cfg, xr + h * k3, flag, target)
    nxt = xr + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    a_lim, j_lim = _limits(cfg, flag > 0.5)
    return ca.vertcat(
        nxt[0:3],
        _sat(nxt[3:6], cfg.v_max),
        _sat(nxt[6:9], a_lim),
        _sat(nxt[9:12], j_lim),
    )


def _check(name: str, value: np.ndarray, size: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be a finite array of shape ({size},), got {value!r}")
    return arr


class ReferenceFilter:
    """The reference filter as casadi Functions, with a small numpy API.

    Parameters
    ----------
    config : ReferenceConfig
        Limits, tuning and step.

    Attributes
    ----------
    step_function : casadi.Function
        ``(xr (12,), flag (1,), target (3,)) -> xr_next (12,)``, one ``config.dt`` step.
    """

    def __init__(self, config: ReferenceConfig | None = None) -> None:
        self.config = config if config is not None else ReferenceConfig()
        xr = ca.SX.sym("xr", REFERENCE_SIZE)
        flag = ca.SX.sym("flag")
        target = ca.SX.sym("target", 3)
        self.step_function = ca.Function(
            "reference_step",
            [xr, flag, target],
            [reference_step_sym(self.config, xr, flag, target)],
            ["xr", "flag", "target"],
            ["xr_next"],
        )
        self._runs: dict[int, ca.Function] = {}

    @staticmethod
    def initial_state(position: np.ndarray) -> np.ndarray:
        """Reference at rest at ``position`` (3,) [m]; returns (12,)."""
        xr = np.zeros(REFERENCE_SIZE)
        xr[0:3] = _check("position", position, 3)
        return xr

    def run(self, xr: np.ndarray, mode: str, target: np.ndarray, steps: int) -> np.ndarray:
        """Advance ``steps`` filter steps with a constant target.

        Returns
        -------
        ndarray, shape (12, steps)
            The reference state after each step (last column: the final state).
        """
        if int(steps) != steps or steps < 1:
            raise InputError(f"steps must be an integer >= 1, got {steps!r}")
        steps = int(steps)
        if steps not in self._runs:
            mapped = self.step_function.mapaccum("reference_run", steps, [0], [0])
            self._runs[steps] = mapped
        flag = mode_flag(mode)
        out = self._runs[steps](
            _check("xr", xr, REFERENCE_SIZE),
            ca.DM.ones(1, steps) * flag,
            ca.repmat(ca.DM(_check("target", target, 3)), 1, steps),
        )
        return np.array(out)
