"""The low-level stack: one casadi Function per position-control (high-level) tick.

One call advances one position period (50 ms at 20 Hz):

1. position PD sampled once at the start (zero-order hold) -> u1, desired roll/pitch,
   yaw-rate setpoint (rate-limited, wrap-safe);
2. ``n_att`` attitude ticks (100 Hz): attitude PD -> torques -> rotor thrusts (clipped);
3. inside each attitude tick, RK4 steps of the rigid body (``Rates.dynamics_dt``) and of
   the reference filter (``ReferenceConfig.dt``).

The whole period is one SX graph (no Python in the millisecond loop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from safefly.control.compile import compile_cached, config_key, find_compiler
from safefly.control.gains import Gains, Rates
from safefly.control.laws import attitude_pd_sym, mix_sym, position_pd_sym
from safefly.errors import ConfigError, InputError
from safefly.model.dynamics import rk4_sym
from safefly.model.params import QuadParams
from safefly.reference.config import ReferenceConfig
from safefly.reference.filter import REFERENCE_SIZE, ReferenceFilter, mode_flag, reference_step_sym
from safefly.state import STATE_SIZE


@dataclass(frozen=True)
class TickResult:
    """Result of one position period.

    Attributes
    ----------
    x : ndarray, shape (12,)
        Vehicle state at the end of the period.
    xr : ndarray, shape (12,)
        Reference ``[pos, vel, acc, jerk]`` at the end of the period.
    xs : ndarray, shape (12, n_att)
        Vehicle state at the end of each attitude period (``xs[:, -1] == x``).
    forces : ndarray, shape (4, n_att)
        Rotor thrusts applied during each attitude period [N] (within limits).
    """

    x: np.ndarray
    xr: np.ndarray
    xs: np.ndarray
    forces: np.ndarray


def _shaped(name: str, value: np.ndarray, size: int) -> np.ndarray:
    """``value`` as a float vector of ``size`` entries, else InputError naming ``name``."""
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (size,):
        raise InputError(f"{name} must have shape ({size},), got {np.shape(value)}")
    return arr


def _vector(name: str, value: np.ndarray, size: int) -> np.ndarray:
    """:func:`_shaped`, and finite, else InputError naming ``name``."""
    arr = _shaped(name, value, size)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {arr.tolist()}")
    return arr


#: The modules whose code builds the tick's graph: their text is part of the key of the
#: compiled library (an edit compiles anew).
_GRAPH_SOURCES = (
    *sorted(
        path
        for package in ("control", "model", "reference")
        for path in (Path(__file__).parents[1] / package).glob("*.py")
    ),
    Path(__file__).parents[1] / "state.py",
)


class LowLevelStack:
    """Reference filter + position PD + attitude PD + RK4 dynamics, one call per tick.

    Parameters
    ----------
    params : QuadParams
        Vehicle parameters.
    gains : Gains
        Position and attitude gains.
    reference : ReferenceConfig
        Reference filter limits and tuning.
    rates : Rates
        Loop rates.
    compile : bool or "auto"
        Compile the tick Function to C (cached on disk, see
        :mod:`safefly.control.compile`): ~20 µs instead of ~100 µs per tick.
        ``"auto"`` compiles when a C compiler is available, else uses the casadi VM.

    Notes
    -----
    :meth:`tick` uses preallocated casadi buffers: one stack must not be ticked from
    several threads at once.

    Attributes
    ----------
    function : casadi.Function
        ``(x (12,), xr (12,), flag (1,), target (3,), yaw (1,)) ->
        (x_next (12,), xr_next (12,), xs (12, n_att), forces (4, n_att))``,
        ``flag`` 0 = position mode, 1 = velocity mode.
    """

    def __init__(
        self,
        params: QuadParams | None = None,
        gains: Gains | None = None,
        reference: ReferenceConfig | None = None,
        rates: Rates | None = None,
        compile: bool | str = "auto",
    ) -> None:
        self.params = params if params is not None else QuadParams.meam620()
        self.gains = gains if gains is not None else Gains()
        self.reference = reference if reference is not None else ReferenceConfig()
        self.rates = rates if rates is not None else Rates()
        ref_per_att = self.rates.attitude_dt / self.reference.dt
        self._ref_per_att = round(ref_per_att)
        if self._ref_per_att < 1 or abs(ref_per_att - self._ref_per_att) > 1e-6 * ref_per_att:
            raise ConfigError(
                f"ReferenceConfig.dt ({self.reference.dt}) must divide the attitude period "
                f"({self.rates.attitude_dt})"
            )
        if compile not in (True, False, "auto"):
            raise ConfigError(f"compile must be True, False or 'auto', got {compile!r}")
        self._function: ca.Function | None = None
        use_c = compile is True or (compile == "auto" and find_compiler() is not None)
        self.compiled = use_c
        if use_c:
            values = (self.params, self.gains, self.reference, self.rates)
            key = config_key(values, _GRAPH_SOURCES)
            self._runner = compile_cached("lowlevel_tick", key, lambda: self.function)
        else:
            self._runner = self.function
        self._setup_buffers()

    @property
    def function(self) -> ca.Function:
        """The symbolic tick (see the class doc), built on first use (a compiled stack
        whose library is cached never needs it)."""
        if self._function is None:
            self._function = self._build()
        return self._function

    def _setup_buffers(self) -> None:
        buf, trigger = self._runner.buffer()
        n = self.n_att
        # the inputs are views of one vector, so one test checks them all for finiteness
        self._in_flat = np.zeros(STATE_SIZE + REFERENCE_SIZE + 5)
        cuts = np.cumsum([STATE_SIZE, REFERENCE_SIZE, 1, 3])
        self._in = np.split(self._in_flat, cuts)
        self._out = [
            np.zeros(STATE_SIZE),
            np.zeros(REFERENCE_SIZE),
            np.zeros(STATE_SIZE * n),
            np.zeros(4 * n),
        ]
        for i, arr in enumerate(self._in):
            buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate(self._out):
            buf.set_res(i, memoryview(arr))
        self._buffer, self._trigger = buf, trigger

    @property
    def dt(self) -> float:
        """Length of one tick [s] (the position period)."""
        return self.rates.position_dt

    @property
    def n_att(self) -> int:
        """Attitude ticks per call."""
        return self.rates.attitude_per_position

    def _build(self) -> ca.Function:
        p, g, r = self.params, self.gains, self.rates
        x0 = ca.SX.sym("x", STATE_SIZE)
        xr0 = ca.SX.sym("xr", REFERENCE_SIZE)
        flag = ca.SX.sym("flag")
        target = ca.SX.sym("target", 3)
        yaw = ca.SX.sym("yaw")
        pos = position_pd_sym(p, g.position, x0, xr0, yaw)
        step = self._attitude_step()
        x, xr = x0, xr0
        xs, fs = [], []
        for j in range(self.n_att):
            yaw_des = pos.yaw0 + pos.yaw_rate_des * (j * r.attitude_dt)
            euler_des = ca.vertcat(pos.roll_des, pos.pitch_des, yaw_des)
            omega_des = ca.vertcat(0.0, 0.0, pos.yaw_rate_des)
            x, xr, forces = step(x, xr, flag, target, euler_des, omega_des, pos.u1)
            xs.append(x)
            fs.append(forces)
        return ca.Function(
            "lowlevel_tick",
            [x0, xr0, flag, target, yaw],
            [x, xr, ca.horzcat(*xs), ca.horzcat(*fs)],
            ["x", "xr", "flag", "target", "yaw"],
            ["x_next", "xr_next", "xs", "forces"],
        )

    def _attitude_step(self) -> ca.Function:
        """One attitude period as a symbolic Function, built once and expanded ``n_att``
        times by :meth:`_build` (cheaper than building each period's graph anew):
        ``(x, xr, flag, target, euler_des, omega_des, u1) -> (x⁺, xr⁺, forces)``."""
        p, g, r = self.params, self.gains, self.rates
        x = ca.SX.sym("x", STATE_SIZE)
        xr = ca.SX.sym("xr", REFERENCE_SIZE)
        flag = ca.SX.sym("flag")
        target = ca.SX.sym("target", 3)
        euler_des = ca.SX.sym("euler_des", 3)
        omega_des = ca.SX.sym("omega_des", 3)
        u1 = ca.SX.sym("u1")
        u2 = attitude_pd_sym(p, g.attitude, x, euler_des, omega_des)
        forces = mix_sym(p, u1, u2)
        x_next = rk4_sym(p, x, forces, r.attitude_dt, r.dynamics_per_attitude)
        xr_next = xr
        for _ in range(self._ref_per_att):
            xr_next = reference_step_sym(self.reference, xr_next, flag, target)
        return ca.Function(
            "attitude_step",
            [x, xr, flag, target, euler_des, omega_des, u1],
            [x_next, xr_next, forces],
        )

    def initial_reference(self, x: np.ndarray) -> np.ndarray:
        """Reference at rest at the position of state ``x`` (12,); returns (12,)."""
        return ReferenceFilter.initial_state(_vector("x", x, STATE_SIZE)[0:3])

    def tick(
        self, x: np.ndarray, xr: np.ndarray, mode: str, target: np.ndarray, yaw: float
    ) -> TickResult:
        """Advance one position period.

        Parameters
        ----------
        x : ndarray, shape (12,)
            Vehicle state.
        xr : ndarray, shape (12,)
            Reference state (from :meth:`initial_reference` or the previous tick).
        mode : {"position", "velocity"}
            ``target`` is a waypoint [m] or a world velocity [m/s].
        target : ndarray, shape (3,)
            Waypoint or velocity setpoint.
        yaw : float
            Heading setpoint [rad] (any winding).

        Raises
        ------
        InputError
            On wrong shapes, non-finite values or an unknown mode.
        """
        flag = mode_flag(mode)
        yaw = float(yaw)
        if not math.isfinite(yaw):
            raise InputError(f"yaw must be finite, got {yaw!r}")
        x_in, xr_in, target_in = self._in[0], self._in[1], self._in[3]
        x_in[:] = _shaped("x", x, STATE_SIZE)
        xr_in[:] = _shaped("xr", xr, REFERENCE_SIZE)
        target_in[:] = _shaped("target", target, 3)
        self._in[2][0] = flag
        self._in[4][0] = yaw
        if not np.isfinite(self._in_flat).all():  # one test for all inputs, then name one
            for name, arr in (("x", x_in), ("xr", xr_in), ("target", target_in)):
                if not np.all(np.isfinite(arr)):
                    raise InputError(f"{name} must be finite, got {arr.tolist()}")
        self._trigger()
        n = self.n_att
        # casadi stores matrices column-major
        xs = self._out[2].reshape(n, STATE_SIZE).T.copy()
        forces = self._out[3].reshape(n, 4).T.copy()
        return TickResult(self._out[0].copy(), self._out[1].copy(), xs, forces)
