"""The filter's braking model measured from the vehicle.

The braking half-planes (``docs/filter.md``) trust that from a commanded speed ``v`` the
vehicle stops within ``v·t_delay + v²/(2·a_brake)``.  Instead of guessing the two numbers,
:func:`measure_braking` flies the real low-level stack (reference filter, position PD,
attitude PD, rigid body) from steady speed ``v``, keeps the old command for the tick
during which the filter's decision is held, then commands zero and records how far the
vehicle travelled along its direction of motion (its furthest point).
:func:`fit_braking` turns those samples into the most economical ``(a_brake, t_delay)``
whose model distance covers every sample plus a stated margin.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from safefly.braking_law import BrakingLaw, lagged_range
from safefly.errors import InputError

DEFAULT_SPEEDS: tuple[float, ...] = tuple(np.round(np.arange(0.2, 3.0001, 0.2), 10))
"""Speeds sampled by default [m/s]: 0.2, 0.4, ..., 3.0."""


@dataclass(frozen=True)
class BrakingSample:
    """One measured stop.

    Attributes
    ----------
    speed : float
        Steady speed before the stop [m/s].
    distance : float
        Furthest travel along the direction of motion, from the start of the held tick
        (the tick whose radar scan decides the stop) [m].
    time : float
        Time from the start of the held tick until the speed stays below the rest
        threshold [s].
    """

    speed: float
    distance: float
    time: float


@dataclass(frozen=True)
class BrakingFit:
    """A conservative braking model ``d(v) = v·t_delay + v²/(2·a_brake)``.

    Attributes
    ----------
    a_brake : float
        Deceleration [m/s²].
    t_delay : float
        Reaction time [s].
    margin : float
        Absolute part of the required excess over every sample [m].
    rel_margin : float
        Relative part: the model covers ``distance·(1 + rel_margin) + margin`` [-].
    worst_excess : float
        Smallest ``d(v) − measured`` over the samples [m].
    """

    a_brake: float
    t_delay: float
    margin: float
    rel_margin: float
    worst_excess: float

    @property
    def law(self) -> BrakingLaw:
        """The fitted model as a :class:`~safefly.braking_law.BrakingLaw` (no margins)."""
        return BrakingLaw(0.0, 0.0, self.a_brake, self.t_delay)

    def distance(self, speed: np.ndarray | float) -> np.ndarray:
        """Model stopping distance [m] for ``speed`` [m/s] (any shape)."""
        return self.law.distance(speed)


def _speeds(speeds: Iterable[float]) -> np.ndarray:
    arr = np.asarray(list(speeds), dtype=float).reshape(-1)
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise InputError(f"braking speeds must be finite positive numbers [m/s], got {arr}")
    return arr


def measure_braking(
    stack: Any,
    speeds: Iterable[float] = DEFAULT_SPEEDS,
    direction: Sequence[float] = (0.0, 1.0, 0.0),
    hold_ticks: int = 1,
    settle_time: float = 3.0,
    brake_time: float = 4.0,
    rest_speed: float = 0.02,
) -> tuple[BrakingSample, ...]:
    """Fly ``stack`` to steady speed, command a stop, measure the distance travelled.

    Parameters
    ----------
    stack : LowLevelStack
        The vehicle (anything with ``tick``, ``initial_reference``, ``params``, ``dt``).
    speeds : iterable of float
        Steady speeds to brake from [m/s], each > 0 and ≤ the reference's ``v_max``.
    direction : sequence of 3 floats
        World direction of travel (normalised here); horizontal by default (+y).
    hold_ticks : int
        Ticks the old command is kept after the distance starts counting (1: the
        filter's decision is held for one tick before the next scan can change it).
    settle_time : float
        Time flown at the steady speed first [s].
    brake_time : float
        Time flown after the zero command [s]; the stop must happen within it.
    rest_speed : float
        Speed below which the vehicle counts as stopped [m/s].

    Returns
    -------
    tuple of BrakingSample
        One sample per speed, in the given order.

    Raises
    ------
    InputError
        Bad speeds, direction or times, or the vehicle did not stop within ``brake_time``.
    """
    from safefly.model import hover_trim

    v_all = _speeds(speeds)
    u = np.asarray(direction, dtype=float).reshape(-1)
    if u.shape != (3,) or not np.all(np.isfinite(u)) or np.linalg.norm(u) < 1e-9:
        raise InputError(f"braking direction must be 3 finite numbers, not zero, got {direction!r}")
    u = u / np.linalg.norm(u)
    if int(hold_ticks) != hold_ticks or hold_ticks < 0:
        raise InputError(f"hold_ticks must be an integer >= 0, got {hold_ticks!r}")
    if not (settle_time > 0 and brake_time > 0 and rest_speed > 0):
        raise InputError("settle_time, brake_time and rest_speed must be positive")
    v_max = float(stack.reference.v_max)
    if v_all.max() > v_max + 1e-9:
        raise InputError(f"braking speeds must be <= v_max = {v_max} m/s, got {v_all.max()}")
    dt = float(stack.dt)
    yaw = float(np.arctan2(u[1], u[0])) if np.hypot(u[0], u[1]) > 1e-9 else 0.0
    out = []
    for v in v_all:
        x = hover_trim(stack.params, np.array([10.0, 10.0, 10.0]), yaw=yaw).x
        xr = stack.initial_reference(x)
        cmd = v * u
        for _ in range(max(1, round(settle_time / dt))):
            res = stack.tick(x, xr, "velocity", cmd, yaw)
            x, xr = res.x, res.xr
        p0 = x[0:3].copy()
        travel, speed = [0.0], [float(np.linalg.norm(x[3:6]))]
        n_hold, n_brake = int(hold_ticks), max(1, round(brake_time / dt))
        for k in range(n_hold + n_brake):
            target = cmd if k < n_hold else np.zeros(3)
            res = stack.tick(x, xr, "velocity", target, yaw)
            x, xr = res.x, res.xr
            travel.extend(((res.xs[0:3].T - p0) @ u).tolist())
            speed.extend(np.linalg.norm(res.xs[3:6], axis=0).tolist())
        spd = np.asarray(speed)
        moving = np.flatnonzero(spd >= rest_speed)
        if moving.size and moving[-1] == spd.size - 1:
            raise InputError(
                f"vehicle did not stop within brake_time = {brake_time} s from {v} m/s"
            )
        t_rest = (moving[-1] + 1) * dt / stack.n_att if moving.size else 0.0
        out.append(BrakingSample(float(v), float(max(travel)), float(t_rest)))
    return tuple(out)


def fit_braking(
    samples: Sequence[BrakingSample],
    margin: float = 0.01,
    rel_margin: float = 0.05,
    a_grid: Sequence[float] | None = None,
    min_t_delay: float = 0.0,
) -> BrakingFit:
    """Conservative ``(a_brake, t_delay)`` for measured stops.

    Every sample must satisfy ``v·t_delay + v²/(2a) ≥ need = distance·(1 + rel_margin) +
    margin``.  For each candidate ``a`` the smallest such ``t_delay`` is
    ``max_i (need_i − v_i²/(2a)) / v_i`` (clipped at 0); the pair kept is the one with the
    least total excess ``Σ_i (d(v_i) − distance_i)``, i.e. the tightest covering model.

    Parameters
    ----------
    samples : sequence of BrakingSample
        Measured stops (at least two distinct speeds).
    margin : float
        Absolute excess required over every sample [m], ≥ 0 (default 1 cm).
    rel_margin : float
        Relative excess required over every sample [-], ≥ 0 (default 5 %).
    a_grid : sequence of float, optional
        Candidate decelerations [m/s²]; default 200 values in [0.2, 10].  Its largest
        value caps ``a_brake``.
    min_t_delay : float
        Lower bound on ``t_delay`` [s] (e.g. from :func:`min_approach_delay`).

    Raises
    ------
    InputError
        Fewer than two distinct speeds, bad samples, or a negative margin.
    """
    for name, val in (("margin", margin), ("rel_margin", rel_margin)):
        if not np.isfinite(val) or val < 0.0:
            raise InputError(f"braking fit {name} must be a finite number >= 0, got {val!r}")
    v = np.array([s.speed for s in samples], dtype=float)
    d = np.array([s.distance for s in samples], dtype=float)
    if np.unique(v).size < 2:
        raise InputError("fit_braking needs samples at two or more distinct speeds")
    if not (np.all(np.isfinite(v)) and np.all(v > 0) and np.all(np.isfinite(d))):
        raise InputError("braking samples must have finite positive speeds and finite distances")
    grid = np.asarray(a_grid if a_grid is not None else np.geomspace(0.2, 10.0, 200), float)
    if grid.size == 0 or np.any(~np.isfinite(grid)) or np.any(grid <= 0):
        raise InputError(f"a_grid must hold positive decelerations [m/s²], got {grid}")
    need = d * (1.0 + rel_margin) + margin
    if not np.isfinite(min_t_delay) or min_t_delay < 0.0:
        raise InputError(f"min_t_delay must be a finite number >= 0 s, got {min_t_delay!r}")
    laws = [BrakingLaw.covering(float(a), v, need, float(min_t_delay)) for a in grid]
    best = laws[int(np.argmin([np.sum(law.distance(v) - d) for law in laws]))]
    worst = float(np.min(best.distance(v) - d))
    return BrakingFit(best.a_brake, best.t_delay, float(margin), float(rel_margin), worst)


def approach_overshoot(
    stack: Any,
    a_brake: float,
    t_delay: float,
    speed: float = 3.0,
    gap: float = 4.0,
    direction: Sequence[float] = (0.0, 1.0, 0.0),
    duration: float = 8.0,
    t_lag: float = 0.0,
) -> float:
    """How far the vehicle passes a margin when approached with the braking law.

    The vehicle flies at steady ``speed`` towards a margin ``gap`` ahead.  Each tick the
    remaining distance ``D`` is measured at the start of the tick (as the radar does) and
    the command is ``min(speed, v_stop(D))`` with ``v·t_delay + v²/(2·a_brake) = D``: the
    one-dimensional closed loop of the filter's braking row, without radar or QP. With
    ``t_lag`` the row's lag term too: ``v_stop`` of ``D − t_lag·w`` while the actual
    velocity approaches at ``w > 0`` (:class:`~safefly.braking_law.Lag`).

    Returns
    -------
    float
        ``max travel − gap`` [m]: > 0 when the vehicle passed the margin.
    """
    from safefly.model import hover_trim

    if not (a_brake > 0 and t_delay >= 0 and t_lag >= 0 and speed > 0 and gap > 0 and duration > 0):
        raise InputError(
            "approach_overshoot: a_brake, speed, gap, duration > 0, t_delay, t_lag >= 0"
        )
    law = BrakingLaw(0.0, 0.0, float(a_brake), float(t_delay))
    u = np.asarray(direction, dtype=float).reshape(-1)
    u = u / np.linalg.norm(u)
    yaw = float(np.arctan2(u[1], u[0])) if np.hypot(u[0], u[1]) > 1e-9 else 0.0
    x = hover_trim(stack.params, np.array([10.0, 10.0, 10.0]), yaw=yaw).x
    xr = stack.initial_reference(x)
    for _ in range(round(3.0 / stack.dt)):
        res = stack.tick(x, xr, "velocity", speed * u, yaw)
        x, xr = res.x, res.xr
    p0 = x[0:3].copy()
    worst = 0.0
    for _ in range(round(duration / stack.dt)):
        remaining = gap - float((x[0:3] - p0) @ u)
        v_cmd = min(speed, law.speed_at(lagged_range(remaining, float(x[3:6] @ u), t_lag)))
        res = stack.tick(x, xr, "velocity", v_cmd * u, yaw)
        x, xr = res.x, res.xr
        worst = max(worst, float(np.max((res.xs[0:3].T - p0) @ u)))
    return worst - gap


def min_approach_delay(
    stack: Any,
    a_brake: float,
    tolerance: float = 0.01,
    speeds: Sequence[float] = (1.0, 2.0, 3.0),
    t_hi: float = 3.0,
    iterations: int = 8,
) -> float:
    """Smallest ``t_delay`` [s] whose braking-law approach passes the margin ≤ ``tolerance``.

    Near the margin ``v_stop ≈ D/t_delay``: the approach is a first-order loop of time
    constant ``t_delay`` closed around the vehicle's velocity lag, which rings (and
    passes the margin) when ``t_delay`` is short compared with that lag.  Bisection on
    :func:`approach_overshoot` over the entry ``speeds``; returns the upper end of the
    final bracket (so the returned value satisfies the tolerance).

    Raises
    ------
    InputError
        If even ``t_hi`` overshoots more than ``tolerance``.
    """

    def ok(t: float) -> bool:
        return all(approach_overshoot(stack, a_brake, t, v) <= tolerance for v in speeds)

    if not ok(t_hi):
        raise InputError(f"braking approach overshoots by > {tolerance} m even at {t_hi} s")
    return smallest_ok(ok, float(t_hi), float(t_hi) / 2 ** int(iterations))


def min_approach_lag(
    stack: Any,
    a_brake: float,
    t_delay: float,
    tolerance: float = 0.001,
    speeds: Sequence[float] = (1.0, 2.0, 3.0),
    directions: Sequence[Sequence[float]] = ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0)),
    lag_hi: float = 1.0,
    iterations: int = 7,
) -> float:
    """Smallest ``t_lag`` [s] whose lag-compensated approach with ``t_delay`` passes the
    margin by at most ``tolerance`` [m], over the entry ``speeds`` and ``directions``.

    Bisection on :func:`approach_overshoot`; returns the upper end of the final bracket.
    The one-dimensional loop leaves out the radar and the QP, so check the result in
    closed loop (``docs/filter.md``, "Lag compensation": for ours it gives 0.14 s with
    ``t_delay`` 0.5 s, enough for full stick at an obstacle; the mission's landing needs
    0.25 s).

    Raises
    ------
    InputError
        If even ``lag_hi`` overshoots more than ``tolerance``.
    """

    def ok(t_lag: float) -> bool:
        return all(
            approach_overshoot(stack, a_brake, t_delay, v, direction=d, t_lag=t_lag) <= tolerance
            for d in directions
            for v in speeds
        )

    if not ok(lag_hi):
        raise InputError(f"braking approach overshoots by > {tolerance} m even at t_lag {lag_hi} s")
    return smallest_ok(ok, float(lag_hi), float(lag_hi) / 2 ** int(iterations))


def smallest_ok(ok: Callable[[float], bool], hi: float, step: float) -> float:
    """Bisection on ``[0, hi]`` (``ok(hi)`` holds) for the smallest value that is ``ok``,
    to within ``step``: the upper end of the final bracket (so it is ``ok``)."""
    lo = 0.0
    while hi - lo > step:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def vehicle_braking_model(
    stack: Any,
    speeds: Iterable[float] = DEFAULT_SPEEDS,
    tolerance: float = 0.01,
) -> BrakingFit:
    """The braking model of one vehicle: measured stops + a ringing-free approach.

    ``a_brake`` is capped at the reference's velocity-mode acceleration limit (the
    vehicle is never commanded to decelerate faster); ``t_delay`` is the larger of the
    delay the stops need (:func:`fit_braking`) and :func:`min_approach_delay`.  The stops
    are measured along a horizontal axis and vertically (up and down), the worst of which
    the fit covers (per-axis limits make diagonal stops shorter).
    """
    v = _speeds(speeds)
    samples: list[BrakingSample] = []
    for direction in ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0)):
        samples.extend(measure_braking(stack, v, direction))
    a_cap = float(stack.reference.velocity_a_max)
    grid = np.geomspace(0.2, a_cap, 200)
    first = fit_braking(samples, a_grid=grid)
    t_min = min_approach_delay(stack, first.a_brake, tolerance)
    return fit_braking(samples, a_grid=grid, min_t_delay=t_min)
