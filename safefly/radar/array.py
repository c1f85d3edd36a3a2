"""The radar array: exact sector geometry against the world, then faults, then a RadarScan."""

from __future__ import annotations

import math

import numpy as np

from safefly.errors import ConfigError, InputError
from safefly.jit import jit
from safefly.radar.config import RadarConfig, RadarFaults, sensor_specs
from safefly.radar.faults import EMPTY_TARGETS, SensorFrames, corrupt, split_targets
from safefly.radar.geometry.box import box_kernel
from safefly.radar.geometry.capsule import segment_kernel
from safefly.radar.geometry.cones import build_pyramids, sensor_axes
from safefly.radar.geometry.cylinder import cylinder_kernel
from safefly.radar.geometry.halfspace import halfspace_kernel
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
        self._n_rows = 6 + len(pk.cyl_index) + len(pk.seg_index) + len(pk.box_index)
        self._scene = (
            pk.tank_size,
            _bounding_capsules(world),
            (pk.cyl_center, pk.cyl_radius, pk.cyl_z),
            (pk.seg_a, pk.seg_b, pk.seg_radius),
            (pk.box_min, pk.box_max),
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
        or larger than the exact range. The work is one compiled call,
        :func:`_scene_hits`.
        """
        cones = self._pyramids.both @ rot.T  # (2, S, 4, 3): Pyramids.rotated's arrays
        dist, points, best = _scene_hits(
            p,
            cones[0],
            cones[1],
            self._pyramids.gram,
            self.config.max_range,
            per_primitive,
            nearest,
            _WALL_NORMALS,
            *self._scene,
        )
        return (dist, points) if per_primitive else (best, None)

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
        if not math.isfinite(t):
            raise InputError(f"t must be finite, got {t}")
        p, rot = self._checked_pose(position, rotation)
        mode = self.config.mode
        table: tuple[np.ndarray, np.ndarray] | None = None
        if mode == "targets":
            ranges, rows, counts = self._target_table(p, rot, prune=True)
            table = (rows, counts)
        else:
            ranges = self._hits(p, rot, per_primitive=False)[0]
        ranges, targets = corrupt(ranges, table, self.faults, self._frames, self._rng)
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
        ranges, table, counts = self._target_table(p, rot, prune)
        return ranges, split_targets(table, counts)

    def _target_table(
        self, p: np.ndarray, rot: np.ndarray, prune: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest range per sensor (S,) and the targets of :meth:`true_targets` as one
        table (n, 4) ``[range, u_body]``, sensor by sensor, with their counts (S,)."""
        k = min(self.config.max_targets, self._n_rows) if prune else 0
        dist, points = self._hits(p, rot, per_primitive=True, nearest=k)
        assert points is not None
        k_max = min(self.config.max_targets, len(dist))
        near, near_points = _nearest_rows(dist, points, k_max)
        body = near_points @ rot  # (k, S, 3), world -> body (row vectors)
        table, counts = _detection_table(near, body, self._frames.boresight)
        return dist.min(axis=0), table, counts


@jit
def _nearest_rows(dist: np.ndarray, points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Each sensor's ``k`` nearest rows of a per-primitive table, as a stable sort orders them.

    Parameters
    ----------
    dist : ndarray, shape (n, S)
        Per-primitive ranges [m] (no nan).
    points : ndarray, shape (n, S, 3)
        Their points [m].
    k : int
        Rows to keep, ``1 <= k <= n``.

    Returns
    -------
    near : ndarray, shape (k, S)
        ``dist[order, cols]`` for ``order = argsort(dist, axis=0, kind="stable")[:k]`` [m].
    near_points : ndarray, shape (k, S, 3)
        ``points[order, cols]`` [m].
    """
    n, s = dist.shape
    near = np.empty((k, s))
    near_points = np.empty((k, s, 3))
    for c in range(s):
        last_d, last_r = -np.inf, -1  # the (value, row) taken before
        for j in range(k):
            best_r = -1
            for r in range(n):
                d = dist[r, c]
                if (d > last_d or (d == last_d and r > last_r)) and (
                    best_r < 0 or d < dist[best_r, c]
                ):
                    best_r = r
            last_d, last_r = dist[best_r, c], best_r
            near[j, c] = last_d
            near_points[j, c] = points[best_r, c]
    return near, near_points


@jit
def _detection_table(
    near: np.ndarray, body: np.ndarray, boresight: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The finite detections ``[range, unit direction]`` as one table, sensor by sensor.

    Parameters
    ----------
    near : ndarray, shape (k, S)
        Each sensor's nearest ranges, ascending (``inf``: none) [m].
    body : ndarray, shape (k, S, 3)
        Their points, body frame [m].
    boresight : ndarray, shape (S, 3)
        The direction of a point at the apex (norm ``<= 1e-12`` m).

    Returns
    -------
    table : ndarray, shape (n, 4)
        Sensor 0's detections nearest first, then sensor 1's, ...
    counts : ndarray of int, shape (S,)
        Detections per sensor.
    """
    k, s = near.shape
    counts = np.zeros(s, dtype=np.int64)
    for c in range(s):
        for j in range(k):
            if math.isfinite(near[j, c]):
                counts[c] += 1
    table = np.empty((counts.sum(), 4))
    row = 0
    for c in range(s):
        for j in range(counts[c]):
            x, y, z = body[j, c, 0], body[j, c, 1], body[j, c, 2]
            norm = math.sqrt(x * x + y * y + z * z)
            table[row, 0] = near[j, c]
            if norm <= 1e-12:
                table[row, 1:] = boresight[c]
            else:
                table[row, 1], table[row, 2], table[row, 3] = x / norm, y / norm, z / norm
            row += 1
    return table, counts


@jit
def _scene_hits(
    p: np.ndarray,
    normals: np.ndarray,
    edges: np.ndarray,
    gram: np.ndarray,
    max_range: float,
    per_primitive: bool,
    nearest: int,
    wall_normals: np.ndarray,
    tank: np.ndarray,
    hull: tuple[np.ndarray, ...],
    cyl: tuple[np.ndarray, ...],
    seg: tuple[np.ndarray, ...],
    box: tuple[np.ndarray, ...],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`RadarArray._hits` on arrays: walls, culling, then each primitive type's kernel.

    Parameters
    ----------
    p : ndarray, shape (3,)
        Apex (drone centre), world frame [m].
    normals, edges : ndarray, shape (S, 4, 3)
        The sensor cones in world orientation; ``gram`` (S, 4, 4) their normals' Gram matrices.
    max_range : float
        Sensor range [m].
    per_primitive : bool
        Fill the per-primitive table (else only the per-sensor minimum).
    nearest : int
        With ``per_primitive``: ``k > 0`` prunes to each sensor's k nearest, 0 does not.
    wall_normals : ndarray, shape (6, 3)
        The tank walls' inward normals (:data:`_WALL_NORMALS`).
    tank : ndarray, shape (3,)
        Tank size [m].
    hull : tuple of ndarray
        :func:`_bounding_capsules` of the world.
    cyl, seg, box : tuple of ndarray
        The world's packed cylinders ``(center, radius, z)``, segments ``(a, b, radius)``
        and boxes ``(min, max)``.

    Returns
    -------
    dist : ndarray, shape (6 + n_obstacles, S), or (0, S) without ``per_primitive``
        Per-primitive ranges, ``inf`` beyond ``max_range`` [m].
    points : ndarray, shape (6 + n_obstacles, S, 3), or (0, S, 3)
        The nearest points relative to ``p`` [m].
    best : ndarray, shape (S,)
        Without ``per_primitive``: the nearest range per sensor, ``inf`` beyond
        ``max_range`` [m] (else unused).
    """
    s = len(normals)
    n_cyl, n_seg, n_box = len(cyl[1]), len(seg[2]), len(box[0])
    n_rows = 6 + n_cyl + n_seg + n_box if per_primitive else 0
    dist = np.full((n_rows, s), np.inf)
    points = np.zeros((n_rows, s, 3))
    best = np.full(s, np.inf)
    filled = 0  # rows put so far

    # Walls within range.
    px, py, pz = p[0], p[1], p[2]
    h = np.array([px, py, pz, tank[0] - px, tank[1] - py, tank[2] - pz])
    walls = np.flatnonzero(h <= max_range)
    if len(walls):
        res = halfspace_kernel(wall_normals[walls], h[walls], normals, edges, gram)
        filled = _put(dist, points, best, walls, res, filled)

    # Only primitives whose bounding capsule comes within range can be seen at all.
    h0, hd, inv, hr = hull
    near = np.zeros(len(hr), dtype=np.bool_)
    for o in range(len(hr)):
        rx, ry, rz = px - h0[o, 0], py - h0[o, 1], pz - h0[o, 2]
        tau = min(max((rx * hd[o, 0] + ry * hd[o, 1] + rz * hd[o, 2]) * inv[o], 0.0), 1.0)
        ox, oy, oz = rx - tau * hd[o, 0], ry - tau * hd[o, 1], rz - tau * hd[o, 2]
        near[o] = ox * ox + oy * oy + oz * oz <= (max_range + hr[o]) ** 2

    first = 6
    i = np.flatnonzero(near[:n_cyl])
    if len(i):
        limit, running = _limit(dist, best, first, len(i), filled, per_primitive, nearest)
        center, radius, z = cyl[0][i] - p[:2], cyl[1][i], cyl[2][i] - pz
        res = cylinder_kernel(center, radius, z, normals, edges, max_range, limit, running)
        filled = _put(dist, points, best, first + i, res, filled)
    first += n_cyl
    i = np.flatnonzero(near[n_cyl : n_cyl + n_seg])
    if len(i):
        limit, running = _limit(dist, best, first, len(i), filled, per_primitive, nearest)
        a, b = seg[0][i] - p, seg[1][i] - p
        res = segment_kernel(a, b, seg[2][i], normals, edges, max_range, limit, running)
        filled = _put(dist, points, best, first + i, res, filled)
    first += n_seg
    i = np.flatnonzero(near[n_cyl + n_seg :])
    if len(i):
        limit, running = _limit(dist, best, first, len(i), filled, per_primitive, nearest)
        lo, hi = box[0][i] - p, box[1][i] - p
        res = box_kernel(lo, hi, normals, edges, max_range, limit, running)
        filled = _put(dist, points, best, first + i, res, filled)

    for k in range(s):
        if not best[k] <= max_range:
            best[k] = np.inf
        for r in range(n_rows):
            if not dist[r, k] <= max_range:
                dist[r, k] = np.inf
    return dist, points, best


@jit
def _put(
    dist: np.ndarray,
    points: np.ndarray,
    best: np.ndarray,
    rows: np.ndarray,
    res: tuple[np.ndarray, np.ndarray],
    filled: int,
) -> int:
    """Store a kernel's result ``res`` for the table ``rows``; return the new row count.

    Into ``dist``/``points`` when they hold the per-primitive table, else the
    per-sensor minimum into ``best``.
    """
    d, pts = res
    if len(dist):
        for r in range(len(rows)):
            dist[rows[r]] = d[r]
            points[rows[r]] = pts[r]
    else:
        for r in range(len(rows)):
            for k in range(len(best)):
                best[k] = min(best[k], d[r, k])
    return filled + len(rows)


@jit
def _limit(
    dist: np.ndarray,
    best: np.ndarray,
    first: int,
    m: int,
    filled: int,
    per_primitive: bool,
    nearest: int,
) -> tuple[np.ndarray, bool]:
    """Per-sensor limit and its kind for ``m`` rows from row ``first`` on (see ``solve_pairs``).

    Without ``per_primitive``: the running minimum ``best`` (a copy). With
    ``nearest = k``: each sensor's k-th smallest range among the rows before
    ``first`` (every row put so far; the others are inf), ``inf`` when no pruning
    is asked, when at most k primitives are in play, or when fewer than k rows
    come before.
    """
    s = len(best)
    if not per_primitive:
        return best.copy(), True
    limit = np.full(s, np.inf)
    if nearest == 0 or filled + m <= nearest or first < nearest:
        return limit, False
    low = np.empty(nearest)  # a sensor's smallest ranges so far, ascending
    for k in range(s):
        low[:] = np.inf
        for r in range(first):
            v = dist[r, k]
            if v < low[nearest - 1]:
                j = nearest - 1
                while j > 0 and low[j - 1] > v:
                    low[j] = low[j - 1]
                    j -= 1
                low[j] = v
        limit[k] = low[nearest - 1]
    return limit, False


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
