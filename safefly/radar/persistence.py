"""Detection memory: what the radar saw stays known after it leaves a reading.

One missed scan, an outlier or a gap between sensors must not erase an obstacle.
:class:`PointMemory` keeps world-frame points of recent detections: each scan adds the
points where a reading puts a surface, a target's point, or for a range reading a
9 × 5 grid of directions over the sensor's pyramid at that range (the surface may be
anywhere on that patch; every direction of it is within ``angle`` of a sample). Points
are world-frame, so they move with the drone's own motion by construction.

Each scan, before the new points go in:

* **held readings**: a sensor whose fresh reading lies more than ``tolerance`` beyond the
  nearest remembered point inside its pyramid (a miss, ``inf``, or a far outlier) is not
  believed: its range is that point's distance. A range reading's samples spread over
  its whole pyramid, so they hold only the sensor that read them; a target's point holds
  whichever sensor sees it;
* **seen free often enough**: a point inside a sensor's view that the sensor reads beyond
  counts one contradiction (a held reading too); a reading at its distance resets the
  count (seen again); ``clear_scans`` contradictions in a row drop it. A reading nearer
  than the truth (a near outlier) therefore holds its sensor for ``clear_scans`` scans:
  conservative, the drone keeps back;
* **out of every sensor's view**: :meth:`PointMemory.blind_points` gives the nearest
  points that lie in no sensor's pyramid (a wire above the path once the drone is close
  enough that it is above the ±15° band); the filter keeps the stopping path clear of
  them as of a target;
* points are forgotten ``ttl`` after they were last seen.

New points then come from the fresh, finite readings (with ``skip_explained``, not from a
range reading that lies within ``tolerance`` of a remembered point of its own sensor in
its view: that point already explains it).

Assumptions: static obstacles; the pose is known (odometry drift over ``ttl`` must stay
below ``tolerance``); a surface read in range mode is represented by its patch's samples,
so the memory may hold a sector whose obstacle has only moved to the edge of its view
(until ``clear_scans`` readings beyond it).

The work per scan is two compiled passes (numba) over buffers of ``max_points`` rows:
the judge (face tests of every point within reach against every pyramid, the hold / seen
/ beyond logic of the (sensor, point) pairs inside a view, the blind points, the drop of
the cleared ones), then the voxel keys of the new points, their look-up in the sorted keys kept
between scans and their insertion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.errors import ConfigError
from safefly.jit import jit, jit_inline, kernel_array
from safefly.validation import check_numbers


@dataclass(frozen=True)
class PointMemoryConfig:
    """Parameters of :class:`PointMemory`.

    Attributes
    ----------
    ttl : float
        A remembered point is forgotten this long after it was last seen [s] (> 0).
    clear_scans : int
        A point inside a sensor's view that reads beyond it this many scans in a row is
        dropped (>= 1); a detection survives ``clear_scans − 1`` misses in a row.
    tolerance : float
        A reading within this of a point's distance sees the point again [m] (>= 0).
    voxel : float
        A new point in the voxel (of this edge [m], > 0) of a remembered one is that one.
    max_points : int
        At most this many points are kept (the oldest go first).
    reach_margin : float
        Points farther than the sensors' range plus this are left alone in a scan [m]
        (>= 0): beyond ``5 + 1.5`` m a point's rows cannot bind at 3 m/s.
    skip_explained : bool
        A range reading within ``tolerance`` of a remembered point of its own sensor in
        its view adds no samples (that point already puts a surface at that range; the
        next samples come once the reading moves on). About a third of the update's
        time, but fewer samples change what the drone does (see ``docs/safety.md``).
    """

    ttl: float = 30.0
    clear_scans: int = 20
    tolerance: float = 0.3
    voxel: float = 0.5
    max_points: int = 3000
    reach_margin: float = 1.5
    skip_explained: bool = False

    def __post_init__(self) -> None:
        check_numbers(self, "point memory", ("ttl", "voxel"), ("tolerance", "reach_margin"))
        if not isinstance(self.skip_explained, bool):
            raise ConfigError(
                f"point memory skip_explained must be true or false, got {self.skip_explained!r}"
            )
        for name in ("clear_scans", "max_points"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ConfigError(f"point memory {name} must be an integer >= 1, got {v!r}")


#: Weights that pack a voxel's (i, j, k), each within ±2²⁰, into one int64 key.
_KEY_X, _KEY_Y = 1 << 42, 1 << 21
#: No blind points (read-only).
_NO_POINTS = (np.zeros(0), np.zeros((0, 3)), np.zeros(0))
for _a in _NO_POINTS:
    _a.flags.writeable = False


class PointMemory:
    """World-frame points of recent detections (see the module doc).

    The points live in buffers of ``config.max_points`` rows, the first ``len(self)`` in
    use, oldest first, with their voxel keys also kept sorted for the look-up of new
    points.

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
        # (4·n, 3), face-major: row f·n + s is face f of sensor s
        self._faces = np.ascontiguousarray(self._normals.transpose(1, 0, 2).reshape(-1, 3))
        self._grids = np.asarray(grids, dtype=float)
        self._angles = np.asarray(angles, dtype=float)
        self.reset()

    def reset(self) -> None:
        """Forget every point (and size the buffers for ``config.max_points``)."""
        m = self.config.max_points
        self._n = 0  # points in use
        self._q = np.zeros((m, 3))  # the points, world frame [m]
        self._keys = np.zeros(m, dtype=np.int64)  # voxel key of each point
        self._sorted = np.zeros(m, dtype=np.int64)  # the first ``_n`` keys, sorted
        self._t = np.zeros(m)  # last seen [s]
        self._ang = np.zeros(m)  # radius ρ of each point's ball [m]
        self._clear = np.zeros(m, dtype=np.int64)  # contradictions in a row
        self._owner = np.zeros(m, dtype=np.int64)  # sensor of a range sample, -1 a target
        self._blind = _NO_POINTS  # out of view, last scan
        self._last_t = -math.inf

    def __len__(self) -> int:
        """Number of remembered points."""
        return self._n

    @property
    def points(self) -> np.ndarray:
        """The remembered points, oldest first, world frame [m], shape (N, 3) (read-only
        view)."""
        view = self._q[: self._n]
        view.flags.writeable = False
        return view

    @property
    def keys(self) -> np.ndarray:
        """Voxel key of each point of :attr:`points`, shape (N,) (read-only view)."""
        view = self._keys[: self._n]
        view.flags.writeable = False
        return view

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
    ) -> tuple[np.ndarray, np.ndarray]:
        """Judge this scan's readings against the memory, then update it.

        Parameters
        ----------
        t : float
            Scan time [s].
        ranges : ndarray, shape (n,)
            The sensors' readings [m] (``inf`` nothing seen).
        usable : ndarray of bool, shape (n,)
            Fresh, healthy readings (others neither add nor clear and are not judged).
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

        Returns
        -------
        ranges : ndarray, shape (n,)
            The held sensors' remembered range, the reading otherwise [m].
        held : ndarray of bool, shape (n,)
            Sensors whose reading was not believed.
        """
        if t < self._last_t:
            self.reset()
        self._last_t = t
        p = kernel_array(position)
        R = kernel_array(rotation)
        r = kernel_array(ranges)
        usable = kernel_array(usable, np.bool_)
        out = r.copy()
        held = np.zeros(len(r), dtype=bool)
        explained = np.zeros(len(r), dtype=bool)
        self._blind = _NO_POINTS
        if self._n:
            self._judge(t, p, R, r, usable, kernel_array(max_range), out, held, explained)
        read = usable & np.isfinite(r) & (r < max_range)
        if self.config.skip_explained and not targets:
            read &= ~explained  # a range reading that its own points explain adds no samples
        read = np.flatnonzero(read)
        if len(read):
            if targets:
                tg = [np.asarray(targets[i], dtype=float) for i in read if len(targets[i])]
                if tg:
                    g = np.concatenate(tg)
                    u = g[:, 1:] / np.linalg.norm(g[:, 1:], axis=1, keepdims=True)
                    q = p + (g[:, :1] * u) @ R.T
                    a = g[:, 0] * math.sin(target_angle)
                    self._add(q, a, np.full(len(g), -1), 1, t)
            else:
                ri = r[read]
                q = p + (ri[:, None, None] * self._grids[read]).reshape(-1, 3) @ R.T
                self._add(q, ri * self._angles[read], read, self._grids.shape[1], t)
        return out, held

    def _judge(
        self,
        t: float,
        p: np.ndarray,
        R: np.ndarray,
        r: np.ndarray,
        usable: np.ndarray,
        max_range: np.ndarray,
        out: np.ndarray,
        held: np.ndarray,
        explained: np.ndarray,
    ) -> None:
        """Hold the readings, count the contradictions, drop the cleared points and find
        the points out of every view (writes ``out``, ``held``, the blind points, and
        ``explained``: sensors whose reading lies within ``tolerance`` of a point in view
        that holds them)."""
        cfg = self.config
        # only points within reach can be in a view that reads them or blind and near
        # enough to matter (new points come from readings); the rest are left alone
        reach = float(max_range.max()) + cfg.reach_margin
        n = self._n
        d, u, ang, self._n = _judge_points(
            self._q[:n],
            p,
            R,
            self._faces,
            r,
            usable,
            max_range,
            self._owner[:n],
            self._clear[:n],
            self._t[:n],
            self._ang[:n],
            self._keys[:n],
            self._sorted[:n],
            out,
            held,
            explained,
            t,
            reach * reach,
            cfg.tolerance,
            cfg.clear_scans,
            cfg.ttl,
        )
        if len(d):
            self._blind = (d, u, ang)

    def _add(self, q: np.ndarray, ang: np.ndarray, owner: np.ndarray, m: int, t: float) -> None:
        """Add points ``q`` (k·m, 3), in ``k`` groups of ``m`` with the radius ``ang`` (k,)
        and ``owner`` (k,) of each group; one falling in the voxel of a remembered point is
        that point."""
        self._n = _add_points(
            kernel_array(q),
            kernel_array(ang),
            kernel_array(owner, np.int64),
            int(m),
            1.0 / self.config.voxel,
            t,
            self._n,
            self._q,
            self._owner,
            self._clear,
            self._t,
            self._ang,
            self._keys,
            self._sorted,
        )

    def blind_points(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ``k`` nearest points in no sensor's view at the last :meth:`update`.

        Returns
        -------
        dist : ndarray, shape (m,)
            Their distances [m], m <= k.
        dirs : ndarray, shape (m, 3)
            Unit directions to them, world frame.
        angle : ndarray, shape (m,)
            Half-angle each point's ball ``ρ`` subtends, ``asin(ρ / dist)`` [rad].
        """
        dist, dirs, rho = self._blind
        idx = np.arange(len(dist))
        if len(idx) > k:
            idx = np.argpartition(dist, k - 1)[:k]
        angle = np.arcsin(np.minimum(rho[idx] / dist[idx], 1.0))
        return dist[idx], dirs[idx], angle


@jit
def _judge_points(
    q: np.ndarray,
    p: np.ndarray,
    R: np.ndarray,
    faces: np.ndarray,
    r: np.ndarray,
    usable: np.ndarray,
    max_range: np.ndarray,
    owner: np.ndarray,
    clear: np.ndarray,
    stamp: np.ndarray,
    ang: np.ndarray,
    keys: np.ndarray,
    sorted_keys: np.ndarray,
    out: np.ndarray,
    held: np.ndarray,
    explained: np.ndarray,
    t: float,
    reach2: float,
    tol: float,
    clear_scans: int,
    ttl: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """:meth:`PointMemory._judge` over the points ``q`` (N, 3), compiled.

    Per point within ``sqrt(reach2)``: the sensors whose pyramid holds it (all four face
    tests ``faces[f·n + s]·x <= 0`` in the body frame), none: blind. Per (sensor, point)
    pair of a usable sensor within its range: a point of the sensor's own (``owner``
    ``-1`` or the sensor) gives the sensor's nearest remembered distance; a reading more
    than ``tol`` beyond counts one contradiction of the point per scan, one within
    ``tol`` sees it again (count reset, ``stamp = t``; ``explained`` for an own point).
    A usable sensor whose reading is not within ``tol`` of its nearest point or nearer
    is held there (``held``, ``out``). Points with ``clear_scans`` contradictions or not
    seen for more than ``ttl`` are dropped (:func:`_compact` of the point arrays, which
    are the buffers' first N rows). Updates the arrays in place.

    Returns
    -------
    dist : ndarray, shape (k,)
        Distances of the kept points within reach in no view [m].
    dirs : ndarray, shape (k, 3)
        Unit directions to them, world frame.
    rho : ndarray, shape (k,)
        Their balls' radii [m].
    n : int
        Points kept.
    """
    n = len(r)
    m = len(q)
    nearest = np.full(n, np.inf)
    blind = np.zeros(m, dtype=np.bool_)
    gone = np.zeros(m, dtype=np.bool_)
    d2 = np.empty(m)
    # the body frame: b = Rᵀ q − Rᵀ p
    o0 = R[0, 0] * p[0] + R[1, 0] * p[1] + R[2, 0] * p[2]
    o1 = R[0, 1] * p[0] + R[1, 1] * p[1] + R[2, 1] * p[2]
    o2 = R[0, 2] * p[0] + R[1, 2] * p[1] + R[2, 2] * p[2]
    for j in range(m):
        qx, qy, qz = q[j, 0], q[j, 1], q[j, 2]
        bx = R[0, 0] * qx + R[1, 0] * qy + R[2, 0] * qz - o0
        by = R[0, 1] * qx + R[1, 1] * qy + R[2, 1] * qz - o1
        bz = R[0, 2] * qx + R[1, 2] * qy + R[2, 2] * qz - o2
        dd = bx * bx + by * by + bz * bz
        d2[j] = dd
        if dd > reach2:
            continue
        in_view = False
        beyond = False
        seen = False
        dp = np.sqrt(dd)
        for s in range(n):
            worst = -np.inf
            for f in range(4):
                a = faces[f * n + s]
                worst = max(worst, a[0] * bx + a[1] * by + a[2] * bz)
            if worst > 0.0:
                continue
            in_view = True
            if not usable[s] or dp > max_range[s]:
                continue
            own = owner[j] < 0 or owner[j] == s
            if own and dp < nearest[s]:
                nearest[s] = dp
            gap = r[s] - dp
            if gap > tol:
                beyond = True
            if abs(gap) <= tol:
                seen = True
                if own:
                    explained[s] = True
        if beyond:
            clear[j] += 1
        if seen:
            clear[j] = 0
            stamp[j] = t
        blind[j] = not in_view and dd > 1e-18
    k = 0
    for j in range(m):
        gone[j] = clear[j] >= clear_scans or t - stamp[j] > ttl
        if gone[j]:
            blind[j] = False
        if blind[j]:
            k += 1
    for s in range(n):
        if usable[s] and not r[s] <= nearest[s] + tol:  # a miss (inf) or far beyond
            held[s] = True
            out[s] = nearest[s]
    dist = np.empty(k)
    dirs = np.empty((k, 3))
    rho = np.empty(k)
    i = 0
    for j in range(m):
        if blind[j]:
            d = np.sqrt(d2[j])
            dist[i] = d
            for c in range(3):
                dirs[i, c] = (q[j, c] - p[c]) / d
            rho[i] = ang[j]
            i += 1
    kept = _compact(gone, q, owner, clear, stamp, ang, keys, sorted_keys)
    return dist, dirs, rho, kept


@jit_inline
def _move_point(
    src: int,
    dst: int,
    q: np.ndarray,
    owner: np.ndarray,
    clear: np.ndarray,
    stamp: np.ndarray,
    ang: np.ndarray,
    keys: np.ndarray,
) -> None:
    """Copy point ``src`` of the buffers over point ``dst``."""
    q[dst, 0], q[dst, 1], q[dst, 2] = q[src, 0], q[src, 1], q[src, 2]
    owner[dst], clear[dst], stamp[dst] = owner[src], clear[src], stamp[src]
    ang[dst], keys[dst] = ang[src], keys[src]


@jit
def _compact(
    gone: np.ndarray,
    q: np.ndarray,
    owner: np.ndarray,
    clear: np.ndarray,
    stamp: np.ndarray,
    ang: np.ndarray,
    keys: np.ndarray,
    sorted_keys: np.ndarray,
) -> int:
    """Drop the points ``gone`` from the arrays (the buffers' first N rows), in place,
    keeping the others' order, and their keys from ``sorted_keys``; returns how many
    stay."""
    m = len(gone)
    k = 0
    for j in range(m):
        if gone[j]:
            continue
        if k < j:
            _move_point(j, k, q, owner, clear, stamp, ang, keys)
        k += 1
    if k < m:
        sorted_keys[:k] = np.sort(keys[:k])
    return k


@jit
def _add_points(
    q: np.ndarray,
    group_ang: np.ndarray,
    group_owner: np.ndarray,
    m: int,
    inv_voxel: float,
    t: float,
    n: int,
    points: np.ndarray,
    owner: np.ndarray,
    clear: np.ndarray,
    stamp: np.ndarray,
    ang: np.ndarray,
    keys: np.ndarray,
    sorted_keys: np.ndarray,
) -> int:
    """:meth:`PointMemory._add`, compiled: append the points ``q`` (k, 3) whose voxel key
    is neither remembered (among the buffers' first ``n``) nor that of an earlier one of
    ``q``, oldest dropped beyond the buffers' size, and keep ``sorted_keys`` sorted; point
    ``i`` takes the radius and owner of group ``i // m``. A voxel's key packs its indices
    ``floor(x / voxel)`` as digits of base 2²¹ (one key per voxel inside ±500 km).
    Returns the number of points in use."""
    cap = len(keys)
    k = len(q)
    new_keys = np.empty(k, dtype=np.int64)
    for i in range(k):
        vx = np.int64(np.floor(q[i, 0] * inv_voxel))
        vy = np.int64(np.floor(q[i, 1] * inv_voxel))
        vz = np.int64(np.floor(q[i, 2] * inv_voxel))
        new_keys[i] = vx * _KEY_X + vy * _KEY_Y + vz
    fresh = np.empty(k, dtype=np.int64)  # indices into q of the points to add
    c = 0
    for i in range(k):
        key = new_keys[i]
        pos = np.searchsorted(sorted_keys[:n], key)
        if pos < n and sorted_keys[pos] == key:
            continue
        repeat = False
        for f in range(c):
            if new_keys[fresh[f]] == key:
                repeat = True
                break
        if not repeat:
            fresh[c] = i
            c += 1
    if c == 0:
        return n
    drop = max(n + c - cap, 0)  # the oldest go first
    if drop:
        first = max(c - cap, 0)  # more new points than room: the last ones of them
        keep = max(n - drop, 0)
        for j in range(keep):
            _move_point(j + drop, j, points, owner, clear, stamp, ang, keys)
        n = keep
    else:
        first = 0
    for f in range(first, c):
        i = fresh[f]
        points[n, 0], points[n, 1], points[n, 2] = q[i, 0], q[i, 1], q[i, 2]
        g = i // m  # the reading the point belongs to
        owner[n], ang[n] = group_owner[g], group_ang[g]
        clear[n], stamp[n], keys[n] = 0, t, new_keys[i]
        n += 1
    if drop:
        sorted_keys[:n] = np.sort(keys[:n])
    else:  # merge the new keys into the sorted ones, from the back
        added = np.sort(keys[n - c : n])
        a, b = n - c - 1, c - 1
        for w in range(n - 1, -1, -1):
            if b < 0:
                break
            if a >= 0 and sorted_keys[a] > added[b]:
                sorted_keys[w] = sorted_keys[a]
                a -= 1
            else:
                sorted_keys[w] = added[b]
                b -= 1
    return n
