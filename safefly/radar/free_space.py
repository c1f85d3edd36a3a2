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

Cost: the cell offsets within reach of any sensor, their positions and per-sensor
circumscribing-cone thresholds are precomputed once per array geometry; a scan is a few
vectorised numpy passes (``python benchmarks/free_space_speed.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.errors import ConfigError, InputError
from safefly.radar.geometry import build_pyramids
from safefly.radar.scan import RadarScan, SensorSpec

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
        A reading older than this at scan time never marks free and its derived range is
        the worst case [s] (> 0; the filter's own ``stale_timeout``).
    floor : float
        Reported ranges of detecting sectors are at least this [m] (>= 0). ``0`` reports
        the raw bound; ``d_safe + radius`` reproduces boolean mode when nothing is known.
    """

    cell: float = 0.25
    ttl: float = 10.0
    stale_timeout: float = 0.25
    floor: float = 0.0

    def __post_init__(self) -> None:
        for name in ("cell", "ttl", "stale_timeout", "floor"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
                raise ConfigError(f"FreeSpaceConfig.{name} must be a finite number, got {val!r}")
            object.__setattr__(self, name, float(val))
        if not 0.05 <= self.cell <= 2.0:
            raise ConfigError(f"FreeSpaceConfig.cell must be in [0.05, 2] m, got {self.cell}")
        for name in ("ttl", "stale_timeout"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"FreeSpaceConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.floor < 0:
            raise ConfigError(f"FreeSpaceConfig.floor must be >= 0, got {self.floor}")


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
    normals: np.ndarray  # (S, 4, 3) body-frame outward unit normals of the pyramid faces
    max_range: np.ndarray  # (S,) [m]
    col_x: np.ndarray  # (C,) int column offsets from the drone's cell
    col_y: np.ndarray  # (C,)


def _ragged(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Expand inclusive integer intervals ``[lo, hi]`` (C,): (column index, value) per item."""
    counts = np.maximum(hi - lo + 1, 0)
    total = int(counts.sum())
    col = np.repeat(np.arange(len(lo)), counts)
    start = np.cumsum(counts) - counts
    val = lo[col] + (np.arange(total) - start[col])
    return col, val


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
    ``max_range`` (about ``π(R/cell)²`` columns, vectorised over sensors and columns) and
    expands only the passing cells. The result is the same set as the 8-corner test per
    cell (``tests/test_free_space.py`` checks it against brute force).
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

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget every free mark."""
        self._free_until.fill(-np.inf)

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
        key = _geometry_key(sensors)
        g = self._geom
        if g is not None and g.key == key:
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
        geom = _Geometry(
            key=key,
            normals=np.array(build_pyramids(sensors).normals),
            max_range=np.array([s.max_range for s in sensors], dtype=float),
            col_x=ox[keep].astype(np.int64),
            col_y=oy[keep].astype(np.int64),
        )
        self._geom = geom
        return geom

    def _intervals(
        self,
        normals_w: np.ndarray,
        rmax: np.ndarray,
        cx: np.ndarray,
        cy: np.ndarray,
        dz: float,
        inside: bool,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per sensor and column, the interval of height offsets ``k`` of passing cells.

        Parameters
        ----------
        normals_w : ndarray, shape (s, 4, 3)
            World-frame face normals of the sensors.
        rmax : ndarray, shape (s,)
            Their ranges [m].
        cx, cy : ndarray, shape (C,)
            Column centres relative to the drone [m].
        dz : float
            Height of the drone cell's centre relative to the drone [m]; a cell ``k``
            above has ``c_z = k·cell + dz``.
        inside : bool
            True: cells entirely inside the field of view (marking); False: a superset
            of the cells that meet it (bounding).

        Returns
        -------
        lo, hi : ndarray of int, shape (s, C)
            Inclusive bounds (empty where ``lo > hi``).
        """
        cell = self.config.cell
        h = 0.5 * cell
        l1 = h * np.abs(normals_w).sum(axis=2)  # (s, 4)
        lin = normals_w[:, :, 0, None] * cx + normals_w[:, :, 1, None] * cy  # (s, 4, C)
        if inside:
            rhs = -lin - (l1 + _EPS)[:, :, None]
        else:
            rhs = -lin + (l1 + _EPS)[:, :, None]
        az = normals_w[:, :, 2, None]  # (s, 4, 1)
        up = az > 1e-12
        down = az < -1e-12
        safe = np.where(up | down, az, 1.0)
        zb = rhs / safe
        zhi = np.where(up, zb, np.inf).min(axis=1)
        zlo = np.where(down, zb, -np.inf).max(axis=1)
        flat_fail = (~(up | down) & (rhs < 0)).any(axis=1)  # (s, C)
        acx, acy = np.abs(cx), np.abs(cy)
        if inside:
            rem = ((rmax - _EPS) ** 2)[:, None] - ((acx + h) ** 2 + (acy + h) ** 2)
            zmax = np.sqrt(np.maximum(rem, 0.0)) - h
        else:
            near_xy = np.maximum(acx - h, 0.0) ** 2 + np.maximum(acy - h, 0.0) ** 2
            rem = (rmax**2)[:, None] - near_xy
            zmax = np.sqrt(np.maximum(rem, 0.0)) + h
        zhi = np.minimum(zhi, zmax)
        zlo = np.maximum(zlo, -zmax)
        bad = flat_fail | (rem < 0) | (zlo > zhi)
        with np.errstate(invalid="ignore"):
            lo = np.ceil((zlo - dz) / cell)
            hi = np.floor((zhi - dz) / cell)
        lo = np.where(bad, 1, np.clip(lo, -1e6, 1e6)).astype(np.int64)
        hi = np.where(bad, 0, np.clip(hi, -1e6, 1e6)).astype(np.int64)
        return lo, hi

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

        Raises
        ------
        InputError
            Not a boolean :class:`RadarScan`, inconsistent field shapes, a non-finite
            rotation, time or position, or a sensor with half-angles >= 90°.
        """
        p, rot, t, ages = self._checked(scan, position)
        geom = self._geometry(scan.sensors)
        cfg = self.config
        cell = cfg.cell
        h = 0.5 * cell
        nx, ny, nz = self.shape
        detected = np.asarray(scan.detected, dtype=bool)
        healthy = np.asarray(scan.healthy, dtype=bool)
        fresh = healthy & (np.abs(ages) <= cfg.stale_timeout)
        stamps = np.asarray(scan.stamps, dtype=float)
        n = scan.n
        in_tank = bool(np.all(p >= 0.0) and np.all(p < self.extent))

        i0 = np.floor(p / cell).astype(np.int64)
        delta = (i0 + 0.5) * cell - p  # drone-cell centre relative to the drone [m]
        cx = geom.col_x * cell + delta[0]
        cy = geom.col_y * cell + delta[1]
        gx, gy = i0[0] + geom.col_x, i0[1] + geom.col_y
        col_ok = (gx >= 0) & (gx < nx) & (gy >= 0) & (gy < ny)
        col_flat = (np.clip(gx, 0, nx - 1) * ny + np.clip(gy, 0, ny - 1)) * nz
        normals_w = geom.normals @ rot.T  # (S, 4, 3)
        fu = self._free_until
        kz_min, kz_max = -int(i0[2]), nz - 1 - int(i0[2])  # grid layers, as offsets

        marked = 0
        empty = np.flatnonzero(fresh & ~detected) if in_tank else np.zeros(0, dtype=np.int64)
        if empty.size:
            lo, hi = self._intervals(
                normals_w[empty], geom.max_range[empty], cx, cy, float(delta[2]), True
            )
            lo = np.where(col_ok, np.maximum(lo, kz_min), 1)
            hi = np.where(col_ok, np.minimum(hi, kz_max), 0)
            for row, s in enumerate(empty.tolist()):
                col, kz = _ragged(lo[row], hi[row])
                if kz.size:
                    flat = col_flat[col] + (kz - kz_min)
                    fu[flat] = np.maximum(fu[flat], stamps[s] + cfg.ttl)
                    marked += int(kz.size)

        bounds = np.full(n, np.inf)
        bounds[~healthy] = np.nan
        stale = healthy & ~fresh
        bounds[stale] = 0.0
        derived = fresh & detected
        det = np.flatnonzero(derived)
        if det.size and not in_tank:
            bounds[det] = 0.0
        elif det.size:
            lo, hi = self._intervals(
                normals_w[det], geom.max_range[det], cx, cy, float(delta[2]), False
            )
            # cells just outside the grid are never free and nearer than any farther one
            lo = np.maximum(lo, kz_min - 1)
            hi = np.minimum(hi, kz_max + 1)
            near_xy = np.maximum(np.abs(cx) - h, 0.0) ** 2 + np.maximum(np.abs(cy) - h, 0.0) ** 2
            for row, s in enumerate(det.tolist()):
                col, kz = _ragged(lo[row], hi[row])
                rm = float(geom.max_range[s])
                if not kz.size:  # nothing meets the field of view: cannot happen, be safe
                    bounds[s] = 0.0
                    continue
                valid = col_ok[col] & (kz >= kz_min) & (kz <= kz_max)
                flat = col_flat[col] + np.clip(kz - kz_min, 0, nz - 1)
                free = valid & (fu[flat] >= t)
                cz = np.maximum(np.abs(kz * cell + delta[2]) - h, 0.0)
                d2 = near_xy[col] + cz * cz
                blocked = d2[~free]
                # every meeting cell free: a moving object or a false return, assume the worst
                bounds[s] = min(math.sqrt(float(blocked.min())), rm) if blocked.size else 0.0

        ranges = bounds.copy()
        lifted = derived | stale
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
        if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
            raise InputError(f"scan.rotation must be a finite (3, 3) array, got {np.shape(rot)}")
        try:
            t = float(scan.t)
        except (TypeError, ValueError) as exc:
            raise InputError(f"scan.t must be a number, got {scan.t!r}") from exc
        if not math.isfinite(t):
            raise InputError(f"scan.t must be finite, got {t}")
        stamps = np.asarray(scan.stamps, dtype=float)
        if not np.all(np.isfinite(stamps)):
            raise InputError("scan.stamps must be finite")
        try:
            p = np.asarray(position, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise InputError(f"position must be 3 finite numbers [m], got {position!r}") from exc
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InputError(f"position must be 3 finite numbers [m], got {position!r}")
        return p, rot, t, t - stamps
