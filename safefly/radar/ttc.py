"""Time to collision (thesis eq. 4.2) and a per-sensor estimator from successive scans."""

from __future__ import annotations

import numpy as np

from safefly.errors import InputError
from safefly.radar.scan import RadarScan


def time_to_collision(range_: np.ndarray, range_rate: np.ndarray) -> np.ndarray:
    """Time to collision ``t_c = ρ / (-ρ̇)`` for approaching obstacles (thesis eq. 4.2).

    Parameters
    ----------
    range_ : array_like, shape (n,)
        Range ρ [m].
    range_rate : array_like, shape (n,)
        Range rate ρ̇ [m/s] (negative while approaching).

    Returns
    -------
    ndarray, shape (n,)
        ``t_c`` [s]; ``inf`` where not approaching (ρ̇ >= 0) or where either
        input is ``nan``/``inf``. ``0`` when ρ = 0 and approaching.
    """
    rho = np.asarray(range_, dtype=float)
    rate = np.asarray(range_rate, dtype=float)
    try:
        rho, rate = np.broadcast_arrays(rho, rate)
    except ValueError as exc:
        raise InputError(
            f"range and range_rate must have matching shapes, got {rho.shape} and {rate.shape}"
        ) from exc
    ok = np.isfinite(rho) & np.isfinite(rate) & (rate < 0.0)
    out = np.full(rho.shape, np.inf)
    np.divide(np.maximum(rho, 0.0), -rate, out=out, where=ok)
    return out


class TTCEstimator:
    """Range rate and time to collision per sensor by differencing successive scans.

    A sensor's rate is ``(ρ_k − ρ_{k−1}) / (stamp_k − stamp_{k−1})``. It is ``nan``
    (so ``t_c = inf``) when either range is ``inf``/``nan``; when a reading did not
    change stamp (stale sensor) the previous estimate is kept.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget previous scans."""
        self._ranges: np.ndarray | None = None
        self._stamps: np.ndarray | None = None
        self._rates: np.ndarray | None = None

    def update(self, scan: RadarScan) -> np.ndarray:
        """Feed one scan; return the time to collision per sensor [s], shape (n,)."""
        ranges = np.asarray(scan.ranges, dtype=float)
        stamps = np.asarray(scan.stamps, dtype=float)
        if self._ranges is None or self._ranges.shape != ranges.shape:
            self._rates = np.full(ranges.shape, np.nan)
        else:
            dt = stamps - self._stamps
            fresh = dt > 0.0
            valid = fresh & np.isfinite(ranges) & np.isfinite(self._ranges)
            rate = np.full(ranges.shape, np.nan)
            with np.errstate(invalid="ignore"):
                step = ranges - self._ranges
            np.divide(step, dt, out=rate, where=valid)
            self._rates = np.where(fresh, rate, self._rates)
        self._ranges = ranges.copy()
        self._stamps = stamps.copy()
        return time_to_collision(ranges, self._rates)

    @property
    def range_rate(self) -> np.ndarray | None:
        """Latest range rate per sensor [m/s] (``nan`` = unknown), or None before a scan."""
        return None if self._rates is None else self._rates.copy()
