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


@dataclass(frozen=True)
class PointMemoryConfig:
    """Parameters of :class:`PointMemory`.

    Attributes
    ----------
    ttl : float
        A remembered point is forgotten this long after it was last seen [s] (> 0).
    clear_scans : int
        A point inside a sensor's view that reads beyond it this many scans in a row is
        dropped (>= 1).
    tolerance : float
        A reading within this of a point's distance sees the point again [m] (>= 0).
    voxel : float
        New points closer than this to a remembered one refresh it [m] (> 0).
    max_points : int
        At most this many points are kept (the oldest go first).
    """

    ttl: float = 30.0
    clear_scans: int = 6
    tolerance: float = 0.3
    voxel: float = 0.15
    max_points: int = 4000

    def __post_init__(self) -> None:
        check_numbers(self, "point memory", ("ttl", "voxel"), ("tolerance",))
        for name in ("clear_scans", "max_points"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ConfigError(f"point memory {name} must be an integer >= 1, got {v!r}")


class PointMemory:
    """World-frame points of recent detections, for the directions no sensor covers.

    A detection that leaves every sensor's view (a wire above the path, once the drone
    is close enough that it is above the ±15° band) is still there. Each scan adds the
    points where a reading puts a surface: a target's point, or for a range reading a
    3 × 3 grid of directions over the sensor's pyramid at that range (the surface may be
    anywhere on that patch: it is within ``ρ = r·angle`` of a sample, 9 × 5 samples per
    pyramid). The rows' cone around a point is widened by the angle its ``ρ`` subtends;
    its distance is the sample's (the patch's surface is at that range from where it was
    read). Points are world-frame, so they move with the drone's own motion.

    While a point lies inside some sensor's view, a fresh reading of that sensor beyond
    it (by more than ``tolerance``) counts against it and one at its distance sees it
    again; ``clear_scans`` readings beyond it in a row drop it. Points are forgotten
    ``ttl`` after they were last seen. :meth:`blind_points` returns the nearest points
    that lie in no sensor's view: :class:`~safefly.filter.core.SafetyFilter` keeps the
    stopping path clear of them like of a target.

    Parameters
    ----------
    normals : ndarray, shape (n, 4, 3)
        Outward face normals of each sensor's pyramid (body frame).
    grids : ndarray, shape (n, 9, 3)
        Unit sample directions over each pyramid (body frame).
    angles : ndarray, shape (n,)
        Angular half-size of a range sample's cell [rad].
    config : PointMemoryConfig, optional
    """

    def __init__(
        self,
        normals: np.ndarray,
        grids: np.ndarray,
        angles: np.ndarray,
        config: PointMemoryConfig | None = None,
    ) -> None:
        self.config = PointMemoryConfig() if config is None else config
        self._normals = np.asarray(normals, dtype=float)
        self._grids = np.asarray(grids, dtype=float)
        self._angles = np.asarray(angles, dtype=float)
        self.reset()

    def reset(self) -> None:
        """Forget every point."""
        self._q = np.zeros((0, 3))
        self._t = np.zeros(0)
        self._ang = np.zeros(0)  # radius ρ of each point's ball [m]
        self._clear = np.zeros(0, dtype=np.int64)
        self._last_t = -math.inf

    @property
    def size(self) -> int:
        """Points remembered."""
        return len(self._q)

    def update(
        self,
        t: float,
        ranges: np.ndarray,
        usable: np.ndarray,
        max_range: np.ndarray,
        position: np.ndarray,
        rotation: np.ndarray,
        targets: tuple[np.ndarray, ...] = (),
        target_angle: float = 0.0,
    ) -> None:
        """Age, clear and add points for one scan.

        Parameters
        ----------
        t : float
            Scan time [s].
        ranges : ndarray, shape (n,)
            The sensors' readings [m] (``inf`` nothing seen).
        usable : ndarray of bool, shape (n,)
            Fresh, healthy readings (others neither add nor clear).
        max_range : ndarray, shape (n,)
            The sensors' ranges [m].
        position : ndarray, shape (3,)
            Drone centre, world frame [m].
        rotation : ndarray, shape (3, 3)
            Body-to-world rotation.
        targets : tuple of ndarray (k, 4)
            ``targets`` mode: per sensor ``[range, ux, uy, uz]`` (body frame); these give
            the points instead of the range samples.
        target_angle : float
            Angular uncertainty of a target's bearing [rad].
        """
        cfg = self.config
        if t < self._last_t:
            self.reset()
        self._last_t = t
        p = np.asarray(position, dtype=float)
        R = np.asarray(rotation, dtype=float)
        r = np.where(usable, ranges, np.nan)
        if len(self._q):
            rel = self._q - p
            dist = np.sqrt((rel * rel).sum(axis=1))
            body = rel @ R  # body-frame vectors to the points
            inside = (np.einsum("sfc,pc->psf", self._normals, body) <= 0.0).all(axis=2)  # (P, n)
            fin = np.where(np.isfinite(r), r, max_range)[None, :]
            look = (
                inside
                & np.isfinite(np.where(usable, 1.0, np.nan))[None, :]
                & (dist[:, None] <= max_range[None, :])
            )
            beyond = (look & (fin > dist[:, None] + cfg.tolerance)).any(axis=1)
            seen = (look & (np.abs(fin - dist[:, None]) <= cfg.tolerance)).any(axis=1)
            self._clear = np.where(seen, 0, np.where(beyond, self._clear + 1, self._clear))
            self._t = np.where(seen, t, self._t)
            keep = (self._clear < cfg.clear_scans) & (t - self._t <= cfg.ttl)
            self._q, self._t = self._q[keep], self._t[keep]
            self._ang, self._clear = self._ang[keep], self._clear[keep]
        new_q, new_a = [], []
        for i in np.flatnonzero(usable & np.isfinite(r) & (r < max_range)):
            if targets and len(targets[i]):
                tg = np.asarray(targets[i], dtype=float)
                u = tg[:, 1:] / np.linalg.norm(tg[:, 1:], axis=1, keepdims=True)
                new_q.append(p + (tg[:, :1] * u) @ R.T)
                new_a.append(tg[:, 0] * math.sin(target_angle))
            elif not targets:
                new_q.append(p + r[i] * (self._grids[i] @ R.T))
                new_a.append(np.full(len(self._grids[i]), r[i] * self._angles[i]))
        if new_q:
            self._add(np.concatenate(new_q), np.concatenate(new_a), t)

    def _add(self, q: np.ndarray, ang: np.ndarray, t: float) -> None:
        cfg = self.config
        allq = np.concatenate([q, self._q])  # new first: np.unique keeps the first
        alla = np.concatenate([ang, self._ang])
        allt = np.concatenate([np.full(len(q), t), self._t])
        allc = np.concatenate([np.zeros(len(q), dtype=np.int64), self._clear])
        keys = np.floor(allq / cfg.voxel).astype(np.int64)
        _, first = np.unique(keys, axis=0, return_index=True)
        first = np.sort(first)[: cfg.max_points]
        self._q, self._ang, self._t, self._clear = (
            allq[first],
            alla[first],
            allt[first],
            allc[first],
        )

    def blind_points(
        self, position: np.ndarray, rotation: np.ndarray, k: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ``k`` nearest points in no sensor's view.

        Returns
        -------
        dist : ndarray, shape (m,)
            Their distances ``|q − p|`` [m], m <= k.
        dirs : ndarray, shape (m, 3)
            Unit directions to the centres, world frame.
        angle : ndarray, shape (m,)
            Half-angle the ball subtends, ``asin(ρ / |q − p|)`` [rad].
        """
        if not len(self._q):
            return np.zeros(0), np.zeros((0, 3)), np.zeros(0)
        rel = self._q - np.asarray(position, dtype=float)
        dist = np.sqrt((rel * rel).sum(axis=1))
        body = rel @ np.asarray(rotation, dtype=float)
        seen = (np.einsum("sfc,pc->psf", self._normals, body) <= 0.0).all(axis=2).any(axis=1)
        idx = np.flatnonzero(~seen & (dist > 1e-9))
        near = dist
        if len(idx) > k:
            idx = idx[np.argpartition(near[idx], k - 1)[:k]]
        angle = np.arcsin(np.minimum(self._ang[idx] / dist[idx], 1.0))
        return near[idx], rel[idx] / dist[idx, None], angle
