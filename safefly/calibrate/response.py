"""A vehicle's velocity response per axis: model, simulation and fit to logged data.

Model (one axis): the vehicle follows its velocity set-point ``u`` after a dead time
``delay`` as a first-order lag of time constant ``tau``, with the acceleration clipped at
``accel``::

    dv/dt = clip((u(t − delay) − v) / tau, −accel, accel)

The set-point is held between its samples (zero-order hold, as an autopilot treats
set-points; or linearly interpolated, for a smooth set-point logged at a reduced rate).
:func:`fit_response` finds ``(delay, tau, accel)`` minimising the squared
error between the simulated and the logged velocity over the log's in-air segments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.errors import InputError

DT_FIT = 0.005
"""Integration step of the model [s]."""
ACCEL_UNLIMITED = 50.0
"""Upper bound of the fitted acceleration limit [m/s²] (a fit that ends near it: not reached)."""
MIN_EXCITATION = 0.1
"""Set-point standard deviation below which an axis is not fitted [m/s]."""


@dataclass(frozen=True)
class AxisData:
    """Set-point and estimate of one axis.

    Attributes
    ----------
    axis : str
        Name (``"x"``, ``"y"``, ``"z"``; z up).
    t_sp, v_sp : ndarray, shape (m,)
        Set-point times [s] (increasing) and velocities [m/s].
    t, v : ndarray, shape (n,)
        Estimate times [s] (increasing) and velocities [m/s].
    segments : tuple of (float, float)
        Time intervals to fit [s] (in the air, under velocity control).
    interpolation : {"hold", "linear"}
        How the set-point runs between its samples: ``hold`` (zero-order, as sent) or
        ``linear`` (a smooth set-point logged at a reduced rate, as PX4's logger does).
    """

    axis: str
    t_sp: np.ndarray
    v_sp: np.ndarray
    t: np.ndarray
    v: np.ndarray
    segments: tuple[tuple[float, float], ...]
    interpolation: str = "hold"

    def __post_init__(self) -> None:
        for name in ("t_sp", "v_sp", "t", "v"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        if self.t_sp.shape != self.v_sp.shape or self.t.shape != self.v.shape:
            raise InputError(f"axis {self.axis}: times and velocities differ in length")
        if self.t_sp.size < 2 or self.t.size < 2:
            raise InputError(f"axis {self.axis}: need at least two set-points and estimates")
        if self.interpolation not in ("hold", "linear"):
            raise InputError(f"interpolation must be hold or linear, got {self.interpolation!r}")

    def setpoint(self, t: np.ndarray) -> np.ndarray:
        """The set-point [m/s] at times ``t`` [s] (see ``interpolation``)."""
        if self.interpolation == "linear":
            return np.interp(t, self.t_sp, self.v_sp)
        return hold(self.t_sp, self.v_sp, t)

    def excitation(self) -> float:
        """Standard deviation of the set-point inside the segments [m/s]."""
        parts = [self.v_sp[(self.t_sp >= a) & (self.t_sp <= b)] for a, b in self.segments]
        vals = np.concatenate(parts) if parts else np.empty(0)
        vals = vals[np.isfinite(vals)]
        return float(vals.std()) if vals.size > 1 else 0.0


@dataclass(frozen=True)
class ResponseFit:
    """Fitted velocity response of one axis.

    Attributes
    ----------
    axis : str
        Axis name.
    delay : float
        Dead time [s].
    tau : float
        First-order time constant [s].
    accel : float or None
        Acceleration limit [m/s²]; None when the log never reached it.
    accel_seen : float
        Largest acceleration of the logged estimate, from differences over ≥ 0.1 s [m/s²]
        (a lower bound of what the vehicle can do).
    rmse : float
        Root-mean-square velocity error of the fit [m/s].
    n : int
        Estimate samples used.
    """

    axis: str
    delay: float
    tau: float
    accel: float | None
    accel_seen: float
    rmse: float
    n: int

    @property
    def lag(self) -> float:
        """``delay + tau`` [s]: the time the response trails the set-point."""
        return self.delay + self.tau


def hold(t_sp: np.ndarray, v_sp: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Zero-order hold of the samples ``(t_sp, v_sp)`` at times ``t`` (first value before)."""
    idx = np.searchsorted(t_sp, t, side="right") - 1
    return v_sp[np.clip(idx, 0, t_sp.size - 1)]


def integrate(u: np.ndarray, v0: float, tau: float, accel: float, dt: float) -> np.ndarray:
    """Velocities (n,) of the model driven by the (already delayed) set-points ``u`` (n,).

    Exact first-order step ``v += (1 − e^(−dt/tau))·(u − v)``, clipped to ``accel·dt``.
    """
    k = 1.0 - math.exp(-dt / tau)
    lim = accel * dt
    out = np.empty(u.size)
    v = float(v0)
    for i, ui in enumerate(u.tolist()):
        out[i] = v
        dv = k * (ui - v)
        if dv > lim:
            dv = lim
        elif dv < -lim:
            dv = -lim
        v += dv
    return out


class _Segment:
    """One fitted interval on the model's grid."""

    def __init__(self, data: AxisData, t0: float, t1: float, dt: float) -> None:
        self.grid = np.arange(t0, t1 + 1e-12, dt)
        # set-points from up to 1 s before the segment, so a delay can look back
        self.back = np.arange(t0 - 1.0, t1 + 1e-12, dt)
        self.u = data.setpoint(self.back)
        sel = (data.t >= t0) & (data.t <= t1)
        self.t, self.v = data.t[sel], data.v[sel]
        self.v0 = float(np.interp(t0, data.t, data.v))
        self.dt = dt

    def simulate(self, delay: float, tau: float, accel: float) -> np.ndarray:
        u_d = np.interp(self.grid - delay, self.back, self.u)
        v = integrate(u_d, self.v0, tau, accel, self.dt)
        return np.interp(self.t, self.grid, v)


def _segments(data: AxisData, dt: float) -> list[_Segment]:
    out = []
    for a, b in data.segments:
        if b - a > 1.0:
            seg = _Segment(data, a, b, dt)
            if seg.t.size >= 5 and np.isfinite(seg.u).all() and np.isfinite(seg.v).all():
                out.append(seg)
    return out


def fit_response(
    data: AxisData, dt: float = DT_FIT, loss: str = "linear", f_scale: float = 0.1
) -> ResponseFit:
    """Fit ``(delay, tau, accel)`` to one axis (see the module doc).

    Raises
    ------
    InputError
        No segment longer than 1 s with finite data, or the set-point hardly moves
        (standard deviation below :data:`MIN_EXCITATION`).
    """
    from scipy.optimize import least_squares

    if data.excitation() < MIN_EXCITATION:
        raise InputError(
            f"axis {data.axis}: the set-point hardly moves in flight "
            f"(std {data.excitation():.3f} m/s < {MIN_EXCITATION}): nothing to fit"
        )
    segs = _segments(data, dt)
    if not segs:
        raise InputError(f"axis {data.axis}: no in-air segment longer than 1 s with data")
    n = sum(s.t.size for s in segs)

    def residual(p: np.ndarray) -> np.ndarray:
        delay, tau, accel = float(p[0]), math.exp(p[1]), math.exp(p[2])
        return np.concatenate([s.simulate(delay, tau, accel) - s.v for s in segs])

    lo = np.array([0.0, math.log(0.01), math.log(0.2)])
    hi = np.array([1.0, math.log(3.0), math.log(ACCEL_UNLIMITED)])
    best = None
    for d0 in (0.05, 0.2, 0.45):
        for tau0 in (0.1, 0.5):
            x0 = np.array([d0, math.log(tau0), math.log(10.0)])
            sol = least_squares(
                residual, x0, bounds=(lo, hi), diff_step=1e-3, loss=loss, f_scale=f_scale
            )
            if best is None or sol.cost < best.cost:
                best = sol
    assert best is not None
    delay, tau, accel = float(best.x[0]), math.exp(best.x[1]), math.exp(best.x[2])
    # the acceleration the unlimited model needs for this log, and what the vehicle did
    need = seen = 0.0
    for s in segs:
        u_d = np.interp(s.grid - delay, s.back, s.u)
        v = integrate(u_d, s.v0, tau, ACCEL_UNLIMITED * 100.0, s.dt)
        need = max(need, float(np.max(np.abs(np.diff(v)))) / s.dt)
        seen = max(seen, _largest_accel(s.t, s.v))
    limited = accel < 0.9 * min(need, ACCEL_UNLIMITED)
    rmse = float(np.sqrt(np.mean(residual(best.x) ** 2)))
    return ResponseFit(
        axis=data.axis,
        delay=delay,
        tau=tau,
        accel=accel if limited else None,
        accel_seen=seen,
        rmse=rmse,
        n=n,
    )


def _largest_accel(t: np.ndarray, v: np.ndarray, span: float = 0.1) -> float:
    """Largest ``|Δv/Δt|`` over sample pairs at least ``span`` [s] apart (noise-robust)."""
    if t.size < 2:
        return 0.0
    j = np.searchsorted(t, t + span)
    ok = j < t.size
    if not ok.any():
        return 0.0
    i = np.flatnonzero(ok)
    return float(np.max(np.abs(v[j[ok]] - v[i]) / (t[j[ok]] - t[i])))


def simulate_fit(data: AxisData, fit: ResponseFit, dt: float = DT_FIT) -> list[tuple]:
    """Per segment ``(t, v_model)`` of the fitted model on the estimate times (for plots)."""
    accel = fit.accel if fit.accel is not None else ACCEL_UNLIMITED * 100.0
    return [(s.t, s.simulate(fit.delay, fit.tau, accel)) for s in _segments(data, dt)]
