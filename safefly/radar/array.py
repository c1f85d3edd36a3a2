"""The radar array: exact sector geometry against the world, then faults, then a RadarScan."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from safefly.errors import ConfigError, InputError
from safefly.radar.config import RadarConfig, RadarFaults, sensor_specs
from safefly.radar.faults import EMPTY_TARGETS, SensorFrames, corrupt
from safefly.radar.geometry import (
    box_ranges,
    build_pyramids,
    cylinder_ranges,
    halfspace_ranges,
    k_smallest,
    segment_ranges,
    sensor_axes,
)
from safefly.radar.scan import RadarScan
from safefly.world.world import World

# Tank walls as half-spaces n·x >= h: x = 0, y = 0, z = 0, then x = Lx, y = Ly, z = Lz.
_WALL_NORMALS = np.vstack([-np.eye(3), np.eye(3)])
_WALL_NORMALS.setflags(write=False)


class RadarArray:
    """A ring of radar sectors (plus optional up/down sensors) looking at a :class:`World`.

    Parameters
    ----------
    config : RadarConfig
        Geometry and output level.
    faults : RadarFaults
        Noise and fault models (``RadarFaults()`` for a perfect sensor).
    world : World
        What the radar sees (the full world, including unknown obstacles).

    Notes
    -----
    The array owns one seeded ``numpy.random.Generator`` (``faults.seed``) and
    the frozen readings of stale sensors; :meth:`reset` restores both.
    """

    def __init__(self, config: RadarConfig, faults: RadarFaults, world: World) -> None:
        if not isinstance(config, RadarConfig):
            raise ConfigError(f"config must be a RadarConfig, got {type(config).__name__}")
        if not isinstance(faults, RadarFaults):
            raise ConfigError(f"faults must be a RadarFaults, got {type(faults).__name__}")
        if not isinstance(world, World):
            raise ConfigError(f"world must be a World, got {type(world).__name__}")
        self.config = config
        self.faults = faults
        self.world = world
        self.sensors = sensor_specs(config)
        faults.check(len(self.sensors))
        self._pyramids = build_pyramids(self.sensors)
        axes = [sensor_axes(s.boresight) for s in self.sensors]
        self._frames = SensorFrames(
            boresight=np.array([s.boresight for s in self.sensors]),
            width_axis=np.array([a[0] for a in axes]),
            height_axis=np.array([a[1] for a in axes]),
            tan_width=np.tan([s.half_width for s in self.sensors]),
            tan_height=np.tan([s.half_height for s in self.sensors]),
            max_range=config.max_range,
        )
        n = len(self.sensors)
        self._dead = np.zeros(n, dtype=bool)
        self._dead[list(faults.dead)] = True
        self._stale = np.zeros(n, dtype=bool)
        self._stale[list(faults.stale)] = True
        self._stale_list = np.flatnonzero(self._stale).tolist()
        self._dead_list = np.flatnonzero(self._dead).tolist()
        self._healthy = ~self._dead
        self._healthy.setflags(write=False)
        pk = world.packed
        counts = np.cumsum([6, len(pk.cyl_index), len(pk.seg_index), len(pk.box_index)])
        self._n_rows = int(counts[-1])
        self._tank = tuple(float(v) for v in pk.tank_size)
        self._hull = _bounding_capsules(world)
        self._kinds = (
            ("cyl", int(counts[0]), int(counts[1])),
            ("seg", int(counts[1]), int(counts[2])),
            ("box", int(counts[2]), int(counts[3])),
        )
        self.reset()

    def reset(self) -> None:
        """Re-seed the generator and forget frozen (stale) readings."""
        self._rng = np.random.default_rng(self.faults.seed)
        self._frozen: dict[int, tuple[float, bool, float, np.ndarray]] = {}
        n = len(self.sensors)
        self._burst_left = np.zeros(n, dtype=np.int64)
        self._drop_until = np.full(n, -np.inf)
        self._delivered: dict[int, tuple[float, bool, float, np.ndarray]] = {}

    # ------------------------------------------------------------------ geometry

    def true_hits(
        self, position: np.ndarray, rotation: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Exact per-primitive ranges of every sensor, before faults.

        Parameters
        ----------
        position : ndarray, shape (3,)
            Drone centre, world frame [m].
        rotation : ndarray, shape (3, 3)
            Body-to-world rotation.

        Returns
        -------
        dist : ndarray, shape (6 + n_obstacles, S)
            Range [m] from the centre to each primitive inside each sensor's
            pyramid (rows: the six tank walls x=0, y=0, z=0, x=Lx, y=Ly, z=Lz,
            then cylinders, segments, boxes); ``inf`` if none within ``max_range``.
        points : ndarray, shape (6 + n_obstacles, S, 3)
            The nearest points, world orientation, relative to ``position`` [m].
        """
        p, rot = self._checked_pose(position, rotation)
        dist, points = self._hits(p, rot, per_primitive=True)
        assert points is not None
        return dist, points

    @staticmethod
    def _checked_pose(position: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``position`` (3,) and ``rotation`` (3, 3) as finite float arrays, else InputError."""
        p = np.asarray(position, dtype=float)
        rot = np.asarray(rotation, dtype=float)
        if p.shape != (3,) or not math.isfinite(p[0] + p[1] + p[2]):
            raise InputError(f"position must be a finite array of shape (3,), got {p!r}")
        if rot.shape != (3, 3) or not math.isfinite(float(rot.sum())):
            raise InputError(f"rotation must be a finite (3, 3) array, got shape {rot.shape}")
        return p, rot

    def _hits(
        self, p: np.ndarray, rot: np.ndarray, per_primitive: bool, nearest: int = 0
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Exact ranges: per primitive (see :meth:`true_hits`) or only the per-sensor minimum.

        With ``per_primitive=False`` it returns the nearest range per sensor
        (S,) and no points; primitives that cannot beat the range found so far
        for a sensor are skipped (the minimum stays exact). With
        ``per_primitive=True`` and ``nearest = k > 0``, (primitive, sensor)
        pairs that cannot be among the sensor's k nearest are skipped: the k
        smallest entries of each column, their points and their order under a
        stable sort are those of the full table; other entries may be ``inf``
        or larger than the exact range.
        """
        cones = self._pyramids.rotated(rot)
        rmax = self.config.max_range
        n_s = len(self.sensors)
        if per_primitive:
            dist = np.full((self._n_rows, n_s), np.inf)
            points: np.ndarray | None = np.zeros((self._n_rows, n_s, 3))
        else:
            best = np.full(n_s, np.inf)
            points = None
        filled = 0  # rows put so far

        def put(rows: np.ndarray, result: tuple[np.ndarray, np.ndarray | None]) -> None:
            nonlocal best, filled
            if per_primitive:
                dist[rows], points[rows] = result  # type: ignore[index]
            else:
                best = np.minimum(best, result[0].min(axis=0))
            filled += len(rows)

        def bound(first: int, m: int) -> np.ndarray | None:
            """Bound for ``m`` rows from row ``first`` on: running minimum, k nearest or None."""
            if not per_primitive:
                return best
            if nearest == 0 or filled + m <= nearest:
                return None  # no pruning asked, or at most k primitives: none can be pruned
            prior = dist[:first]  # every row put so far (the others are inf)
            if first < nearest:
                prior = np.concatenate([prior, np.full((nearest - first, n_s), np.inf)])
            return k_smallest(prior, nearest)

        # Only primitives whose nearest point is within range can be seen at all.
        px, py, pz = p.tolist()
        lx, ly, lz = self._tank
        h = [px, py, pz, lx - px, ly - py, lz - pz]
        near = [i for i in range(6) if h[i] <= rmax]
        if near:
            put(
                np.array(near),
                halfspace_ranges(
                    _WALL_NORMALS[near],
                    np.array([h[i] for i in near]),
                    cones,
                    with_points=per_primitive,
                ),
            )
        for ranges_of, first, rows, args in self._near_primitives(p):
            res = ranges_of(
                *args,
                cones,
                rmax,
                with_points=per_primitive,
                bound=bound(first, len(rows)),
            )
            put(rows, res)
        if per_primitive:
            return np.where(dist <= rmax, dist, np.inf), points
        return np.where(best <= rmax, best, np.inf), None

    def _near_primitives(self, p: np.ndarray) -> list[tuple[Any, int, np.ndarray, tuple]]:
        """Per primitive type with something within range of ``p`` (3,) [m]: its range
        function, its first row, the rows of the near primitives and their apex-centred
        parameters. Bounding capsules cull all primitives in one pass (a superset:
        the range functions test exactly)."""
        h0, hd, inv, hr = self._hull
        if not len(h0):
            return []
        rel = p - h0
        tau = np.minimum(np.maximum((rel * hd).sum(axis=1) * inv, 0.0), 1.0)
        off = rel - tau[:, None] * hd
        near = np.flatnonzero((off * off).sum(axis=1) <= (self.config.max_range + hr) ** 2)
        pk = self.world.packed
        out: list[tuple[Any, int, np.ndarray, tuple]] = []
        for kind, first, stop in self._kinds:
            i = near[(near >= first - 6) & (near < stop - 6)] - (first - 6)
            if not len(i):
                continue
            if kind == "cyl":
                fn, args = (
                    cylinder_ranges,
                    (pk.cyl_center[i] - p[:2], pk.cyl_radius[i], pk.cyl_z[i] - p[2]),
                )
            elif kind == "seg":
                fn, args = segment_ranges, (pk.seg_a[i] - p, pk.seg_b[i] - p, pk.seg_radius[i])
            else:
                fn, args = box_ranges, (pk.box_min[i] - p, pk.box_max[i] - p)
            out.append((fn, first, first + i, args))
        return out

    # ------------------------------------------------------------------ scan

    def scan(self, t: float, position: np.ndarray, rotation: np.ndarray) -> RadarScan:
        """One scan of the whole array at time ``t`` [s].

        Parameters
        ----------
        t : float
            Time [s].
        position : ndarray, shape (3,)
            Drone centre, world frame [m].
        rotation : ndarray, shape (3, 3)
            Body-to-world rotation.

        Returns
        -------
        RadarScan
            Every field filled for the configured output level.
        """
        try:
            t = float(t)
        except (TypeError, ValueError) as exc:
            raise InputError(f"t must be a number, got {t!r}") from exc
        if not np.isfinite(t):
            raise InputError(f"t must be finite, got {t}")
        p, rot = self._checked_pose(position, rotation)
        mode = self.config.mode
        targets: list[np.ndarray] | None = None
        if mode == "targets":
            ranges, targets = self._exact_targets(p, rot, prune=True)
        else:
            ranges = self._hits(p, rot, per_primitive=False)[0]
        ranges, targets = corrupt(ranges, targets, self.faults, self._frames, self._rng)
        n = len(self.sensors)
        self._bursts(ranges, targets)
        detected = np.isfinite(ranges)
        stamps = np.full(n, t)
        tgt = targets if targets is not None else [EMPTY_TARGETS] * n
        self._dropouts(t, stamps, detected, ranges, tgt)
        for i in self._stale_list:
            if t < self.faults.stale_after or i not in self._frozen:
                self._frozen[i] = (t, bool(detected[i]), float(ranges[i]), tgt[i])
            stamps[i], detected[i], ranges[i], frozen_t = self._frozen[i]
            if targets is not None:
                targets[i] = frozen_t
        if self._dead_list:
            detected[self._dead] = False
            ranges[self._dead] = np.nan
            if targets is not None:
                for i in self._dead_list:
                    targets[i] = EMPTY_TARGETS
        if mode == "boolean":
            ranges = np.full(n, np.nan)
        ranges.setflags(write=False)
        detected.setflags(write=False)
        stamps.setflags(write=False)
        return RadarScan(
            t=t,
            mode=mode,
            sensors=self.sensors,
            rotation=rot.copy(),
            detected=detected,
            ranges=ranges,
            stamps=stamps,
            healthy=self._healthy,
            targets=tuple(targets) if targets is not None else (),
        )

    def _bursts(self, ranges: np.ndarray, targets: list[np.ndarray] | None) -> None:
        """Miss bursts: a sensor in a burst reports nothing for ``burst_len`` scans."""
        f = self.faults
        if f.p_burst <= 0.0:
            return
        left = self._burst_left
        start = (left == 0) & (self._rng.random(len(left)) < f.p_burst)
        left[start] = f.burst_len
        on = left > 0
        ranges[on] = np.inf
        if targets is not None:
            for i in np.flatnonzero(on):
                targets[i] = EMPTY_TARGETS
        left[on] -= 1

    def _dropouts(
        self,
        t: float,
        stamps: np.ndarray,
        detected: np.ndarray,
        ranges: np.ndarray,
        targets: list[np.ndarray],
    ) -> None:
        """Dropouts: no new frame for ``dropout_s``; the last delivered one is repeated."""
        f = self.faults
        if f.p_dropout <= 0.0:
            return
        n = len(stamps)
        if self._rng.random() < f.p_dropout:
            idle = self._drop_until < t
            if f.dropout_all and idle.all():
                self._drop_until[:] = t + f.dropout_s
            elif not f.dropout_all:
                i = int(self._rng.integers(n))
                if idle[i]:
                    self._drop_until[i] = t + f.dropout_s
        for i in range(n):
            if t < self._drop_until[i] and i in self._delivered:
                stamps[i], detected[i], ranges[i], targets[i] = self._delivered[i]
            else:
                self._delivered[i] = (t, bool(detected[i]), float(ranges[i]), targets[i])

    def true_targets(
        self, position: np.ndarray, rotation: np.ndarray, *, prune: bool = True
    ) -> tuple[np.ndarray, list[np.ndarray]]:
        """Exact ``targets`` output of every sensor, before faults.

        Parameters
        ----------
        position : ndarray, shape (3,)
            Drone centre, world frame [m].
        rotation : ndarray, shape (3, 3)
            Body-to-world rotation.
        prune : bool
            Skip (primitive, sensor) pairs that cannot be among a sensor's
            ``max_targets`` nearest (what :meth:`scan` does). ``False``: the
            straightforward computation, every pair in full (a reference).

        Returns
        -------
        ranges : ndarray, shape (S,)
            Nearest range per sensor [m] (``inf``: nothing within range).
        targets : list of ndarray, each shape (n_i, 4)
            Per sensor up to ``max_targets`` rows ``[range, u_body]``, nearest
            first (ties in primitive order: walls, cylinders, segments, boxes).
        """
        p, rot = self._checked_pose(position, rotation)
        return self._exact_targets(p, rot, prune=prune)

    def _exact_targets(
        self, p: np.ndarray, rot: np.ndarray, prune: bool
    ) -> tuple[np.ndarray, list[np.ndarray]]:
        """:meth:`true_targets` for a checked pose."""
        k = min(self.config.max_targets, self._n_rows) if prune else 0
        dist, points = self._hits(p, rot, per_primitive=True, nearest=k)
        assert points is not None
        return dist.min(axis=0), self._targets(dist, points, rot)

    def _targets(self, dist: np.ndarray, points: np.ndarray, rot: np.ndarray) -> list[np.ndarray]:
        """Per sensor up to ``max_targets`` detections ``[range, u_body]``, nearest first."""
        k_max = min(self.config.max_targets, len(dist))
        n_s = dist.shape[1]
        order = np.argsort(dist, axis=0, kind="stable")[:k_max]  # (k, S)
        cols = np.arange(n_s)
        table = np.empty((n_s, k_max, 4))
        table[:, :, 0] = dist[order, cols].T
        pts = points[order, cols] @ rot  # (k, S, 3), world -> body (row vectors)
        norm = np.sqrt((pts * pts).sum(axis=2))[..., None]
        tiny = norm <= 1e-12
        table[:, :, 1:] = np.where(
            tiny, self._frames.boresight[None], pts / np.where(tiny, 1.0, norm)
        ).transpose(1, 0, 2)
        # inf sorts last, so the finite detections of each sensor are a prefix.
        counts = np.isfinite(table[:, :, 0]).sum(axis=1).tolist()
        return [table[i, :c].copy() for i, c in enumerate(counts)]


def _bounding_capsules(world: World) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A capsule containing each primitive: cylinders, then segments, then boxes.

    Cylinders: their axis with their radius; segments: themselves; boxes: the
    segment through the centre along the longest edge, with the half-diagonal of
    the cross-section as radius. Returns the axis starts (n, 3), axis vectors
    (n, 3), ``1 / |axis|²`` (n,) (0 for a point) and radii (n,) [m].
    """
    pk = world.packed
    mc = len(pk.cyl_index)
    cyl_a = np.column_stack([pk.cyl_center, pk.cyl_z[:, 0]]) if mc else np.zeros((0, 3))
    cyl_d = np.column_stack([np.zeros((mc, 2)), pk.cyl_z[:, 1] - pk.cyl_z[:, 0]])
    size = pk.box_max - pk.box_min
    long = np.argmax(size, axis=1) if len(size) else np.zeros(0, dtype=int)
    along = np.eye(3)[long] * size
    box_a = pk.box_min + 0.5 * (size - along)
    box_r = 0.5 * np.sqrt((size * size).sum(axis=1) - (along * along).sum(axis=1))
    start = np.concatenate([cyl_a, pk.seg_a, box_a])
    axis = np.concatenate([cyl_d, pk.seg_b - pk.seg_a, along])
    dd = (axis * axis).sum(axis=1)
    inv = np.where(dd > 0.0, 1.0 / np.where(dd > 0.0, dd, 1.0), 0.0)
    radius = np.concatenate([pk.cyl_radius, pk.seg_radius, box_r])
    return start, axis, inv, radius
