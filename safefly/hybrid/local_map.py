"""A decaying local map of what the radar sees and the known map does not explain.

Each scan is compared with the known map (the drawing: tank and ``known = true``
obstacles). What the drawing lacks goes into the map as world-frame points:

* ``targets`` mode: one point per detection that does not lie on a known surface (its
  known-map distance exceeds ``tolerance + angle_slope·range``, the slope covering the
  bearing noise), at its range along its bearing. A per-sector test is not enough here: a
  mapped wall nearer in the same sector must not hide an unmapped valve behind it. Such a
  point is a measurement and counts at once;
* ``range`` mode: a reading shorter than the known-map prediction (computed exactly with
  :meth:`safefly.radar.RadarArray.true_hits`) by more than ``tolerance`` has an unknown
  bearing inside its sector, so it becomes an arc of ``arc_points`` points across the
  sector's azimuth at the measured range (the surface is somewhere on it). Arcs are added
  at keyframes (the drone moved, turned or waited since the last one); arc points in space
  a recent keyframe saw empty are dropped, and an arc cell counts as an obstacle point
  (:meth:`LocalMap.points`) only once ``range_confirm`` keyframes' arcs put a point in it:
  a moving drone's arcs cross where the surface is;
* ``boolean`` mode has no range and adds nothing.

Points are kept on a voxel grid (one per cell, the newest wins), carved away when a newer
scan sees through them, and forgotten ``ttl`` seconds after they were last seen.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from safefly.errors import ConfigError, InputError
from safefly.jit import jit, kernel_array
from safefly.radar.geometry import build_pyramids
from safefly.radar.scan import RadarScan, SensorSpec
from safefly.validation import check_numbers

_ANGLE_BAND = 0.02  # a point carves only this far [rad] inside a pyramid face
_FRESH = 0.3  # a reading older than this [s] is no evidence of free space
_KEY_OFFSET = 1 << 20  # cell indices are shifted by this to pack (i, j, k) in one int64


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
    keyframes : int
        Range-mode scans kept as free-space evidence against new arcs (≥ 0).
    keyframe_step : float
        A range scan becomes a keyframe when the drone moved this far since the last [m].
    keyframe_turn : float
        ... or turned its heading by this much [rad].
    keyframe_period : float
        ... or this long passed [s]. Range arcs are added at keyframes only.
    range_confirm : int
        A range-mode arc cell is an obstacle point (:meth:`LocalMap.points`) once this
        many keyframes' arcs put a point in it (≥ 1; a moving drone's arcs cross where the
        surface is; 1 keeps every arc). Targets count as confirmed at once.
    """

    cell: float = 0.25
    ttl: float = 30.0
    tolerance: float = 0.3
    arc_points: int = 5
    angle_slope: float = 0.1
    keyframes: int = 64
    keyframe_step: float = 0.25
    keyframe_turn: float = 0.15
    keyframe_period: float = 1.0
    range_confirm: int = 2

    def __post_init__(self) -> None:
        if not (isinstance(self.angle_slope, int | float) and 0 <= self.angle_slope < 1):
            raise ConfigError(f"local_map.angle_slope must be in [0, 1), got {self.angle_slope!r}")
        positive = ("cell", "ttl", "tolerance", "keyframe_step", "keyframe_turn")
        positive += ("keyframe_period",)
        check_numbers(self, "local_map", positive=positive)
        if isinstance(self.keyframes, bool) or not isinstance(self.keyframes, int):
            raise ConfigError(f"local_map.keyframes must be an integer, got {self.keyframes!r}")
        if not 0 <= self.keyframes <= 4096:
            raise ConfigError(f"local_map.keyframes must be in [0, 4096], got {self.keyframes}")
        rc = self.range_confirm
        if isinstance(rc, bool) or not isinstance(rc, int) or not 1 <= rc <= 64:
            raise ConfigError(f"local_map.range_confirm must be an integer in [1, 64], got {rc!r}")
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

    Notes
    -----
    The store is three parallel arrays (cell keys, points, stamps) rather than a dict, so
    adding, carving and expiring are a few vectorised numpy passes per scan.
    """

    def __init__(
        self, predictor: object, known_world: object, config: LocalMapConfig | None = None
    ) -> None:
        self.predictor = predictor
        self.known_world = known_world
        self.config = config or LocalMapConfig()
        self._size = np.asarray(getattr(known_world, "tank").size, dtype=float)  # noqa: B009
        self._n_known = len(getattr(known_world, "obstacles"))  # noqa: B009
        self._arc_cache: dict[tuple[int, float], np.ndarray] = {}
        self._geom: _SensorGeometry | None = None
        self.predicted: np.ndarray | None = None
        """Known-map ranges (S,) predicted for the last scan given to :meth:`update` [m]."""
        self.reset()

    def reset(self) -> None:
        """Forget every point and every keyframe."""
        self._keys = np.zeros(0, dtype=np.int64)
        self._pts = np.zeros((0, 3))
        self._stamp = np.zeros(0)
        self._hits = np.zeros(0, dtype=np.int64)
        self._kf_pos = np.zeros((0, 3))
        self._kf_rot = np.zeros((0, 3, 3))
        self._kf_seen = np.zeros((0, 0))
        self._kf_t = np.zeros(0)
        self._live: np.ndarray | None = None
        self._last_scan: RadarScan | None = None
        self._last_unmapped: tuple[np.ndarray, ...] = ()

    def __len__(self) -> int:
        """Number of stored cells (confirmed or not)."""
        return int(self._keys.shape[0])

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
                edge = max(0.0, half_width - 2.0 * _ANGLE_BAND)  # just inside the faces
                az = az0 + np.linspace(-edge, edge, n)
                arc = np.stack([np.cos(az), np.sin(az), np.zeros(n)], axis=1)
            self._arc_cache[key] = arc
        return arc

    def _geometry(self, scan: RadarScan) -> _SensorGeometry:
        g = self._geom
        if g is None or g.sensors is not scan.sensors:
            g = self._geom = _SensorGeometry.of(scan.sensors)
        return g

    def update(self, scan: RadarScan, position: np.ndarray, bounds: bool = False) -> int:
        """Add the unexplained readings of one scan taken at ``position``.

        Parameters
        ----------
        scan : RadarScan
            The scan (its ``rotation`` is used).
        position : ndarray, shape (3,)
            Drone centre when the scan was taken, world frame [m].
        bounds : bool
            The ranges are lower bounds of the nearest surface (a ``boolean`` scan turned
            into ``range`` by the free-space memory): the surface may lie beyond the arc,
            so arcs from several poses need not cross at it, and each arc counts at once.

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
        if p.shape != (3,) or not all(map(math.isfinite, p.tolist())):
            raise InputError(f"LocalMap.update: position must be 3 finite numbers, got {p!r}")
        self._expire(scan.t)
        self._last_scan = None
        if scan.mode == "boolean":
            return 0
        rot = np.asarray(scan.rotation, dtype=float)
        by_target = scan.mode == "targets" and bool(scan.targets)
        if by_target:
            # targets are told apart one by one against the known surfaces; no prediction
            self.predicted = pred = None
        else:
            dist, _ = self.predictor.true_hits(p, rot)  # type: ignore[attr-defined]
            pred = np.asarray(dist, dtype=float).min(axis=0)
            self.predicted = pred
            if pred.shape[0] != scan.n:
                raise InputError(
                    f"LocalMap.update: scan has {scan.n} sensors, the predictor {pred.shape[0]}"
                )
        geom = self._geometry(scan)
        healthy = np.asarray(scan.healthy, dtype=bool)
        ranges = np.asarray(scan.ranges, dtype=float)
        seen = self._seen(scan, geom)
        new = np.zeros((0, 3))
        count = 0
        keyframe = False
        if by_target:
            sizes = [tg.shape[0] for tg in scan.targets]
            if sum(sizes):
                tg = np.concatenate([t for t in scan.targets if t.shape[0]])
                q = p + (tg[:, 1:4] @ rot.T) * tg[:, 0:1]
                flags = self.unmapped(q, tg[:, 0])
                self._last_unmapped = tuple(
                    flags[end - n : end]
                    for n, end in zip(sizes, itertools.accumulate(sizes), strict=True)
                )
                self._last_scan = scan
                sel = flags & np.repeat(healthy, sizes)
                count = int(sel.sum())
                new = q[sel]
        elif pred is not None:
            tol = self.config.tolerance
            unexplained = np.flatnonzero(healthy & np.isfinite(ranges) & (ranges < pred - tol))
            count = int(unexplained.size)
            keyframe = self._is_keyframe(scan.t, p, rot)
            if count and keyframe:
                arcs, owner = [], []
                for i, k in enumerate(unexplained):
                    s = scan.sensors[k]
                    arc = self._arc(int(k), s.boresight, s.half_width) @ rot.T
                    arcs.append(p + arc * ranges[k])
                    owner.append(np.full(arcs[-1].shape[0], i))
                new = self._plausible(np.vstack(arcs), np.concatenate(owner), geom)
        self._carve(p, rot, seen, geom)
        if scan.mode == "range" and keyframe:
            self._keyframe(scan.t, p, rot, seen)
        if new.shape[0]:
            confirmed = scan.mode != "range" or bounds
            self._add(new, scan.t, self.config.range_confirm if confirmed else 1)
        return count

    @staticmethod
    def _seen(scan: RadarScan, geom: _SensorGeometry) -> np.ndarray:
        """Range up to which each sensor saw free space (S,) [m]; ``-inf`` = no evidence."""
        out = np.empty(scan.n)
        _free_ranges(
            float(scan.t),
            kernel_array(scan.stamps),
            kernel_array(scan.ranges),
            kernel_array(scan.healthy, np.bool_),
            geom.max_range,
            out,
        )
        return out

    def _seen_through(
        self,
        q: np.ndarray,
        pos: np.ndarray,
        rot: np.ndarray,
        seen: np.ndarray,
        geom: _SensorGeometry,
        reach2: float = math.inf,
    ) -> np.ndarray:
        """Which points ``q`` (N, 3) some of the poses ``pos`` (K, 3), ``rot`` (K, 3, 3)
        saw as free space, given their free ranges ``seen`` (K, S); only points nearer
        than ``sqrt(reach2)`` [m] to a pose count. Shape (N,)."""
        return _seen_free(
            kernel_array(q),
            kernel_array(pos),
            kernel_array(rot),
            kernel_array(seen),
            geom.normals,
            _ANGLE_BAND,
            self.config.tolerance,
            reach2,
        )

    def _plausible(self, arcs: np.ndarray, owner: np.ndarray, geom: _SensorGeometry) -> np.ndarray:
        """The points of range-mode arcs (n, 3) that no keyframe saw as free space.

        ``owner`` (n,) numbers the reading each point belongs to. A reading all of whose
        points were seen free keeps them all (a contradiction: something moved or the
        reading is noise; keep the conservative guess).
        """
        kf = self._kf_pos
        if kf.shape[0] == 0:
            return arcs
        reach = float(geom.max_range.max()) + self.config.tolerance
        near = np.sum((kf[:, None, :] - arcs[None, :, :]) ** 2, axis=2).min(axis=1) < reach**2
        if not np.any(near):
            return arcs
        rejected = self._seen_through(arcs, kf[near], self._kf_rot[near], self._kf_seen[near], geom)
        all_rejected = np.bincount(owner, ~rejected) == 0
        keep = ~rejected | all_rejected[owner]
        return arcs[keep]

    def _is_keyframe(self, t: float, p: np.ndarray, rot: np.ndarray) -> bool:
        """Whether a range scan at this pose adds evidence: the first, or the drone moved
        ``keyframe_step``, turned ``keyframe_turn`` or waited ``keyframe_period`` since the
        last keyframe."""
        cfg = self.config
        if self._kf_pos.shape[0] == 0:
            return True
        dx, dy, dz = (p - self._kf_pos[-1]).tolist()
        moved = math.sqrt(dx * dx + dy * dy + dz * dz)  # np.linalg.norm's sum, in order
        (a, b, c), (ka, kb, kc) = rot[:, 0].tolist(), self._kf_rot[-1][:, 0].tolist()
        turned = math.acos(min(max(a * ka + b * kb + c * kc, -1.0), 1.0))
        waited = float(t) - float(self._kf_t[-1])
        return bool(
            moved >= cfg.keyframe_step
            or turned >= cfg.keyframe_turn
            or waited >= cfg.keyframe_period
            or waited < 0.0
        )

    def _keyframe(self, t: float, p: np.ndarray, rot: np.ndarray, seen: np.ndarray) -> None:
        """Keep this scan's free space as a keyframe (the scan passed :meth:`_is_keyframe`)."""
        cfg = self.config
        if self._kf_seen.shape[1] != seen.shape[0]:
            self._kf_pos = np.zeros((0, 3))
            self._kf_rot = np.zeros((0, 3, 3))
            self._kf_seen = np.zeros((0, seen.shape[0]))
            self._kf_t = np.zeros(0)
        keep = slice(-(cfg.keyframes - 1), None) if cfg.keyframes > 1 else slice(0, 0)
        self._kf_pos = np.vstack([self._kf_pos[keep], p])
        self._kf_rot = np.concatenate([self._kf_rot[keep], rot[None]])
        self._kf_seen = np.vstack([self._kf_seen[keep], seen])
        self._kf_t = np.append(self._kf_t[keep], float(t))

    def _carve(
        self, p: np.ndarray, rot: np.ndarray, seen: np.ndarray, geom: _SensorGeometry
    ) -> None:
        """Drop stored points that this scan sees through (free space up to its range)."""
        if not self._keys.shape[0]:
            return
        reach = max(seen.tolist(), default=-math.inf)
        if reach <= self.config.tolerance:
            return
        drop = self._seen_through(self._pts, p[None], rot[None], seen[None], geom, reach * reach)
        if drop.any():
            self._filter(~drop)

    def unmapped(self, points: np.ndarray, ranges: np.ndarray) -> np.ndarray:
        """Which target points (k, 3) [m] seen at ``ranges`` (k,) [m] lie on no known surface.

        Returns
        -------
        ndarray of bool, shape (k,)
        """
        q = kernel_array(np.reshape(points, (-1, 3)))
        r = kernel_array(np.reshape(ranges, -1))
        if r.shape != q.shape[:1]:
            raise InputError(f"LocalMap.unmapped: {q.shape[0]} points but {r.shape[0]} ranges")
        if self._n_known and q.shape[0]:
            obst = kernel_array(self.known_world.obstacle_distances(q))  # type: ignore[attr-defined]
        else:
            obst = np.zeros((q.shape[0], 1))  # the tank column only, which is not used
        cfg = self.config
        return _unmapped(q, r, self._size, obst, cfg.tolerance, cfg.angle_slope)

    def unmapped_of(self, scan: RadarScan) -> tuple[np.ndarray, ...] | None:
        """Per-sensor unmapped flags of the targets of ``scan`` if it was the last one
        given to :meth:`update` (a tuple of bool arrays, one per sensor), else None."""
        return self._last_unmapped if scan is self._last_scan else None

    def _filter(self, keep: np.ndarray) -> None:
        self._keys = self._keys[keep]
        self._pts = self._pts[keep]
        self._stamp = self._stamp[keep]
        self._hits = self._hits[keep]
        self._live = None

    def _add(self, pts: np.ndarray, t: float, hits: int) -> None:
        """Store points (n, 3) stamped ``t``: one per cell, the newest wins; each cell's
        evidence count grows by ``hits``. The cell keys are kept sorted."""
        ijk = np.floor(pts / self.config.cell).astype(np.int64) + _KEY_OFFSET
        keys = (ijk[:, 0] << 42) | (ijk[:, 1] << 21) | ijk[:, 2]
        # within the batch the last point of a cell wins
        uniq, last = np.unique(keys[::-1], return_index=True)
        last = keys.shape[0] - 1 - last
        pos = np.searchsorted(self._keys, uniq)
        found = pos < self._keys.shape[0]
        found[found] = self._keys[pos[found]] == uniq[found]
        i = pos[found]
        self._pts[i] = pts[last[found]]
        self._stamp[i] = float(t)
        self._hits[i] += hits
        if not np.all(found):
            at = pos[~found]
            self._keys = np.insert(self._keys, at, uniq[~found])
            self._pts = np.insert(self._pts, at, pts[last[~found]], axis=0)
            self._stamp = np.insert(self._stamp, at, float(t))
            self._hits = np.insert(self._hits, at, hits)
        self._live = None

    def _expire(self, t: float) -> None:
        horizon = float(t) - self.config.ttl
        if self._stamp.shape[0] and self._stamp.min() < horizon:
            self._filter(self._stamp >= horizon)
        if self._kf_t.shape[0] and self._kf_t[0] < horizon:
            live = self._kf_t >= horizon
            self._kf_pos = self._kf_pos[live]
            self._kf_rot = self._kf_rot[live]
            self._kf_seen = self._kf_seen[live]
            self._kf_t = self._kf_t[live]

    def points(self) -> np.ndarray:
        """Live points, world frame [m], shape (k, 3) (read-only): every target, and the
        range-mode arc points of cells that ``range_confirm`` keyframes put there."""
        if self._live is None:
            live = self._pts[self._hits >= self.config.range_confirm]
            live.setflags(write=False)
            self._live = live
        return self._live

    def near(self, position: np.ndarray, radius: float) -> np.ndarray:
        """Live points within ``radius`` [m] of ``position`` (3,), shape (k, 3)."""
        pts = self.points()
        if pts.shape[0] == 0:
            return pts
        d2 = np.sum((pts - np.asarray(position, dtype=float)) ** 2, axis=1)
        return pts[d2 <= radius * radius]


@dataclass(frozen=True)
class _SensorGeometry:
    """A scan's array geometry: unit face normals of every sensor's pyramid, body frame.

    Attributes
    ----------
    sensors : tuple of SensorSpec
        The geometry these arrays were built from.
    normals : ndarray, shape (S, 4, 3)
        Outward unit normals; ``x`` is inside sensor ``s`` iff ``normals[s] @ x <= 0``.
    max_range : ndarray, shape (S,)
        Detection ranges [m].
    """

    sensors: tuple[SensorSpec, ...]
    normals: np.ndarray
    max_range: np.ndarray

    @classmethod
    def of(cls, sensors: tuple[SensorSpec, ...]) -> _SensorGeometry:
        return cls(
            sensors=sensors,
            normals=np.ascontiguousarray(build_pyramids(sensors).normals, dtype=float),
            max_range=np.array([float(s.max_range) for s in sensors]),
        )


def mask_known(scan: RadarScan, local_map: LocalMap, position: np.ndarray) -> RadarScan:
    """The scan with every reading the known map explains removed.

    ``targets`` mode: targets on a known surface (:meth:`LocalMap.unmapped` False) are
    dropped, and a sector reports the range of its nearest remaining target (``inf`` if
    none; the radar reports a sector's nearest target as its range, faults included).
    ``range`` mode: a sector whose range is not shorter than the known-map prediction
    (``local_map.predicted``, from the last :meth:`LocalMap.update`) by more than the
    tolerance sees nothing nearer than a mapped surface, which the global layer keeps its
    distance to: it is reported as seeing nothing. What is left is what the drawing
    lacks, for the radar safety filter.

    Parameters
    ----------
    scan : RadarScan
        The measured scan (the one last given to ``local_map.update``; in ``targets`` mode
        its per-target flags are reused, another scan is classified afresh).
    local_map : LocalMap
        Its known map, tolerances and (``range`` mode) ``predicted`` ranges are used.
    position : ndarray, shape (3,)
        Drone centre at scan time [m].

    Raises
    ------
    InputError
        ``range`` mode and ``local_map`` has no prediction for a scan of this many sensors.
    """
    if scan.mode == "boolean":
        return scan
    targets = scan.targets
    if scan.mode == "targets" and targets:
        p = np.asarray(position, dtype=float).reshape(3)
        rot = np.asarray(scan.rotation, dtype=float)
        flags = local_map.unmapped_of(scan)
        new_ranges = np.full(scan.n, np.inf)
        kept = []
        for k, tg in enumerate(targets):
            if tg.shape[0]:
                if flags is None:
                    q = p + (tg[:, 1:4] @ rot.T) * tg[:, 0:1]
                    sel = local_map.unmapped(q, tg[:, 0])
                else:
                    sel = flags[k]
                tg = tg[sel]
                if tg.shape[0]:
                    new_ranges[k] = float(tg[:, 0].min())
            kept.append(tg)
        targets = tuple(kept)
    else:
        pred = local_map.predicted
        if pred is None or pred.shape[0] != scan.n:
            raise InputError("mask_known: the local map has no prediction for this scan")
        ranges = np.asarray(scan.ranges, dtype=float)
        unknown = np.isfinite(ranges) & (ranges < pred - local_map.config.tolerance)
        new_ranges = np.where(unknown, ranges, np.inf)
    detected = np.asarray(scan.detected, dtype=bool) & np.isfinite(new_ranges)
    return dataclasses.replace(scan, ranges=new_ranges, detected=detected, targets=targets)


@jit
def _free_ranges(
    t: float,
    stamps: np.ndarray,
    ranges: np.ndarray,
    healthy: np.ndarray,
    max_range: np.ndarray,
    out: np.ndarray,
) -> None:
    """:meth:`LocalMap._seen`, compiled: per sensor the range [m] (at most ``max_range``)
    up to which a healthy sensor with a range and a reading at most :data:`_FRESH` old at
    scan time ``t`` [s] (``stamps`` [s]) saw free space, else ``-inf``; into ``out`` (S,)."""
    for i in range(out.shape[0]):
        r = ranges[i]
        fresh = t - stamps[i] <= _FRESH
        out[i] = min(r, max_range[i]) if healthy[i] and fresh and r == r else -np.inf


@jit
def _unmapped(
    q: np.ndarray,
    r: np.ndarray,
    size: np.ndarray,
    obst: np.ndarray,
    tol: float,
    slope: float,
) -> np.ndarray:
    """:meth:`LocalMap.unmapped`, compiled: whether each point ``q`` (k, 3) [m] seen at a
    finite range ``r`` (k,) [m] lies farther than ``tol + slope·r`` from the known map: the
    tank's faces (``size`` (3,) [m]; negative outside the tank, so beyond a wall counts as
    on it) and the known obstacles, ``obst[:, 1:]`` (k, 1 + n) [m] (column 0, the tank's
    own, is not used); a NaN distance is never farther. Shape (k,) bool."""
    k = q.shape[0]
    out = np.zeros(k, dtype=np.bool_)
    for i in range(k):
        d, nan = np.inf, False
        for c in range(3):
            lo, hi = q[i, c], size[c] - q[i, c]
            d = min(d, lo, hi)
            nan = nan or lo != lo or hi != hi
        for j in range(1, obst.shape[1]):
            d = min(d, obst[i, j])
            nan = nan or obst[i, j] != obst[i, j]
        out[i] = not nan and np.isfinite(r[i]) and d > tol + slope * r[i]
    return out


@jit
def _seen_free(
    q: np.ndarray,
    pos: np.ndarray,
    rot: np.ndarray,
    seen: np.ndarray,
    normals: np.ndarray,
    band: float,
    tol: float,
    reach2: float,
) -> np.ndarray:
    """:meth:`LocalMap._seen_through`, compiled: which points ``q`` (N, 3) [m] lie inside
    some sensor's pyramid of some pose (``pos`` (K, 3) [m], ``rot`` (K, 3, 3)), every face
    ``n·x <= −band·|x|`` (``normals`` (S, 4, 3), body frame; ``band`` [rad]), nearer than
    that sensor's free range ``seen`` (K, S) [m] less ``tol`` [m], and nearer than
    ``sqrt(reach2)`` [m] to the pose. Shape (N,) bool.

    The body-frame point is ``Σ_j (q − p)_j R_ji`` summed in index order and a face value
    ``x₀n₀ + x₂n₂ + x₁n₁``: numpy's einsum sums these products in that order for
    C-contiguous operands, so the answers are the same as the einsum formulation's.
    """
    n_pts, n_pose, n_sens = q.shape[0], pos.shape[0], normals.shape[0]
    out = np.zeros(n_pts, dtype=np.bool_)
    for i in range(n_pts):
        for k in range(n_pose):
            d0 = q[i, 0] - pos[k, 0]
            d1 = q[i, 1] - pos[k, 1]
            d2 = q[i, 2] - pos[k, 2]
            if not (d0 * d0 + d1 * d1) + d2 * d2 < reach2:
                continue
            x0 = (d0 * rot[k, 0, 0] + d1 * rot[k, 1, 0]) + d2 * rot[k, 2, 0]
            x1 = (d0 * rot[k, 0, 1] + d1 * rot[k, 1, 1]) + d2 * rot[k, 2, 1]
            x2 = (d0 * rot[k, 0, 2] + d1 * rot[k, 1, 2]) + d2 * rot[k, 2, 2]
            dist = np.sqrt((x0 * x0 + x1 * x1) + x2 * x2)
            limit = -band * dist
            for s in range(n_sens):
                if not dist < seen[k, s] - tol:
                    continue
                inside = True
                for f in range(4):
                    a = normals[s, f]
                    if not (x0 * a[0] + x2 * a[2]) + x1 * a[1] <= limit:
                        inside = False
                        break
                if inside:
                    out[i] = True
                    break
            if out[i]:
                break
    return out
