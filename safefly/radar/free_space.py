"""Free-space memory: turns a moving boolean radar into conservative range readings.

A ``boolean`` sensor (thesis §4.2.2) only says "something within ``max_range`` in my
field of view". A healthy, fresh sensor that reports *nothing* proves more: its whole
field of view ``F`` (the convex pyramid of :mod:`safefly.radar.scan` cut by the ball of
radius ``max_range``) holds no surface at that instant. :class:`FreeSpaceMemory` keeps a
world-frame voxel grid over the tank of cells that are *certainly free*:

* a cell is marked free (stamped with ``stamp + ttl``, its "free-until" time) only when
  it lies entirely inside ``F`` of an empty, healthy, fresh sensor. ``F`` is convex, so
  this holds iff all 8 corners are in ``F``; per bounding plane ``a·x <= 0`` of the
  pyramid that is ``a·c + h·‖a‖₁ <= 0`` (``c`` centre, ``h`` half edge, world frame),
  and for the ball it is the farthest corner's distance ``<= max_range``;
* for a sensor that *does* detect, a static surface point ``q`` lies in ``F`` but in no
  certainly-free cell (a free cell was inside an empty ``F`` earlier, which then held no
  surface). So ``‖q‖ >= min over cells C that are not free and meet F of dist(0, C)``: a
  rigorous lower bound of the true range. Cells meeting ``F`` are over-approximated
  (``a·c <= h·‖a‖₁`` for every plane and ``dist(0, C) <= max_range``), which only lowers
  the bound; ``dist(0, C)`` is the exact distance to the cell's nearest point;
* cells outside the grid (outside the tank) are never free, marks expire after ``ttl``
  (moving things, pose drift), unhealthy or stale sensors never mark anything.

Without history (the first scan, or a detection with no free cells around) the bound is
``0``; :class:`FreeSpaceConfig` ``floor`` lifts reported ranges to at least that value
(the controllers use ``d_safe + radius``, which is exactly the boolean filter's present
worst case "blocked at the margin"), so the memory never makes the filter *more*
restrictive than plain boolean mode.

Assumptions: static obstacles, no missed detections (a missed detection would mark an
occupied cell free), and the pose (position, ``scan.rotation``) is known; a GPS-free drone
uses odometry, whose drift over ``ttl`` must stay below the cell size.

Cost: the grid columns within reach of any sensor and their positions are precomputed
once per array geometry; a scan is one compiled (numba) sweep over the sensors' columns
and cells (``python benchmarks/free_space_speed.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.errors import ConfigError, InputError
from safefly.jit import jit, kernel_array
from safefly.radar.geometry import build_pyramids
from safefly.radar.scan import RadarScan, SensorSpec
from safefly.validation import check_numbers

_EPS = 1e-9
_MAX_CELLS = 50_000_000


@dataclass(frozen=True)
class FreeSpaceConfig:
    """Parameters of :class:`FreeSpaceMemory`.

    Attributes
    ----------
    cell : float
        Voxel edge [m], in [0.05, 2].
    ttl : float
        A free mark is forgotten this long after the reading that made it [s] (> 0).
    stale_timeout : float
        A reading older than this at scan time is stale: its derived range is the worst
        case [s] (> 0; the filter's own ``stale_timeout``).
    mark_age : float
        Only readings at most this old at scan time mark cells free [s] (>= 0). The
        field of view is placed at the scan-time pose, so an older reading would mark
        the cone of a pose the drone no longer has; the simulator's fresh readings are
        stamped at the scan time (age 0).
    floor : float
        Reported ranges of detecting sectors are at least this [m] (>= 0). ``0`` reports
        the raw bound; ``d_safe + radius`` reproduces boolean mode when nothing is known.
    """

    cell: float = 0.25
    ttl: float = 10.0
    stale_timeout: float = 0.25
    mark_age: float = 0.0
    floor: float = 0.0

    def __post_init__(self) -> None:
        names = ("cell", "ttl", "stale_timeout", "mark_age", "floor")
        check_numbers(self, "FreeSpaceConfig", names[:3], names[3:])
        for name in names:
            object.__setattr__(self, name, float(getattr(self, name)))
        if not 0.05 <= self.cell <= 2.0:
            raise ConfigError(f"FreeSpaceConfig.cell must be in [0.05, 2] m, got {self.cell}")


@dataclass(frozen=True)
class DerivedScan:
    """A boolean scan converted by :meth:`FreeSpaceMemory.update`.

    Attributes
    ----------
    scan : RadarScan
        ``range``-mode scan: same sensors, rotation, ``t``, ``detected``, stamps and health
        flags; ranges = ``max(bound, floor)`` (capped at ``max_range``) for detecting
        sensors, ``inf`` for empty fresh ones, ``nan`` for unhealthy ones, ``max(0, floor)``
        for stale ones [m], shape (n,).
    bounds : ndarray, shape (n,)
        The rigorous lower bounds [m] before ``floor`` (``inf`` empty, ``nan`` unhealthy,
        ``0`` stale).
    derived : ndarray of bool, shape (n,)
        The sensor's range was derived from the memory (detecting, healthy, fresh).
    marked : int
        Cells marked free by this scan (counted with repetitions across sensors).
    """

    scan: RadarScan
    bounds: np.ndarray
    derived: np.ndarray
    marked: int


def _geometry_key(sensors: tuple[SensorSpec, ...]) -> tuple[tuple[float, ...], ...]:
    return tuple(
        (*np.asarray(s.boresight, dtype=float).tolist(), s.half_width, s.half_height, s.max_range)
        for s in sensors
    )


@dataclass(frozen=True)
class _Geometry:
    """Per-array precomputation: body-frame planes and the grid columns within reach."""

    key: tuple[tuple[float, ...], ...]
    # (S, 8, 3) body frame: the outward unit normals of the pyramid faces, then its unit
    # edge rays
    both: np.ndarray
    max_range: np.ndarray  # (S,) [m]
    col_x: np.ndarray  # (C,) int column offsets from the drone's cell
    col_y: np.ndarray  # (C,)
    col_pxy: np.ndarray  # (2, C) column offset centres [m]
    col_rmin: np.ndarray  # (C,) min horizontal distance of any point of the column [m]
    spread: float  # every point of a column is within this of its offset centre [m]
    col_flat: np.ndarray  # (C,) flat grid-index offset of each column's bottom cell
    col_all: np.ndarray  # (C,) True: every column in the grid (when the ball stays in it)
    reach: int  # max |column offset| [cells]


class FreeSpaceMemory:
    """World-frame memory of certainly-free cells fed by boolean scans.

    Parameters
    ----------
    extent : array_like, shape (3,)
        Tank size [m]; the grid covers ``[0, extent]`` (the tank corner is the origin).
    config : FreeSpaceConfig, optional
        Cell size, ``ttl``, stale timeout and reported-range floor.

    Raises
    ------
    ConfigError
        Bad ``extent`` or ``config``, or a grid of more than 5·10⁷ cells.

    Notes
    -----
    Both per-cell tests are linear in the cell centre's height ``c_z`` for fixed
    ``(c_x, c_y)``, so the cells of one grid column that pass form an interval of ``c_z``:
    each face ``a·c ± h‖a‖₁ <= 0`` bounds ``a_z·c_z`` and the ball bounds ``|c_z|``. The
    memory therefore solves, per sensor, one interval per column of the grid within
    ``max_range`` (about ``π(R/cell)²`` columns; those outside the sensor's horizontal
    wedge are skipped first) and visits only the passing cells. The result is the same set
    as the 8-corner test per cell (``tests/test_free_space.py`` checks it against brute
    force).
    """

    def __init__(self, extent: object, config: FreeSpaceConfig | None = None) -> None:
        cfg = FreeSpaceConfig() if config is None else config
        if not isinstance(cfg, FreeSpaceConfig):
            raise ConfigError(f"config must be a FreeSpaceConfig, got {type(cfg).__name__}")
        try:
            ext = np.asarray(extent, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"extent must be 3 positive numbers [m], got {extent!r}") from exc
        if ext.shape != (3,) or not np.all(np.isfinite(ext)) or np.any(ext <= 0):
            raise ConfigError(f"extent must be 3 positive finite numbers [m], got {extent!r}")
        shape = tuple(math.ceil(e / cfg.cell - 1e-9) for e in ext.tolist())
        if math.prod(shape) > _MAX_CELLS:
            raise ConfigError(
                f"extent {ext.tolist()} with cell {cfg.cell} m gives {math.prod(shape)} cells "
                f"(> {_MAX_CELLS}); use a larger FreeSpaceConfig.cell"
            )
        self.config = cfg
        self.extent = ext
        self.shape: tuple[int, int, int] = (shape[0], shape[1], shape[2])
        self._free_until = np.full(math.prod(shape), -np.inf)
        self._geom: _Geometry | None = None
        self._sensors: tuple[SensorSpec, ...] | None = None
        self._last_t = -math.inf

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget every free mark."""
        self._free_until.fill(-np.inf)
        self._last_t = -math.inf

    def free_until(self) -> np.ndarray:
        """Read-only view of the free-until times [s], shape ``self.shape``."""
        view = self._free_until.reshape(self.shape).view()
        view.setflags(write=False)
        return view

    def is_free(self, points: np.ndarray, t: float) -> np.ndarray:
        """Whether the cells containing ``points`` (k, 3) [m] are certainly free at ``t`` [s].

        Points outside the grid are not free. Returns a bool array, shape (k,).
        """
        q = np.asarray(points, dtype=float).reshape(-1, 3)
        ii = np.floor(q / self.config.cell).astype(np.int64)
        ok = np.all((ii >= 0) & (ii < np.array(self.shape)), axis=1)
        out = np.zeros(len(q), dtype=bool)
        flat = np.ravel_multi_index(tuple(ii[ok].T), self.shape)
        out[ok] = self._free_until[flat] >= t
        return out

    # ------------------------------------------------------------------ geometry
    def _geometry(self, sensors: tuple[SensorSpec, ...]) -> _Geometry:
        g = self._geom
        if g is not None and sensors is self._sensors:
            return g
        key = _geometry_key(sensors)
        if g is not None and g.key == key:
            self._sensors = sensors
            return g
        for s in sensors:
            if not (0 < s.half_width < math.pi / 2 and 0 < s.half_height < math.pi / 2):
                raise InputError(
                    f"sensor {s.name!r}: half-angles must be in (0, 90°) for a convex field "
                    f"of view, got {s.half_width}, {s.half_height} rad"
                )
            if not (math.isfinite(s.max_range) and s.max_range > 0):
                raise InputError(f"sensor {s.name!r}: max_range must be > 0, got {s.max_range}")
        cell = self.config.cell
        rmax = max(s.max_range for s in sensors)
        n = math.ceil(rmax / cell) + 2
        ax = np.arange(-n, n + 1)
        ox, oy = (a.ravel() for a in np.meshgrid(ax, ax, indexing="ij"))
        # nearest point of the column for any drone position inside its cell: (|o| - 1)·cell
        gap = np.maximum(np.abs(ox) - 1, 0) ** 2 + np.maximum(np.abs(oy) - 1, 0) ** 2
        keep = gap * cell * cell <= rmax * rmax
        ox, oy = ox[keep], oy[keep]
        # every point of a column lies within 2·√2·h (h = cell/2) of its offset's centre,
        # whatever the drone's position inside its own cell
        r0 = np.hypot(ox, oy) * cell
        spread = math.sqrt(2.0) * cell
        pyr = build_pyramids(sensors)
        geom = _Geometry(
            key=key,
            both=np.concatenate([pyr.normals, pyr.edges], axis=1),
            max_range=np.array([s.max_range for s in sensors], dtype=float),
            col_x=ox.astype(np.int64),
            col_y=oy.astype(np.int64),
            col_pxy=np.stack([ox * cell, oy * cell]).astype(float),
            col_rmin=np.maximum(r0 - spread, 0.0),
            spread=spread + 1e-9,
            col_flat=(ox * self.shape[1] + oy) * self.shape[2],
            col_all=np.ones(len(ox), dtype=bool),
            reach=int(np.abs(np.concatenate([ox, oy])).max()),
        )
        self._geom = geom
        self._sensors = sensors
        return geom

    @staticmethod
    def _wedges(
        geom: _Geometry, edges_w: np.ndarray, normals_z: np.ndarray, sensors: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The column test of each sensor: a superset of the columns that can meet its
        field of view.

        From the horizontal projection of the world-frame pyramid: a pyramid that
        contains no vertical direction projects into the 2-D wedge of its projected edge
        rays (a column meets it only if its offset centre lies within ``spread`` of both
        bounding half-planes), one that does into the disc of radius
        ``max_range·max sin(edge angle from vertical)`` (on a great-circle arc that angle
        peaks at an end).

        Parameters
        ----------
        geom : _Geometry
            The array's precomputation.
        edges_w : ndarray, shape (s, 4, 3)
            World-frame edge rays of the sensors.
        normals_z : ndarray, shape (s, 4)
            Vertical components of their world-frame face normals.
        sensors : ndarray of int, shape (s,)
            Sensor indices.

        Returns
        -------
        sides : ndarray, shape (s, 2, 2)
            Per sensor the inward normals ``k`` of the wedge's two half-planes: a column
            centre ``o`` (2,) passes if ``min(k₀·o, k₁·o) >= margin``.
        margin : ndarray, shape (s,)
            ``−spread``, or ``−inf`` where the wedge is everything.
        reach : ndarray, shape (s,)
            A column passes only if ``col_rmin <= reach`` [m].
        """
        k = len(sensors)
        sides, margin, reach = np.empty((k, 2, 2)), np.empty(k), np.empty(k)
        _wedge_tests(
            kernel_array(edges_w),
            kernel_array(normals_z),
            geom.max_range[sensors],
            geom.spread,
            sides,
            margin,
            reach,
        )
        return sides, margin, reach

    # ------------------------------------------------------------------ per scan
    def update(self, scan: RadarScan, position: np.ndarray) -> DerivedScan:
        """Mark the empty sensors' fields of view free, then bound the detecting sensors.

        Parameters
        ----------
        scan : RadarScan
            A ``boolean`` scan (its ``rotation`` is the body-to-world rotation at scan time).
        position : ndarray, shape (3,)
            Drone centre at scan time, world frame [m].

        Returns
        -------
        DerivedScan
            The ``range``-mode scan and the raw bounds.

        Notes
        -----
        A scan older than the previous one (time went back: a new run without
        :meth:`reset`) first forgets every mark; forgetting is always conservative.

        Raises
        ------
        InputError
            Not a boolean :class:`RadarScan`, inconsistent field shapes, a non-finite
            rotation, time or position, or a sensor with half-angles >= 90°.
        """
        p, rot, t, ages = self._checked(scan, position)
        if t < self._last_t:  # time went back: a new run without reset(), forget it all
            self.reset()
        self._last_t = t
        geom = self._geometry(scan.sensors)
        cfg = self.config
        cell = cfg.cell
        nx, ny, nz = self.shape
        stamps = np.asarray(scan.stamps, dtype=float)
        n = scan.n
        (px, py, pz), (ex, ey, ez) = p.tolist(), self.extent.tolist()
        in_tank = 0.0 <= px < ex and 0.0 <= py < ey and 0.0 <= pz < ez
        bounds, derived, lifted = np.empty(n), np.empty(n, dtype=bool), np.empty(n, dtype=bool)
        used, n_mark, until = _classify(
            kernel_array(ages),
            kernel_array(scan.healthy, np.bool_),
            kernel_array(scan.detected, np.bool_),
            kernel_array(stamps),
            cfg.stale_timeout,
            cfg.mark_age,
            cfg.ttl,
            in_tank,
            bounds,
            derived,
            lifted,
        )

        i0 = np.floor(p / cell).astype(np.int64)
        delta = (i0 + 0.5) * cell - p  # drone-cell centre relative to the drone [m]
        dz = float(delta[2])
        both = geom.both @ rot.T  # (S, 8, 3)
        normals_t = np.ascontiguousarray(both[:, :4].transpose(2, 1, 0))  # (3, 4, S)
        fu = self._free_until
        kz_min, kz_max = -int(i0[2]), nz - 1 - int(i0[2])  # grid layers, as offsets

        marked = 0
        if used.size:
            sides, margin, reach = self._wedges(geom, both[used, 4:], both[used, :4, 2], used)
            r = geom.reach
            col_ok = geom.col_all
            if not (r <= i0[0] < nx - r and r <= i0[1] < ny - r):  # ball leaves the grid
                gx, gy = i0[0] + geom.col_x, i0[1] + geom.col_y
                col_ok = (gx >= 0) & (gx < nx) & (gy >= 0) & (gy < ny)
            marked, best = _sweep(
                normals_t,
                geom.max_range,
                used,
                n_mark,
                sides,
                margin,
                reach,
                geom.col_pxy,
                geom.col_rmin,
                col_ok,
                geom.col_pxy[0] + delta[0],
                geom.col_pxy[1] + delta[1],
                geom.col_flat,
                (int(i0[0]) * ny + int(i0[1])) * nz + int(i0[2]),
                dz,
                cell,
                kz_min,
                kz_max,
                fu,
                until,
                t,
            )
            # every meeting cell free: a moving object or a false return, assume the worst
            for k, s in enumerate(used[n_mark:].tolist()):
                b = best[k]
                bounds[s] = min(math.sqrt(b), geom.max_range[s]) if math.isfinite(b) else 0.0

        ranges = bounds.copy()
        ranges[lifted] = np.minimum(np.maximum(ranges[lifted], cfg.floor), geom.max_range[lifted])
        ranges.setflags(write=False)
        bounds.setflags(write=False)
        derived.setflags(write=False)
        out = RadarScan(
            t=t,
            mode="range",
            sensors=scan.sensors,
            rotation=rot,
            detected=scan.detected,
            ranges=ranges,
            stamps=scan.stamps,
            healthy=scan.healthy,
        )
        return DerivedScan(out, bounds, derived, marked)

    @staticmethod
    def _checked(
        scan: RadarScan, position: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        if not isinstance(scan, RadarScan):
            raise InputError(f"scan must be a RadarScan, got {type(scan).__name__}")
        if scan.mode != "boolean":
            raise InputError(f"FreeSpaceMemory takes boolean scans, got mode {scan.mode!r}")
        n = len(scan.sensors)
        if n == 0:
            raise InputError("scan has no sensors")
        for name in ("detected", "stamps", "healthy"):
            shape = np.shape(getattr(scan, name))
            if shape != (n,):
                raise InputError(f"scan.{name} has shape {shape}, expected ({n},)")
        rot = np.asarray(scan.rotation, dtype=float)
        # a sum is finite iff every entry is (entries near 1e308 count as not finite)
        if rot.shape != (3, 3) or not math.isfinite(sum(rot.ravel().tolist())):
            raise InputError(f"scan.rotation must be a finite (3, 3) array, got {np.shape(rot)}")
        try:
            t = float(scan.t)
        except (TypeError, ValueError) as exc:
            raise InputError(f"scan.t must be a number, got {scan.t!r}") from exc
        if not math.isfinite(t):
            raise InputError(f"scan.t must be finite, got {t}")
        stamps = np.asarray(scan.stamps, dtype=float)
        if not math.isfinite(sum(stamps.tolist())):
            raise InputError("scan.stamps must be finite")
        try:
            p = np.asarray(position, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise InputError(f"position must be 3 finite numbers [m], got {position!r}") from exc
        if p.shape != (3,) or not math.isfinite(sum(p.tolist())):
            raise InputError(f"position must be 3 finite numbers [m], got {position!r}")
        return p, rot, t, t - stamps


@jit
def _classify(
    ages: np.ndarray,
    healthy: np.ndarray,
    detected: np.ndarray,
    stamps: np.ndarray,
    stale_timeout: float,
    mark_age: float,
    ttl: float,
    in_tank: bool,
    bounds: np.ndarray,
    derived: np.ndarray,
    lifted: np.ndarray,
) -> tuple[np.ndarray, int, np.ndarray]:
    """Each sensor's part in :meth:`FreeSpaceMemory.update`, compiled. Fresh: healthy and
    ``|age| ≤ stale_timeout``; a fresh detection is *derived* (bounded by the sweep), a
    fresh, current (``|age| ≤ mark_age``) empty reading marks its field free; inside the
    tank only. Writes ``bounds`` (n,) (``nan`` dead, 0 stale or derived, else ``inf``),
    ``derived`` and ``lifted`` (derived or stale: raised to the floor later). Returns the
    sensors the sweep uses (the marking ones first), how many mark, and until when each
    marking one keeps its cells free (``stamp + ttl``) [s]."""
    n = len(ages)
    used = np.empty(n, dtype=np.int64)
    n_mark = 0
    for i in range(n):
        fresh = healthy[i] and abs(ages[i]) <= stale_timeout
        derived[i] = fresh and detected[i]
        lifted[i] = derived[i] or (healthy[i] and not fresh)
        bounds[i] = np.inf if fresh and not detected[i] else 0.0
        if not healthy[i]:
            bounds[i] = np.nan
        if in_tank and fresh and abs(ages[i]) <= mark_age and not detected[i]:
            used[n_mark] = i
            n_mark += 1
    until = np.empty(n_mark)
    for u in range(n_mark):
        until[u] = stamps[used[u]] + ttl
    k = n_mark
    if in_tank:
        for i in range(n):
            if derived[i]:
                used[k] = i
                k += 1
    return used[:k], n_mark, until


@jit
def _wedge_tests(
    edges_w: np.ndarray,
    normals_z: np.ndarray,
    max_range: np.ndarray,
    spread: float,
    sides: np.ndarray,
    margin: np.ndarray,
    reach: np.ndarray,
) -> None:
    """:meth:`FreeSpaceMemory._wedges`, compiled: per sensor ``u`` the wedge of the
    azimuths of its four edge rays ``edges_w[u]`` (relative to the first, in
    ``[−π, π)``), into ``sides[u]``, ``margin[u]`` and ``reach[u]``."""
    for u in range(edges_w.shape[0]):
        nz_max, nz_min = -np.inf, np.inf
        exy_min, exy_max = np.inf, -np.inf
        for f in range(4):
            nz_max = max(nz_max, normals_z[u, f])
            nz_min = min(nz_min, normals_z[u, f])
            exy = np.hypot(edges_w[u, f, 0], edges_w[u, f, 1])
            exy_min, exy_max = min(exy_min, exy), max(exy_max, exy)
        vertical = nz_max <= 1e-9 or nz_min >= -1e-9 or exy_min < 1e-6
        az0 = np.arctan2(edges_w[u, 0, 1], edges_w[u, 0, 0])
        lo, hi = np.inf, -np.inf
        for f in range(4):
            az = np.arctan2(edges_w[u, f, 1], edges_w[u, f, 0])
            rel = (az - az0 + np.pi) % (2.0 * np.pi) - np.pi
            lo, hi = min(lo, rel), max(hi, rel)
        a1, a2 = az0 + lo, az0 + hi  # the wedge's bounding directions
        everywhere = vertical or hi - lo >= np.pi - 1e-6
        margin[u] = -np.inf if everywhere else -spread
        # signed distances of the column centres left of direction 1 and right of 2
        sides[u, 0, 0], sides[u, 0, 1] = -np.sin(a1), np.cos(a1)
        sides[u, 1, 0], sides[u, 1, 1] = np.sin(a2), -np.cos(a2)
        reach[u] = (max_range[u] * exy_max if vertical else max_range[u]) + 1e-9


@jit
def _sweep(
    normals_t: np.ndarray,
    max_range: np.ndarray,
    used: np.ndarray,
    n_mark: int,
    sides: np.ndarray,
    margin: np.ndarray,
    reach: np.ndarray,
    col_pxy: np.ndarray,
    col_rmin: np.ndarray,
    col_ok: np.ndarray,
    ccx: np.ndarray,
    ccy: np.ndarray,
    col_flat: np.ndarray,
    base: int,
    dz: float,
    cell: float,
    kz_min: int,
    kz_max: int,
    free_until: np.ndarray,
    until: np.ndarray,
    t: float,
) -> tuple[int, np.ndarray]:
    """Mark the first ``n_mark`` sensors of ``used`` free, bound the others (compiled).

    For each (sensor, column) pair that passes the sensor's column test
    (:meth:`FreeSpaceMemory._wedges`; marking only in the grid), the cells of the column that pass
    form an interval of heights (see :class:`FreeSpaceMemory`): marking pairs take the
    cells entirely inside the field of view (farthest corner in every face and the ball),
    bounding pairs a superset of those that meet it (nearest point). A marking pair sets
    ``free_until = max(free_until, until[u])`` on its cells (in the grid only); a bounding
    pair takes the least squared distance to a cell that is not free at ``t`` (cells
    outside the grid are never free).

    Parameters
    ----------
    normals_t : ndarray, shape (3, 4, S)
        World-frame face normals (component, face, sensor).
    max_range : ndarray, shape (S,)
        The sensors' ranges [m].
    used : ndarray of int, shape (U,)
        Sensors, the ``n_mark`` marking ones first.
    sides, margin, reach : ndarray, shapes (U, 2, 2), (U,), (U,)
        Each used sensor's column test.
    col_pxy : ndarray, shape (2, C)
        Column offset centres [m].
    col_rmin : ndarray, shape (C,)
        Least horizontal distance of any point of each column [m].
    col_ok : ndarray of bool, shape (C,)
        Columns inside the grid.
    ccx, ccy : ndarray, shape (C,)
        Column centres relative to the drone [m].
    col_flat : ndarray of int, shape (C,)
        Flat grid offset of each column's bottom cell from the drone's cell.
    base : int
        Flat index of the drone's cell.
    dz : float
        Height of the drone cell's centre relative to the drone [m].
    cell : float
        Cell edge [m].
    kz_min, kz_max : int
        Grid layers as offsets from the drone's cell.
    free_until : ndarray, shape (N,)
        The grid's free-until times [s], updated in place.
    until : ndarray, shape (n_mark,)
        Free-until time each marking sensor gives [s].
    t : float
        Scan time [s].

    Returns
    -------
    marked : int
        Cells marked (with repetitions).
    best : ndarray, shape (U − n_mark,)
        Per bounding sensor the least squared distance to a cell not free [m²] (``inf``:
        every meeting cell free).
    """
    h = 0.5 * cell
    marked = 0
    best = np.full(len(used) - n_mark, np.inf)
    for u in range(len(used)):
        s = used[u]
        mark = u < n_mark
        s_in = 1.0 if mark else -1.0  # +1: farthest corner counts, -1: nearest point
        r_in = max_range[s] - _EPS if mark else max_range[s]
        k_lo = kz_min if mark else kz_min - 1  # bounding sees the layers just outside
        k_hi = kz_max if mark else kz_max + 1
        k0x, k0y, k1x, k1y = sides[u, 0, 0], sides[u, 0, 1], sides[u, 1, 0], sides[u, 1, 1]
        for c in range(len(ccx)):
            if col_rmin[c] > reach[u] or (mark and not col_ok[c]):
                continue
            ox, oy = col_pxy[0, c], col_pxy[1, c]
            if min(k0x * ox + k0y * oy, k1x * ox + k1y * oy) < margin[u]:
                continue
            cx, cy = ccx[c], ccy[c]
            zhi, zlo = np.inf, -np.inf
            for j in range(4):
                ax, ay, az = normals_t[0, j, s], normals_t[1, j, s], normals_t[2, j, s]
                l1 = h * (abs(ax) + abs(ay) + abs(az)) + _EPS
                # face j passes iff a_z·c_z <= rhs
                rhs = -(s_in * l1) - (ax * cx + ay * cy)
                if az > 1e-12:
                    zhi = min(zhi, rhs / az)
                elif az < -1e-12:
                    zlo = max(zlo, rhs / az)
                elif rhs < 0.0:
                    zhi = -np.inf
            ex = max(abs(cx) + s_in * h, 0.0)
            ey = max(abs(cy) + s_in * h, 0.0)
            rem = r_in * r_in - (ex * ex + ey * ey)
            zmax = np.sqrt(max(rem, 0.0)) - s_in * h
            zhi = min(zhi, zmax)
            zlo = max(zlo, -zmax)
            if rem < 0.0 or zlo > zhi:
                continue
            lo = max(int(np.ceil((zlo - dz) / cell)), k_lo)
            hi = min(int(np.floor((zhi - dz) / cell)), k_hi)
            first = base + col_flat[c]
            if mark:
                value = until[u]
                for k in range(lo, hi + 1):
                    if free_until[first + k] < value:
                        free_until[first + k] = value
                marked += max(hi - lo + 1, 0)
                continue
            gx, gy = max(abs(cx) - h, 0.0), max(abs(cy) - h, 0.0)
            dxy = gx * gx + gy * gy
            for k in range(lo, hi + 1):
                if kz_min <= k <= kz_max and col_ok[c] and free_until[first + k] >= t:
                    continue
                ez = max(abs(k * cell + dz) - h, 0.0)
                d2 = dxy + ez * ez
                if d2 < best[u - n_mark]:
                    best[u - n_mark] = d2
    return marked, best
