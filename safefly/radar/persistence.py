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

The work per scan is one compiled call (numba) with two passes over buffers of
``max_points`` rows: the judge (face tests of every point within reach against every
pyramid, the hold / seen / beyond logic of the (sensor, point) pairs inside a view, the
blind points, the drop of the cleared ones), then the new points of the readings, their
voxel keys, their look-up in the sorted keys kept between scans and their insertion.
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


@dataclass(frozen=True)
class PlaneFitConfig:
    """Parameters of :meth:`PointMemory.planes`.

    Attributes
    ----------
    radius : float
        The remembered points within this of a query point are its neighbourhood [m] (> 0).
    min_points : int
        Target points the neighbourhood needs for a plane (>= 3).
    min_extent : float
        Their extent along each of the plane's two axes [m] (> 0).
    tolerance : float
        Every target point of the neighbourhood, and the query point, lie within this of
        the plane; no range sample lies more than this in front of it [m] (> 0). Set it
        to the radar's position noise at the ranges it reports (≥ 3σ).
    """

    radius: float = 4.0
    min_points: int = 6
    min_extent: float = 1.0
    tolerance: float = 0.05

    def __post_init__(self) -> None:
        check_numbers(self, "plane fit", ("radius", "min_extent", "tolerance"), ())
        v = self.min_points
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 3:
            raise ConfigError(f"plane fit min_points must be an integer >= 3, got {v!r}")


#: Columns of a plane frame (:meth:`PointMemory.planes`).
PLANE_COLUMNS = ("ok", "nx", "ny", "nz", "ax", "ay", "az", "tan_a", "tan_b", "distance")

#: Weights that pack a voxel's (i, j, k), each within ±2²⁰, into one int64 key.
_KEY_X, _KEY_Y = 1 << 42, 1 << 21
#: No blind points; no targets and their sensors (range mode). Empty, so nothing can
#: write into them, and writeable, as the kernels take their arrays (:mod:`safefly.jit`).
_NO_POINTS = (np.zeros(0), np.zeros((0, 3)), np.zeros(0))
_NO_TARGETS, _NO_SENSORS = np.zeros((0, 4)), np.zeros(0, dtype=np.int64)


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
        self._cones = _enclosing_cones(self._normals)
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
        r = kernel_array(ranges)
        n = len(r)
        out = r.copy()
        held = np.zeros(n, dtype=bool)
        usable = kernel_array(usable, np.bool_)
        table, sensor = _NO_TARGETS, _NO_SENSORS
        if targets:  # the usable sensors' (only theirs are checked)
            use = [i for i, ok in enumerate(usable.tolist()) if ok and len(targets[i])]
            if use:
                blocks = [kernel_array(targets[i]) for i in use]
                table = np.concatenate(blocks) if len(blocks) > 1 else blocks[0]
                sensor = np.repeat(use, [len(b) for b in blocks])
        cfg = self.config
        d, u, rho, self._n = _update(
            self._n,
            self._q,
            self._owner,
            self._clear,
            self._t,
            self._ang,
            self._keys,
            self._sorted,
            kernel_array(position),
            kernel_array(rotation),
            self._faces,
            self._cones,
            self._grids,
            self._angles,
            r,
            usable,
            kernel_array(max_range),
            table,
            sensor,
            bool(targets),
            math.sin(target_angle),
            out,
            held,
            t,
            cfg.reach_margin,
            cfg.tolerance,
            cfg.clear_scans,
            cfg.ttl,
            1.0 / cfg.voxel,
            cfg.skip_explained,
        )
        self._blind = (d, u, rho)
        return out, held

    def blind_points(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ``k`` nearest points in no sensor's view at the last :meth:`update`, nearest
        first.

        Returns
        -------
        dist : ndarray, shape (m,)
            Their distances [m], m <= k.
        dirs : ndarray, shape (m, 3)
            Unit directions to them, world frame.
        angle : ndarray, shape (m,)
            Half-angle each point's ball ``ρ`` subtends, ``asin(ρ / dist)`` [rad].
        """
        return _nearest(*self._blind, int(k))

    def planes(
        self,
        query: np.ndarray,
        position: np.ndarray,
        config: PlaneFitConfig,
        feet: np.ndarray,
        foot_dirs: np.ndarray,
        angle: float,
    ) -> np.ndarray:
        """Planar surfaces of remembered target points through the ``query`` points.

        For each query point ``w`` (a detection of this scan, or a remembered point): the
        remembered points within ``config.radius`` of it are its neighbourhood. A plane
        is found when the neighbourhood's target points (``min_points`` or more) and
        ``w`` all lie within ``tolerance`` of their best-fit plane, the points span
        ``min_extent`` along both of its axes (``a`` and ``n × a`` below), no range
        sample of the neighbourhood lies more than ``tolerance`` in front of it (on the
        drone's side), the drone is more than twice the tolerance in front of it, and
        one of the ``feet`` within the neighbourhood lies on it seen square on: its
        direction from the drone within ``angle``, plus the tilt the fit leaves open, of
        the normal. Such a foot is the plane's nearest point to the drone, and a target
        there is a surface that faces the drone; points that merely happen to be
        coplanar (the parallel edges of two beams) have no foot.

        Parameters
        ----------
        query : ndarray, shape (k, 3)
            Points, world frame [m].
        position : ndarray, shape (3,)
            Drone centre, world frame [m].
        config : PlaneFitConfig
        feet : ndarray, shape (f, 3)
            This scan's targets, world frame [m].
        foot_dirs : ndarray, shape (f, 3)
            Their unit directions from the drone (world frame).
        angle : float
            Bearing uncertainty of a target [rad].

        Returns
        -------
        ndarray, shape (k, 10)
            Per query point the columns :data:`PLANE_COLUMNS`: ``ok`` (1.0 when a plane
            was found, else 0.0 and the rest 0), the plane's unit normal ``n`` (pointing
            away from the drone), a unit axis ``a`` of the plane (``z × n``
            normalised, ``x × n`` for a plane within 26° of level: horizontal on a
            wall), the tangents of the normal's uncertainty towards ``a`` and towards
            ``n × a`` (``4·tolerance / extent``, the points' extents along those axes:
            two planes within ``tolerance`` of points spanning ``extent`` differ at most
            by that), and a lower bound of the drone centre's distance to the surface,
            ``n·(c − p) − 2·tolerance`` (``c`` the points' centroid) [m].
        """
        out = np.zeros((len(query), len(PLANE_COLUMNS)))
        if self._n:
            _planes(
                self._q[: self._n],
                self._owner[: self._n],
                kernel_array(query),
                kernel_array(position),
                config.radius,
                int(config.min_points),
                config.min_extent,
                config.tolerance,
                kernel_array(feet),
                kernel_array(foot_dirs),
                float(angle),
                out,
            )
        return out


def _enclosing_cones(normals: np.ndarray) -> np.ndarray:
    """Per pyramid (outward face normals ``normals`` (n, 4, 3)) a cone that holds it:
    ``[axis (3), cos]``, shape (n, 4), the axis the mean of the pyramid's edge directions
    and ``cos`` that of the widest of them from it, less 1e-9 (so rounding cannot put a
    direction of the pyramid outside); every direction ``x`` of the pyramid has
    ``axis·x ≥ cos·|x|``. The edges are the unit crossings of two faces' planes on no
    face's outer side."""
    i, j = np.triu_indices(4, k=1)
    out = np.empty((len(normals), 4))
    for s, nf in enumerate(normals):
        e = np.cross(nf[i], nf[j])  # (6, 3): every pair of faces
        norm = np.linalg.norm(e, axis=1, keepdims=True)
        cand = e[norm[:, 0] >= 1e-12] / norm[norm[:, 0] >= 1e-12]
        cand = np.concatenate([cand, -cand])
        edges = cand[(cand @ nf.T <= 1e-9).all(axis=1)]
        axis = edges.mean(axis=0)
        axis /= np.linalg.norm(axis)
        out[s, :3] = axis
        out[s, 3] = float((edges @ axis).min()) - 1e-9
    return out


@jit
def _nearest(
    dist: np.ndarray, dirs: np.ndarray, rho: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`PointMemory.blind_points`, compiled: the ``k`` smallest of ``dist`` (m,),
    ascending (the first of equal ones first), their ``dirs`` (m, 3) and ``asin(ρ / d)``
    of their ``rho`` (m,)."""
    m = len(dist)
    k = min(k, m)
    idx = np.empty(k, dtype=np.int64)
    for i in range(k):  # selection: k is a handful
        best = -1
        for j in range(m):
            if best >= 0 and not dist[j] < dist[best]:
                continue
            taken = False
            for h in range(i):
                if idx[h] == j:
                    taken = True
                    break
            if not taken:
                best = j
        idx[i] = best
    d = np.empty(k)
    u = np.empty((k, 3))
    angle = np.empty(k)
    for i in range(k):
        j = idx[i]
        d[i] = dist[j]
        u[i, 0], u[i, 1], u[i, 2] = dirs[j, 0], dirs[j, 1], dirs[j, 2]
        angle[i] = np.arcsin(min(rho[j] / dist[j], 1.0))
    return d, u, angle


@jit
def _update(
    n: int,
    q: np.ndarray,
    owner: np.ndarray,
    clear: np.ndarray,
    stamp: np.ndarray,
    ang: np.ndarray,
    keys: np.ndarray,
    sorted_keys: np.ndarray,
    p: np.ndarray,
    R: np.ndarray,
    faces: np.ndarray,
    cones: np.ndarray,
    grids: np.ndarray,
    cell_angles: np.ndarray,
    r: np.ndarray,
    usable: np.ndarray,
    max_range: np.ndarray,
    table: np.ndarray,
    sensor: np.ndarray,
    use_targets: bool,
    target_sin: float,
    out: np.ndarray,
    held: np.ndarray,
    t: float,
    reach_margin: float,
    tol: float,
    clear_scans: int,
    ttl: float,
    inv_voxel: float,
    skip_explained: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """:meth:`PointMemory.update`, compiled: :func:`_judge_points` over the ``n`` points
    in use (when there are any), then the new points of the fresh, finite readings into
    :func:`_add_points`: each target's point ``p + r·R·u/|u|`` (ball ``r·target_sin``,
    owner -1; ``table`` (k, 4) holds the targets of sensor ``sensor[i]``), or each range
    reading's samples ``p + r·R·g`` over its sensor's ``grids`` (ball
    ``r·cell_angles[s]``, owner the sensor). Returns the blind points and the number of
    points in use."""
    ns = len(r)
    explained = np.zeros(ns, dtype=np.bool_)
    if n:
        # only points within reach can be in a view that reads them or blind and near
        # enough to matter (new points come from readings); the rest are left alone
        reach = max_range.max() + reach_margin
        dist, dirs, rho, n = _judge_points(
            q[:n], p, R, faces, cones, r, usable, max_range, owner[:n], clear[:n], stamp[:n],
            ang[:n], keys[:n], sorted_keys[:n], out, held, explained, t, reach * reach, tol,
            clear_scans, ttl,
        )  # fmt: skip
    else:
        dist, dirs, rho = np.zeros(0), np.zeros((0, 3)), np.zeros(0)
    read = np.zeros(ns, dtype=np.bool_)
    k = 0
    for s in range(ns):
        read[s] = usable[s] and np.isfinite(r[s]) and r[s] < max_range[s]
        if skip_explained and not use_targets and explained[s]:
            read[s] = False
        if read[s]:
            k += 1
    if use_targets:
        k = 0
        for i in range(len(table)):
            if read[sensor[i]]:
                k += 1
        m = 1
    else:
        m = grids.shape[1]
    if k == 0:
        return dist, dirs, rho, n
    new = np.empty((k * m, 3))
    new_ang = np.empty(k)
    new_owner = np.full(k, -1, dtype=np.int64)
    j = 0
    if use_targets:
        for i in range(len(table)):
            if not read[sensor[i]]:
                continue
            rg, ux, uy, uz = table[i, 0], table[i, 1], table[i, 2], table[i, 3]
            f = rg / np.sqrt(ux * ux + uy * uy + uz * uz)
            for c in range(3):
                new[j, c] = p[c] + f * (R[c, 0] * ux + R[c, 1] * uy + R[c, 2] * uz)
            new_ang[j] = rg * target_sin
            j += 1
    else:
        for s in range(ns):
            if not read[s]:
                continue
            rs = r[s]
            for g in range(m):
                gx, gy, gz = rs * grids[s, g, 0], rs * grids[s, g, 1], rs * grids[s, g, 2]
                for c in range(3):
                    new[j * m + g, c] = p[c] + (R[c, 0] * gx + R[c, 1] * gy + R[c, 2] * gz)
            new_ang[j] = rs * cell_angles[s]
            new_owner[j] = s
            j += 1
    n = _add_points(
        new, new_ang, new_owner, m, inv_voxel, t, n, q, owner, clear, stamp, ang, keys,
        sorted_keys,
    )  # fmt: skip
    return dist, dirs, rho, n


@jit
def _judge_points(
    q: np.ndarray,
    p: np.ndarray,
    R: np.ndarray,
    faces: np.ndarray,
    cones: np.ndarray,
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
    """The judge of :meth:`PointMemory.update` over the points ``q`` (N, 3), compiled.

    Per point within ``sqrt(reach2)``: the sensors whose pyramid holds it (all four face
    tests ``faces[f·n + s]·x <= 0`` in the body frame, tried only inside the pyramid's
    enclosing cone ``cones[s]``), none: blind. Per (sensor, point)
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
            cx, cy, cz, cos_lim = cones[s, 0], cones[s, 1], cones[s, 2], cones[s, 3]
            if cx * bx + cy * by + cz * bz < cos_lim * dp:
                continue  # outside the cone, so outside the pyramid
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
    removed = np.sort(keys[:m][gone])
    if len(removed) == 0:
        return m
    k = 0
    for j in range(m):
        if gone[j]:
            continue
        if k < j:
            _move_point(j, k, q, owner, clear, stamp, ang, keys)
        k += 1
    _remove_sorted(sorted_keys, m, removed)
    return k


@jit_inline
def _remove_sorted(sorted_keys: np.ndarray, m: int, removed: np.ndarray) -> None:
    """Remove the keys ``removed`` (sorted, each one of the first ``m`` of
    ``sorted_keys``, which are sorted and distinct) from those, in place, keeping the
    rest in order at the front: one pass instead of a sort of what stays."""
    i = w = 0
    for j in range(m):
        key = sorted_keys[j]
        if i < len(removed) and removed[i] == key:
            i += 1
            continue
        sorted_keys[w] = key
        w += 1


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
    """The insertion of :meth:`PointMemory.update`, compiled: append the points ``q``
    (k, 3) whose voxel key is neither remembered (among the buffers' first ``n``) nor that
    of an earlier one of ``q``, oldest dropped beyond the buffers' size, and keep
    ``sorted_keys`` sorted; point ``i`` takes the radius and owner of group ``i // m``.
    A voxel's key packs its indices ``floor(x / voxel)`` as digits of base 2²¹ (one key
    per voxel inside ±500 km).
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
    first = max(c - cap, 0)  # more new points than room: the last ones of them
    drop = min(max(n + c - cap, 0), n)  # the oldest go first
    if drop:
        _remove_sorted(sorted_keys, n, np.sort(keys[:drop]))
        for j in range(n - drop):
            _move_point(j + drop, j, points, owner, clear, stamp, ang, keys)
        n -= drop
    for f in range(first, c):
        i = fresh[f]
        points[n, 0], points[n, 1], points[n, 2] = q[i, 0], q[i, 1], q[i, 2]
        g = i // m  # the reading the point belongs to
        owner[n], ang[n] = group_owner[g], group_ang[g]
        clear[n], stamp[n], keys[n] = 0, t, new_keys[i]
        n += 1
    c -= first  # merge the new keys into the sorted ones, from the back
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


@jit
def _planes(
    q: np.ndarray,
    owner: np.ndarray,
    query: np.ndarray,
    p: np.ndarray,
    radius: float,
    min_points: int,
    min_extent: float,
    tol: float,
    feet: np.ndarray,
    foot_dirs: np.ndarray,
    angle: float,
    out: np.ndarray,
) -> None:
    """:meth:`PointMemory.planes`, compiled: the frame of each query point into ``out``
    (k, 10), rows without a plane left 0."""
    r2 = radius * radius
    idx = np.empty(len(q), dtype=np.int64)
    for i in range(len(query)):
        wx, wy, wz = query[i, 0], query[i, 1], query[i, 2]
        m = 0  # the neighbourhood: target points first (from the front), samples after
        k = len(q)
        cx = cy = cz = 0.0
        for j in range(len(q)):
            dx, dy, dz = q[j, 0] - wx, q[j, 1] - wy, q[j, 2] - wz
            if dx * dx + dy * dy + dz * dz > r2:
                continue
            if owner[j] < 0:
                idx[m] = j
                m += 1
                cx, cy, cz = cx + q[j, 0], cy + q[j, 1], cz + q[j, 2]
            else:
                k -= 1
                idx[k] = j
        if m < min_points:
            continue
        cx, cy, cz = cx / m, cy / m, cz / m
        s00 = s01 = s02 = s11 = s12 = s22 = 0.0
        for a in range(m):
            j = idx[a]
            d0, d1, d2 = q[j, 0] - cx, q[j, 1] - cy, q[j, 2] - cz
            s00 += d0 * d0
            s01 += d0 * d1
            s02 += d0 * d2
            s11 += d1 * d1
            s12 += d1 * d2
            s22 += d2 * d2
        nx, ny, nz = _least_axis(s00, s01, s02, s11, s12, s22)
        if nx == 0.0 and ny == 0.0 and nz == 0.0:
            continue
        side = nx * (cx - p[0]) + ny * (cy - p[1]) + nz * (cz - p[2])
        if side < 0.0:  # point the normal away from the drone
            nx, ny, nz, side = -nx, -ny, -nz, -side
        # the plane's axes from its normal alone (as a target cone's frame), not from the
        # points' principal axes, which turn freely where two extents are alike
        if abs(nz) < 0.9:  # a = z × n, horizontal
            ax, ay, az = -ny, nx, 0.0
        else:  # a = x × n
            ax, ay, az = 0.0, -nz, ny
        na = np.sqrt(ax * ax + ay * ay + az * az)
        ax, ay, az = ax / na, ay / na, az / na
        bx, by, bz = ny * az - nz * ay, nz * ax - nx * az, nx * ay - ny * ax
        lo_a = lo_b = np.inf
        hi_a = hi_b = -np.inf
        flat = True
        for a in range(m):
            j = idx[a]
            d0, d1, d2 = q[j, 0] - cx, q[j, 1] - cy, q[j, 2] - cz
            if abs(nx * d0 + ny * d1 + nz * d2) > tol:
                flat = False
                break
            ea = ax * d0 + ay * d1 + az * d2
            eb = bx * d0 + by * d1 + bz * d2
            lo_a, hi_a = min(lo_a, ea), max(hi_a, ea)
            lo_b, hi_b = min(lo_b, eb), max(hi_b, eb)
        if not flat or hi_a - lo_a < min_extent or hi_b - lo_b < min_extent:
            continue
        if abs(nx * (wx - cx) + ny * (wy - cy) + nz * (wz - cz)) > tol:
            continue
        clear = True
        for a in range(k, len(q)):  # no range sample in front of the plane
            j = idx[a]
            if nx * (q[j, 0] - cx) + ny * (q[j, 1] - cy) + nz * (q[j, 2] - cz) < -tol:
                clear = False
                break
        distance = side - 2.0 * tol
        if not clear or distance <= 0.0:
            continue
        ta, tb = 4.0 * tol / (hi_a - lo_a), 4.0 * tol / (hi_b - lo_b)
        square = np.cos(angle + np.arctan(max(ta, tb)))
        foot = False
        for f in range(len(feet)):
            fx, fy, fz = feet[f, 0] - cx, feet[f, 1] - cy, feet[f, 2] - cz
            ux, uy, uz = feet[f, 0] - wx, feet[f, 1] - wy, feet[f, 2] - wz
            if (
                ux * ux + uy * uy + uz * uz <= r2
                and abs(nx * fx + ny * fy + nz * fz) <= tol
                and nx * foot_dirs[f, 0] + ny * foot_dirs[f, 1] + nz * foot_dirs[f, 2] >= square
            ):
                foot = True
                break
        if not foot:
            continue
        out[i, 0] = 1.0
        out[i, 1], out[i, 2], out[i, 3] = nx, ny, nz
        out[i, 4], out[i, 5], out[i, 6] = ax, ay, az
        out[i, 7], out[i, 8] = ta, tb
        out[i, 9] = distance


@jit_inline
def _least_axis(
    s00: float, s01: float, s02: float, s11: float, s12: float, s22: float
) -> tuple[float, float, float]:
    """Unit eigenvector of the smallest eigenvalue of the symmetric 3 × 3 matrix with
    entries ``s`` (a scatter matrix), ``(0, 0, 0)`` when it is not defined (two smallest
    eigenvalues alike, or a zero matrix). The eigenvalues in closed form (the
    trigonometric solution of the characteristic cubic), the vector as the largest
    cross product of two rows of ``S − λ·I``."""
    q = (s00 + s11 + s22) / 3.0
    off = s01 * s01 + s02 * s02 + s12 * s12
    p2 = (s00 - q) ** 2 + (s11 - q) ** 2 + (s22 - q) ** 2 + 2.0 * off
    if not p2 > 0.0:
        return 0.0, 0.0, 0.0
    pp = np.sqrt(p2 / 6.0)
    b00, b11, b22 = (s00 - q) / pp, (s11 - q) / pp, (s22 - q) / pp
    b01, b02, b12 = s01 / pp, s02 / pp, s12 / pp
    det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02)
    det += b02 * (b01 * b12 - b11 * b02)
    r = min(max(0.5 * det, -1.0), 1.0)
    lam = q + 2.0 * pp * np.cos(np.arccos(r) / 3.0 + 2.0 * np.pi / 3.0)  # the smallest
    m00, m11, m22 = s00 - lam, s11 - lam, s22 - lam
    # rows (m00, s01, s02), (s01, m11, s12), (s02, s12, m22); their pairwise crosses
    ax, ay, az = s01 * s12 - s02 * m11, s02 * s01 - m00 * s12, m00 * m11 - s01 * s01
    bx, by, bz = s01 * m22 - s02 * s12, s02 * s02 - m00 * m22, m00 * s12 - s01 * s02
    cx, cy, cz = m11 * m22 - s12 * s12, s12 * s02 - s01 * m22, s01 * s12 - m11 * s02
    na = ax * ax + ay * ay + az * az
    nb = bx * bx + by * by + bz * bz
    nc = cx * cx + cy * cy + cz * cz
    if na >= nb and na >= nc:
        vx, vy, vz, n2 = ax, ay, az, na
    elif nb >= nc:
        vx, vy, vz, n2 = bx, by, bz, nb
    else:
        vx, vy, vz, n2 = cx, cy, cz, nc
    if not n2 > 1e-24 * p2 * p2:  # the two smallest eigenvalues alike: no single normal
        return 0.0, 0.0, 0.0
    n = np.sqrt(n2)
    return vx / n, vy / n, vz / n
