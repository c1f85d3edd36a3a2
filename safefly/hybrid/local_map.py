"""A decaying local map of what the radar sees and the known map does not explain.

Each scan is compared with the ranges the same radar *would* report in the known map
(the drawing: tank and ``known = true`` obstacles), computed exactly with
:meth:`safefly.radar.RadarArray.true_hits`. A reading shorter than the prediction by more
than ``tolerance`` is something the drawing lacks; its points go into the map in the world
frame:

* ``targets`` mode: one point per detection that does not lie on a known surface (its
  known-map distance exceeds ``tolerance + angle_slope·range``, the slope covering the
  bearing noise), at its range along its bearing. A per-sector prediction is not enough
  here: a mapped wall nearer in the same sector must not hide an unmapped valve behind it;
* ``range`` mode: the bearing inside the sector is unknown, so the reading becomes an arc
  of ``arc_points`` points across the sector's azimuth at the measured range (a
  conservative guess: the surface is somewhere on it);
* ``boolean`` mode has no range and adds nothing.

Points are kept on a voxel grid (one per cell, the newest wins) and forgotten ``ttl``
seconds after they were last seen.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from safefly.errors import ConfigError, InputError
from safefly.radar.scan import RadarScan
from safefly.validation import check_numbers


@dataclass(frozen=True)
class LocalMapConfig:
    """Parameters of :class:`LocalMap`.

    Attributes
    ----------
    cell : float
        Voxel edge of the point store [m].
    ttl : float
        A point not seen again for this long is dropped [s].
    tolerance : float
        A reading counts as unknown when shorter than the known-map prediction by more
        than this [m] (cover range noise: ≳ 3·noise_std).
    arc_points : int
        Points per range-mode reading, spread over the sector's azimuth (≥ 1).
    angle_slope : float
        Extra tolerance per metre of range for targets (bearing noise) [m/m].
    """

    cell: float = 0.25
    ttl: float = 30.0
    tolerance: float = 0.3
    arc_points: int = 5
    angle_slope: float = 0.1

    def __post_init__(self) -> None:
        if not (isinstance(self.angle_slope, int | float) and 0 <= self.angle_slope < 1):
            raise ConfigError(f"local_map.angle_slope must be in [0, 1), got {self.angle_slope!r}")
        check_numbers(self, "local_map", positive=("cell", "ttl", "tolerance"))
        if isinstance(self.arc_points, bool) or not isinstance(self.arc_points, int):
            raise ConfigError(f"local_map.arc_points must be an integer, got {self.arc_points!r}")
        if not 1 <= self.arc_points <= 31:
            raise ConfigError(f"local_map.arc_points must be in [1, 31], got {self.arc_points}")


class LocalMap:
    """World-frame points of unmapped obstacles, accumulated from radar scans.

    Parameters
    ----------
    predictor : object
        Anything with ``true_hits(position, rotation) -> (dist (P, S), points)``, normally a
        :class:`safefly.radar.RadarArray` over ``world.known_only()`` with perfect faults;
        ``S`` must equal the number of sensors in the scans.
    known_world : safefly.world.World
        The known map (``distance(points)``), to tell mapped from unmapped targets.
    config : LocalMapConfig, optional
        Parameters.
    """

    def __init__(
        self, predictor: object, known_world: object, config: LocalMapConfig | None = None
    ) -> None:
        self.predictor = predictor
        self.known_world = known_world
        self.config = config or LocalMapConfig()
        self._cells: dict[tuple[int, int, int], tuple[np.ndarray, float]] = {}
        self._cache: np.ndarray | None = None
        self._arc_cache: dict[tuple[int, float], np.ndarray] = {}
        self.predicted: np.ndarray | None = None
        """Known-map ranges (S,) predicted for the last scan given to :meth:`update` [m]."""

    def reset(self) -> None:
        """Forget every point."""
        self._cells.clear()
        self._cache = None

    def __len__(self) -> int:
        return len(self._cells)

    def _arc(self, k: int, boresight: np.ndarray, half_width: float) -> np.ndarray:
        """Body-frame unit directions (arc_points, 3) across sensor ``k``'s azimuth."""
        key = (k, float(half_width))
        arc = self._arc_cache.get(key)
        if arc is None:
            b = np.asarray(boresight, dtype=float)
            n = self.config.arc_points
            if abs(b[2]) > 0.9 or n == 1:
                arc = b.reshape(1, 3) / np.linalg.norm(b)
            else:
                az0 = math.atan2(b[1], b[0])
                az = az0 + np.linspace(-half_width, half_width, n)
                arc = np.stack([np.cos(az), np.sin(az), np.zeros(n)], axis=1)
            self._arc_cache[key] = arc
        return arc

    def update(self, scan: RadarScan, position: np.ndarray) -> int:
        """Add the unexplained readings of one scan taken at ``position``.

        Parameters
        ----------
        scan : RadarScan
            The scan (its ``rotation`` is used).
        position : ndarray, shape (3,)
            Drone centre when the scan was taken, world frame [m].

        Returns
        -------
        int
            Number of readings that were unexplained by the known map.

        Raises
        ------
        InputError
            Bad position, or a scan whose sensor count differs from the predictor's.
        """
        p = np.asarray(position, dtype=float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InputError(f"LocalMap.update: position must be 3 finite numbers, got {p!r}")
        self._expire(scan.t)
        if scan.mode == "boolean":
            return 0
        rot = np.asarray(scan.rotation, dtype=float)
        dist, _ = self.predictor.true_hits(p, rot)  # type: ignore[attr-defined]
        pred = np.asarray(dist, dtype=float).min(axis=0)
        self.predicted = pred
        if pred.shape[0] != scan.n:
            raise InputError(
                f"LocalMap.update: scan has {scan.n} sensors, the predictor {pred.shape[0]}"
            )
        tol = self.config.tolerance
        healthy = np.asarray(scan.healthy, dtype=bool)
        new: list[np.ndarray] = []
        count = 0
        if scan.mode == "targets" and scan.targets:
            for k, tg in enumerate(scan.targets):
                if not healthy[k] or tg.shape[0] == 0:
                    continue
                q = p + (tg[:, 1:4] @ rot.T) * tg[:, 0:1]
                sel = self.unmapped(q, tg[:, 0])
                if np.any(sel):
                    count += int(sel.sum())
                    new.append(q[sel])
        else:
            ranges = np.asarray(scan.ranges, dtype=float)
            for k in np.flatnonzero(healthy & np.isfinite(ranges) & (ranges < pred - tol)):
                s = scan.sensors[k]
                arc = self._arc(int(k), s.boresight, s.half_width)
                new.append(p + (arc @ rot.T) * ranges[k])
                count += 1
        if scan.mode in ("range", "targets"):
            self._carve(scan, p, rot)
        if new:
            self._add(np.vstack(new), scan.t)
        return count

    def _carve(self, scan: RadarScan, p: np.ndarray, rot: np.ndarray) -> None:
        """Drop stored points that this scan sees through (free space up to its range)."""
        if not self._cells:
            return
        keys = list(self._cells)
        pts = np.array([self._cells[k][0] for k in keys])
        rel = (pts - p) @ rot  # body frame
        dist = np.linalg.norm(rel, axis=1)
        ranges = np.asarray(scan.ranges, dtype=float)
        healthy = np.asarray(scan.healthy, dtype=bool)
        tol = self.config.tolerance
        drop = np.zeros(len(keys), dtype=bool)
        safe = np.maximum(dist, 1e-9)
        az = np.arctan2(rel[:, 1], rel[:, 0])
        el = np.arcsin(np.clip(rel[:, 2] / safe, -1.0, 1.0))
        fresh = scan.ages() <= 0.3
        for k, s in enumerate(scan.sensors):
            if not (healthy[k] and fresh[k]) or np.isnan(ranges[k]):
                continue
            seen = min(float(ranges[k]), float(s.max_range))
            b = np.asarray(s.boresight, dtype=float)
            if abs(b[2]) > 0.9:
                inside = (rel @ b) / safe >= math.cos(s.half_width)
            else:
                err = np.angle(np.exp(1j * (az - math.atan2(b[1], b[0]))))
                inside = (np.abs(err) <= s.half_width) & (np.abs(el) <= s.half_height)
            drop |= inside & (dist < seen - tol)
        if np.any(drop):
            for i in np.flatnonzero(drop):
                del self._cells[keys[i]]
            self._cache = None

    def unmapped(self, points: np.ndarray, ranges: np.ndarray) -> np.ndarray:
        """Which target points (k, 3) [m] seen at ``ranges`` (k,) [m] lie on no known surface.

        Returns
        -------
        ndarray of bool, shape (k,)
        """
        q = np.asarray(points, dtype=float).reshape(-1, 3)
        r = np.asarray(ranges, dtype=float).reshape(-1)
        d = np.asarray(self.known_world.distance(q), dtype=float)  # type: ignore[attr-defined]
        cfg = self.config
        return np.isfinite(r) & (d > cfg.tolerance + cfg.angle_slope * r)

    def _add(self, pts: np.ndarray, t: float) -> None:
        keys = np.floor(pts / self.config.cell).astype(np.int64)
        for key, q in zip(map(tuple, keys), pts, strict=True):
            self._cells[key] = (q, float(t))
        self._cache = None

    def _expire(self, t: float) -> None:
        horizon = float(t) - self.config.ttl
        old = [k for k, (_, ts) in self._cells.items() if ts < horizon]
        for k in old:
            del self._cells[k]
        if old:
            self._cache = None

    def points(self) -> np.ndarray:
        """All live points, world frame [m], shape (k, 3)."""
        if self._cache is None:
            if self._cells:
                self._cache = np.array([q for q, _ in self._cells.values()])
            else:
                self._cache = np.zeros((0, 3))
        return self._cache

    def near(self, position: np.ndarray, radius: float) -> np.ndarray:
        """Live points within ``radius`` [m] of ``position`` (3,), shape (k, 3)."""
        pts = self.points()
        if pts.shape[0] == 0:
            return pts
        d2 = np.sum((pts - np.asarray(position, dtype=float)) ** 2, axis=1)
        return pts[d2 <= radius * radius]


def mask_known(scan: RadarScan, local_map: LocalMap, position: np.ndarray) -> RadarScan:
    """The scan with every reading the known map explains removed.

    A sector whose range is not shorter than the known-map prediction
    (``local_map.predicted``, from the last :meth:`LocalMap.update`) by more than the
    tolerance sees nothing nearer than a mapped surface, which the global layer keeps its
    distance to: it is reported as seeing nothing. Targets on a known surface
    (:meth:`LocalMap.unmapped` False) are dropped; a sector keeps its range only if an
    unmapped target or an unexplained range remains (then its range is the nearest of
    those). What is left is what the drawing lacks, for the radar safety filter.

    Parameters
    ----------
    scan : RadarScan
        The measured scan (the one last given to ``local_map.update``).
    local_map : LocalMap
        Its ``predicted`` ranges, known map and tolerances are used.
    position : ndarray, shape (3,)
        Drone centre at scan time [m].

    Raises
    ------
    InputError
        ``local_map`` has no prediction for a scan of this many sensors.
    """
    pred = local_map.predicted
    if pred is None or pred.shape[0] != scan.n:
        raise InputError("mask_known: the local map has no prediction for this scan")
    if scan.mode == "boolean":
        return scan
    tol = local_map.config.tolerance
    ranges = np.asarray(scan.ranges, dtype=float)
    unknown = np.isfinite(ranges) & (ranges < pred - tol)
    new_ranges = np.where(unknown, ranges, np.inf)
    targets = scan.targets
    if scan.mode == "targets" and targets:
        p = np.asarray(position, dtype=float).reshape(3)
        rot = np.asarray(scan.rotation, dtype=float)
        kept = []
        for k, tg in enumerate(targets):
            if tg.shape[0]:
                q = p + (tg[:, 1:4] @ rot.T) * tg[:, 0:1]
                tg = tg[local_map.unmapped(q, tg[:, 0])]
                if tg.shape[0]:
                    new_ranges[k] = min(new_ranges[k], float(tg[:, 0].min()))
            kept.append(tg)
        targets = tuple(kept)
    detected = np.asarray(scan.detected, dtype=bool) & np.isfinite(new_ranges)
    return dataclasses.replace(scan, ranges=new_ranges, detected=detected, targets=targets)
