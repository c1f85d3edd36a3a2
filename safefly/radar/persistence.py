"""Detection memory: one missed or outlying scan does not erase what a sensor saw.

Each sensor keeps its last ``window`` fresh readings with the drone's position and the
sensor's world-frame edge rays ``e_k`` when each was taken. A static surface read at
``r_j`` from ``p_j`` is a point ``q = p_j + r_j·u`` with ``u`` a unit direction of that
pyramid. With ``Δ = p − p_j`` (the drone's own motion since) and ``B ≥ max_u Δ·u`` from
the edge rays (:func:`~safefly.constraints.coverage.edge_rays`),
``|q − p|² = r_j² − 2·r_j·Δ·u + |Δ|²``, so every remembered detection gives

* an upper bound ``r_j + |Δ|`` on what the sensor should read now, and
* a lower bound ``sqrt(max(r_j² − 2·r_j·B + |Δ|², 0))`` on how near that surface can
  be: about ``r_j − |Δ|`` when the drone moved towards the pyramid, growing when it
  moved away from it.

Per sensor and scan, with ``U`` and ``L`` the lower medians of those bounds over the
remembered finite readings (robust to a minority of outliers in the window):

* a reading ``r ≤ U + tolerance`` is believed as it is (a nearer reading always is);
* a reading far beyond, ``r > U + tolerance`` (a far outlier), and a miss (nothing seen,
  ``inf``) while detections are remembered, are not believed: the sensor's range is
  ``min(r, L)``, and the sensor is reported as *held*;
* a reading older than ``max_age`` is forgotten; so are all readings once the window
  holds only misses (the space was seen free ``window`` times in a row).

Faulty sensors (dead, stale, bad content) add nothing and keep their history.

Assumptions: static obstacles, the position is known (odometry drift over ``max_age``
must stay well below ``tolerance``), and the sensor's field of view moves little over
``max_age`` relative to the remembered surface (a yaw turn carries a sensor's memory
with it; the held range then applies to the directions the sensor looks at now).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.errors import ConfigError
from safefly.validation import check_numbers


@dataclass(frozen=True)
class PersistenceConfig:
    """Parameters of :class:`DetectionMemory`.

    Attributes
    ----------
    window : int
        Scans remembered per sensor (>= 1). A detection survives ``window − 1``
        consecutive misses.
    max_age : float
        Readings older than this are forgotten [s] (> 0).
    tolerance : float
        A reading more than this beyond the remembered detections is not believed [m]
        (>= 0).
    """

    window: int = 20
    max_age: float = 1.0
    tolerance: float = 0.5

    def __post_init__(self) -> None:
        w = self.window
        if isinstance(w, bool) or not isinstance(w, int | np.integer) or not 1 <= w <= 200:
            raise ConfigError(f"persistence window must be an integer in [1, 200], got {w!r}")
        check_numbers(self, "persistence", ("max_age",), ("tolerance",))


class DetectionMemory:
    """Per-sensor ring buffer of recent readings (see the module doc).

    Parameters
    ----------
    edges : ndarray, shape (n, 4, 3)
        Unit edge rays of each sensor's pyramid, body frame
        (:func:`~safefly.constraints.coverage.edge_rays`).
    factors : ndarray, shape (n,)
        :func:`~safefly.constraints.coverage.edge_factor` of each sensor.
    config : PersistenceConfig, optional
        Window, age limit and tolerance.
    """

    def __init__(
        self, edges: np.ndarray, factors: np.ndarray, config: PersistenceConfig | None = None
    ) -> None:
        self.config = PersistenceConfig() if config is None else config
        self._edges = np.asarray(edges, dtype=float)
        self._factors = np.asarray(factors, dtype=float)
        self.n = len(self._edges)
        w = self.config.window
        self._r = np.full((w, self.n), np.nan)  # nan: no reading (fault or empty slot)
        self._t = np.full(w, -np.inf)
        self._p = np.zeros((w, 3))
        self._e = np.zeros((w, self.n, 4, 3))  # world-frame edge rays per entry
        self._k = 0
        self._last_t = -math.inf

    def reset(self) -> None:
        """Forget everything."""
        self._r.fill(np.nan)
        self._t.fill(-np.inf)
        self._k = 0
        self._last_t = -math.inf

    def update(
        self,
        t: float,
        ranges: np.ndarray,
        fault: np.ndarray,
        position: np.ndarray,
        rotation: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Ranges to use this scan, then remember it.

        Parameters
        ----------
        t : float
            Scan time [s].
        ranges : ndarray, shape (n,)
            Readings [m] (``inf`` = nothing seen).
        fault : ndarray of bool, shape (n,)
            Sensors whose reading is not usable (left as they are, not remembered).
        position : ndarray, shape (3,)
            Drone centre at scan time, world frame [m].
        rotation : ndarray, shape (3, 3)
            Body-to-world rotation at scan time.

        Returns
        -------
        ranges : ndarray, shape (n,)
            ``min(reading, L)`` for held sensors, the reading otherwise [m].
        held : ndarray of bool, shape (n,)
            Sensors whose reading was not believed (a miss or a far reading while a
            detection is remembered).
        """
        cfg = self.config
        if t < self._last_t:  # a new run without reset(): forget the old one
            self.reset()
        self._last_t = t
        r_now = np.asarray(ranges, dtype=float)
        fault = np.asarray(fault, dtype=bool)
        p = np.asarray(position, dtype=float)
        recent = (t - self._t) <= cfg.max_age  # (w,)
        R = self._r
        valid = np.isfinite(R) & recent[:, None]
        out = r_now.copy()
        held = np.zeros(self.n, dtype=bool)
        if valid.any():
            delta = p - self._p  # (w, 3) motion since each entry [m]
            moved = np.sqrt((delta * delta).sum(axis=1))[:, None]  # (w, 1)
            along = np.einsum("wnkc,wc->wnk", self._e, delta).max(axis=2)  # (w, n)
            bound = np.where(along > 0.0, along * self._factors, along)
            Rv = np.where(valid, R, 0.0)
            low2 = Rv * Rv - 2.0 * Rv * bound + moved * moved
            lower_all = np.where(valid, np.sqrt(np.maximum(low2, 0.0)), np.inf)
            count = valid.sum(axis=0)
            col = np.flatnonzero(count)
            pick = (count[col] - 1) // 2  # lower median
            upper = np.sort(np.where(valid, R + moved, np.inf), axis=0)[pick, col]
            lower = np.sort(lower_all, axis=0)[pick, col]
            far = ~(r_now[col] <= upper + cfg.tolerance) & ~fault[col]  # inf and nan too
            idx = col[far]
            held[idx] = True
            now = np.where(np.isnan(r_now[idx]), np.inf, r_now[idx])
            out[idx] = np.minimum(now, lower[far])
        k = self._k
        self._r[k] = np.where(fault, np.nan, r_now)
        self._t[k] = t
        self._p[k] = p
        np.matmul(self._edges, np.asarray(rotation, dtype=float).T, out=self._e[k])
        self._k = (k + 1) % cfg.window
        return out, held
