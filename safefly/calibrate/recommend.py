"""Filter values for a fitted vehicle: ``a_brake`` and ``t_delay`` that cover its stops and
keep its approach to ``d_safe`` damped.

The fitted response (:mod:`safefly.calibrate.response`) stands in for the vehicle in the two
checks :mod:`safefly.calibrate.braking` runs on the simulated stack:

* **stops** — from steady speed ``v`` the command is held one filter period (the decision
  waits for the next scan), then zero; the travel is one
  :class:`~safefly.calibrate.braking.BrakingSample`; :func:`fit_braking` turns them into
  the tightest covering ``t_delay`` for the chosen ``a_brake``;
* **approach** — the one-dimensional closed loop of a braking row: each filter tick the
  remaining distance ``D`` gives the command ``min(v, v_stop(D))``; the smallest
  ``t_delay`` whose approach passes the margin by at most ``tolerance`` (bisection);
* **lag-compensated law** — ``t_delay`` for the stops alone, and the smallest ``t_lag``
  whose approach with it (``v_stop(D − t_lag·v)``) passes the margin by at most
  ``lag_tolerance`` (``docs/filter.md``, "Lag compensation").

``a_brake`` is the smallest acceleration limit among the fitted axes, or, where a log never
reached the limit, the largest acceleration it shows (what the vehicle is known to do).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from safefly.braking_law import BrakingLaw, lagged_range
from safefly.calibrate.braking import BrakingSample, fit_braking, smallest_ok
from safefly.calibrate.response import ResponseFit, integrate
from safefly.defaults import V_MAX
from safefly.errors import InputError

DT_SIM = 0.005
"""Integration step of the checks [s]."""


@dataclass(frozen=True)
class Recommendation:
    """``[filter]`` values for one vehicle.

    Attributes
    ----------
    a_brake : float
        Deceleration to trust [m/s²].
    t_delay : float
        Reaction time [s] (covers the stops and the approach).
    approach_delay : float
        Smallest ``t_delay`` whose approach passes the margin by ≤ ``tolerance`` [s].
    stop_delay : float
        The ``t_delay`` the stops alone need [s]: the delay of the lag-compensated law.
    t_lag : float
        Smallest ``t_lag`` whose approach with ``stop_delay`` (rounded up to 0.01 s)
        passes the margin by ≤ ``lag_tolerance`` [s] (``docs/filter.md``, "Lag
        compensation"; check it in closed loop).
    axis : str
        The slowest fitted axis (largest ``delay + tau``), the one simulated.
    a_basis : str
        ``"limit"`` (a fitted acceleration limit) or ``"seen"`` (largest acceleration in the
        log: the limit was never reached).
    rate : float
        Filter rate assumed [Hz].
    """

    a_brake: float
    t_delay: float
    approach_delay: float
    axis: str
    a_basis: str
    rate: float
    stop_delay: float = math.nan
    t_lag: float = math.nan

    def as_filter_values(self) -> dict[str, float]:
        """``{"a_brake": ..., "t_delay": ...}`` rounded up to 0.01 for a ``[filter]`` table."""
        return {
            "a_brake": math.floor(self.a_brake * 100.0) / 100.0,
            "t_delay": _ceil_cs(self.t_delay),
        }

    def as_lag_values(self) -> dict[str, float]:
        """``{"a_brake", "t_delay", "t_lag"}`` of the lag-compensated law, rounded as
        :meth:`as_filter_values` (``t_lag`` up to 0.01)."""
        return {
            "a_brake": math.floor(self.a_brake * 100.0) / 100.0,
            "t_delay": _ceil_cs(self.stop_delay),
            "t_lag": _ceil_cs(self.t_lag),
        }


def _ceil_cs(x: float) -> float:
    """``x`` rounded up to 0.01 (a hundredth, so that a recommendation stays covering)."""
    return math.ceil(x * 100.0) / 100.0


class _Vehicle:
    """The fitted axis as a 1-D vehicle on a fine grid, with its dead time."""

    def __init__(self, fit: ResponseFit, accel: float) -> None:
        self.delay_steps = round(fit.delay / DT_SIM)
        self.k = 1.0 - math.exp(-DT_SIM / fit.tau)
        self.lim = accel * DT_SIM


def stop_distance(fit: ResponseFit, accel: float, speed: float, rate: float) -> float:
    """Travel [m] from steady ``speed`` [m/s]: command held ``1/rate`` s, then zero."""
    hold_s = 1.0 / rate
    settle = fit.delay + 8.0 * fit.tau + speed / accel + 1.0
    n = round((hold_s + settle) / DT_SIM)
    t = np.arange(n) * DT_SIM
    u = np.where(t - fit.delay < hold_s, speed, 0.0)
    v = integrate(u, speed, fit.tau, accel, DT_SIM)
    x = np.cumsum(v) * DT_SIM
    return float(x.max())


def approach_overshoot(
    fit: ResponseFit,
    accel: float,
    a_brake: float,
    t_delay: float,
    speed: float,
    rate: float,
    gap: float = 4.0,
    duration: float = 8.0,
    t_lag: float = 0.0,
) -> float:
    """``max travel − gap`` [m] of the braking-row approach (see the module doc); with
    ``t_lag`` the row's lag term on the fitted vehicle's speed."""
    veh = _Vehicle(fit, accel)
    law = BrakingLaw(0.0, 0.0, a_brake, t_delay)
    per_tick = max(1, round(1.0 / (rate * DT_SIM)))
    n = round(duration / DT_SIM)
    queue = [speed] * (veh.delay_steps + 1)  # commands still in the dead time
    x, v, worst, cmd = 0.0, speed, 0.0, speed
    for i in range(n):
        if i % per_tick == 0:
            d = max(gap - x, 0.0)
            cmd = min(speed, law.speed_at(lagged_range(d, v, t_lag)))
        queue.append(cmd)
        u = queue.pop(0)
        dv = veh.k * (u - v)
        dv = min(max(dv, -veh.lim), veh.lim)
        v += dv
        x += v * DT_SIM
        worst = max(worst, x)
    return worst - gap


def recommend(
    fits: Sequence[ResponseFit],
    rate: float = 20.0,
    v_max: float = V_MAX,
    tolerance: float = 0.01,
    lag_tolerance: float = 0.001,
) -> Recommendation:
    """``a_brake`` and ``t_delay`` for the vehicle of ``fits`` (see the module doc).

    Parameters
    ----------
    fits : sequence of ResponseFit
        One per fitted axis (at least one).
    rate : float
        Filter rate [Hz].
    v_max : float
        Fastest approach to cover [m/s].
    tolerance : float
        Largest accepted pass of the margin in the approach [m].
    lag_tolerance : float
        The same for the lag-compensated law's approach [m].

    Raises
    ------
    InputError
        No fits, a non-positive ``rate``/``v_max``/``tolerance``, or no ``t_delay`` up to
        5 s keeps the approach within ``tolerance``.
    """
    if not fits:
        raise InputError("recommend: no fitted axis")
    for name, value in (("rate", rate), ("v_max", v_max), ("tolerance", tolerance)):
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"recommend: {name} must be a positive number, got {value!r}")
    slow = max(fits, key=lambda f: f.lag)
    limits = [(f.accel, "limit") if f.accel is not None else (f.accel_seen, "seen") for f in fits]
    a_brake, basis = min(limits, key=lambda p: p[0])
    if not a_brake > 0:
        raise InputError("recommend: the log shows no acceleration to base a_brake on")
    accel = a_brake  # the vehicle is not trusted to brake harder than a_brake
    speeds = np.round(np.arange(0.2, v_max + 1e-9, 0.2), 10)
    entry = [s for s in (1.0, 2.0, v_max) if s <= v_max]

    def ok(t_delay: float, t_lag: float = 0.0, tol: float = tolerance) -> bool:
        return all(
            approach_overshoot(slow, accel, a_brake, t_delay, s, rate, t_lag=t_lag) <= tol
            for s in entry
        )

    if not ok(5.0):
        raise InputError(f"recommend: the approach overshoots by > {tolerance} m even at 5 s")
    approach = 0.0 if ok(0.0) else smallest_ok(ok, 5.0, 0.005)
    samples = [
        BrakingSample(float(s), stop_distance(slow, accel, float(s), rate), math.nan)
        for s in speeds
    ]
    fit = fit_braking(samples, a_grid=[a_brake], min_t_delay=approach)
    stops = fit_braking(samples, a_grid=[a_brake]).t_delay

    def lag_ok(t_lag: float) -> bool:
        return ok(_ceil_cs(stops), t_lag, lag_tolerance)

    if lag_ok(0.0):
        lag = 0.0
    elif lag_ok(5.0):
        lag = smallest_ok(lag_ok, 5.0, 0.005)
    else:  # no lag term up to 5 s damps it: no such recommendation
        lag = math.nan
    return Recommendation(a_brake, fit.t_delay, approach, slow.axis, basis, float(rate), stops, lag)
