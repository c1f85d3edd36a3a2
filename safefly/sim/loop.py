"""The multi-rate closed loop (thesis §3.6; rates in docs/model.md).

Each high-level tick (20 Hz by default):

1. the radar scans the world at the current pose (if the scenario has a radar);
2. the pilot (or mission) gives its request;
3. the high-level controller turns the :class:`Observation` into a :class:`Command`;
4. one ``LowLevelStack.tick`` advances the reference filter, the position PD
   (zero-order hold over the tick), the attitude PD (100 Hz) and the rigid body
   (≤ 1 ms steps) by one high-level period in a single casadi call.

Nothing runs in Python below the tick rate; the log arrays are preallocated.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from safefly.controller import Command, HighLevelController, Observation
from safefly.errors import InputError
from safefly.sim.log import FlightLog
from safefly.sim.pilots import make_pilot
from safefly.state import VehicleState, rotation_zxy

HEADING_MIN_SPEED = 0.3
"""Horizontal speed above which the drone turns to face its direction of travel [m/s]."""


def _wrap(angle: float) -> float:
    """Angle wrapped to [-pi, pi) [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def heading_setpoint(cmd: Command, xr: np.ndarray, yaw: float, held: float) -> float:
    """Yaw setpoint [rad] for one tick.

    ``cmd.yaw`` when given; otherwise the heading of the commanded velocity
    (velocity mode) or of the reference velocity ``xr[3:5]`` (position mode) when
    its horizontal speed exceeds :data:`HEADING_MIN_SPEED`, else ``held``. The
    result is unwrapped to lie within ±π of the current ``yaw`` so the attitude
    loop turns the short way.
    """
    if cmd.yaw is not None:
        goal = float(cmd.yaw)
    else:
        vx, vy = (
            (float(cmd.target[0]), float(cmd.target[1]))
            if cmd.mode == "velocity"
            else (
                float(xr[3]),
                float(xr[4]),
            )
        )
        if vx * vx + vy * vy > HEADING_MIN_SPEED**2:
            goal = math.atan2(vy, vx)
        else:
            return held
    return yaw + _wrap(goal - yaw)


@dataclass(frozen=True)
class SimOptions:
    """Options of one run.

    Attributes
    ----------
    duration : float or None
        Simulated time [s]; None = the scenario's.
    stop_on_collision : bool
        End the run at the first tick whose body clearance drops below 0.
    """

    duration: float | None = None
    stop_on_collision: bool = False


def _default_stack(scenario: Any) -> Any:
    from safefly.control.stack import LowLevelStack
    from safefly.model.params import QuadParams

    return LowLevelStack(params=QuadParams.preset(scenario.quad))


def _default_radar(scenario: Any) -> Any:
    if scenario.radar is None:
        return None
    from safefly.radar import RadarArray

    return RadarArray(scenario.radar, scenario.radar_faults, scenario.world)


class Simulator:
    """Closed-loop simulator of one scenario flown by one controller.

    Parameters
    ----------
    scenario : Scenario
        What to fly (world, start, radar, pilot, vehicle preset, duration).
    controller : HighLevelController
        The high-level controller, called once per tick.
    algorithm : str, optional
        Name logged as ``FlightLog.algorithm``; default the controller's class name.
    stack : LowLevelStack, optional
        Low-level stack; default ``LowLevelStack(params=QuadParams.preset(scenario.quad))``.
    radar : RadarArray, optional
        Radar array; default built from the scenario (None when its radar is off).
    """

    def __init__(
        self,
        scenario: Any,
        controller: HighLevelController,
        algorithm: str | None = None,
        stack: Any = None,
        radar: Any = None,
    ) -> None:
        self.scenario = scenario
        self.algorithm = algorithm or type(controller).__name__
        self.controller = controller
        self.stack = stack if stack is not None else _default_stack(scenario)
        self.radar = radar if radar is not None else _default_radar(scenario)
        self.radius = float(self.stack.params.radius)
        self.dt_tick = float(self.stack.rates.position_dt)
        self.n_att = int(self.stack.rates.attitude_per_position)
        self.dt_att = self.dt_tick / self.n_att

    def run(self, options: SimOptions | None = None) -> FlightLog:
        """Fly the scenario once and return its log (see :class:`FlightLog`)."""
        opts = options or SimOptions()
        sc = self.scenario
        duration = sc.duration if opts.duration is None else float(opts.duration)
        if not (math.isfinite(duration) and duration > 0):
            raise InputError(
                f"simulate: duration must be a positive number of seconds, got {duration}"
            )
        n_ticks = max(1, math.ceil(duration / self.dt_tick - 1e-9))
        n_att = self.n_att
        n = 1 + n_ticks * n_att
        world = sc.world
        radius = self.radius

        xlog = np.empty((n, 12))
        forces = np.empty((n, 4))
        xr_tick = np.empty((n_ticks, 12))
        pilot_v = np.full((n_ticks, 3), np.nan)
        pilot_g = np.full((n_ticks, 3), np.nan)
        target = np.empty((n_ticks, 3))
        is_vel = np.zeros(n_ticks, dtype=bool)
        status: list[str] = [""] * n_ticks
        inter = np.full(n_ticks, np.nan)
        solve = np.full(n_ticks, np.nan)
        ttc = np.full(n_ticks, np.nan)
        override = np.zeros(n_ticks, dtype=bool)

        pilot = make_pilot(sc.pilot, sc.start_yaw)
        controller = self.controller
        controller.reset()
        radar = self.radar
        stack = self.stack
        x = np.asarray(sc.initial_state, dtype=float).copy()
        xr = np.asarray(stack.initial_reference(x), dtype=float)
        xlog[0] = x
        held_yaw = float(sc.start_yaw)
        dt = self.dt_tick
        stopped = False
        done = n_ticks

        wall0 = time.perf_counter()
        for k in range(n_ticks):
            t = k * dt
            pos = x[0:3]
            scan = radar.scan(t, pos, rotation_zxy(x[6:9])) if radar is not None else None
            request = pilot(t, pos)
            obs = Observation(t, VehicleState.from_vector(t, x), scan, request, dt)
            cmd = controller.update(obs)
            held_yaw = heading_setpoint(cmd, xr, float(x[8]), held_yaw)
            res = stack.tick(x, xr, cmd.mode, cmd.target, held_yaw)
            x = res.x
            xr = res.xr
            rows = slice(1 + k * n_att, 1 + (k + 1) * n_att)
            xlog[rows] = np.asarray(res.xs).T
            forces[rows] = np.asarray(res.forces).T
            xr_tick[k] = xr
            target[k] = cmd.target
            is_vel[k] = cmd.mode == "velocity"
            if request.velocity is not None:
                pilot_v[k] = request.velocity
            if request.goal is not None:
                pilot_g[k] = request.goal
            diag = cmd.diagnostics
            status[k] = diag.status
            if diag.intervention is not None:
                inter[k] = diag.intervention
            elif is_vel[k] and request.velocity is not None:
                inter[k] = float(np.linalg.norm(np.asarray(cmd.target) - request.velocity))
            if diag.solve_us is not None:
                solve[k] = diag.solve_us
            if diag.ttc is not None:
                ttc[k] = diag.ttc
            override[k] = diag.override
            if opts.stop_on_collision:
                if np.min(world.distance(xlog[rows, 0:3])) - radius < 0.0:
                    done = k + 1
                    stopped = done < n_ticks
                    break
        wall = time.perf_counter() - wall0

        n_used = 1 + done * n_att
        forces[0] = forces[1]
        tick_of_row = np.concatenate([[0], np.repeat(np.arange(done), n_att)])
        xlog = xlog[:n_used]
        clearance = np.asarray(world.distance(xlog[:, 0:3]), dtype=float) - radius
        t_rows = np.concatenate([[0.0], (np.arange(1, n_used)) * self.dt_att])
        return FlightLog(
            t=t_rows,
            tick=tick_of_row,
            position=xlog[:, 0:3].copy(),
            velocity=xlog[:, 3:6].copy(),
            euler=xlog[:, 6:9].copy(),
            omega=xlog[:, 9:12].copy(),
            ref_position=xr_tick[tick_of_row, 0:3],
            ref_velocity=xr_tick[tick_of_row, 3:6],
            pilot_velocity=pilot_v[tick_of_row],
            pilot_goal=pilot_g[tick_of_row],
            target=target[tick_of_row],
            target_is_velocity=is_vel[tick_of_row],
            status=np.asarray(status, dtype=str)[tick_of_row],
            intervention=inter[tick_of_row],
            solve_us=solve[tick_of_row],
            override=override[tick_of_row],
            clearance=clearance,
            forces=forces[:n_used],
            ttc=ttc[tick_of_row],
            scenario=str(sc.name),
            algorithm=self.algorithm,
            dt_tick=dt,
            dt_att=self.dt_att,
            sim_wall_s=wall,
            radius=radius,
            stopped_early=stopped,
        )
