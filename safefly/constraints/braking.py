"""Braking cones: one block of rows per sensor from its range reading.

Hot path: everything that depends only on the array geometry is tabulated once. The
widening ``δ = asin(radius / d)`` is rounded *up* to a grid of levels ``δ_j = j·step``
(default step 0.25°), and for every sensor and level the body-frame unit corner
directions and bound factors are stored. Per tick the rows are then one table lookup, one
``(m, 3) @ R.T`` product and one multiply. Rounding the widening up is safe: a wider cone
``K' ⊇ K`` has ``sampled(K') ⊆ exact(K') ⊆ exact(K)`` (the margin proof of
:mod:`safefly.constraints.cone` holds for any cone), it only costs at most ``step`` of
extra widening.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from safefly.braking_law import Lag, lagged_range, stop_speed
from safefly.constraints.cone import MAX_HALF_ANGLE, PyramidGrid, sensor_frame
from safefly.constraints.readings import SensorReadings
from safefly.constraints.rows import RowBlock, check_row_outputs
from safefly.errors import ConfigError, InputError
from safefly.jit import jit, jit_inline, kernel_array
from safefly.radar.scan import SensorSpec

#: Default widening quantum [rad].
WIDEN_STEP = math.radians(0.25)
#: Largest number of floats the direction tables may hold (the step grows beyond it).
_TABLE_FLOATS = 1_500_000


class BrakingCone:
    """``u·v ≤ v_stop(d)`` for every direction ``u`` in each sensor's widened pyramid.

    Parameters
    ----------
    sensors : sequence of SensorSpec
        The array geometry (n sensors).
    radius : float
        Body radius [m]; cones are widened by ``asin(radius / d)`` (rounded up to a
        multiple of ``widen_step``).
    n_az, n_el : int
        Grid corners per sensor along its two half-angles (≥ 2 each). Vertical (up/down)
        sensors use ``max(half_width, half_height)`` on both axes.
    widen_step : float, optional
        Widening quantum [rad] (> 0); enlarged automatically if the tables would exceed
        about 12 MB (very fine grids).
    reduce : bool, optional
        Drop grid corners whose rows are implied by the others (same polytope, see
        :attr:`PyramidGrid.essential`). Default True.

    Attributes
    ----------
    k : int
        Rows per sensor (kept corners).
    k_grid : int
        Grid corners per sensor ``n_az·n_el``.
    m : int
        Number of rows ``n·k`` (constant).
    sensor_index : ndarray of int, shape (m,)
        Sensor of each row.
    corner_index : ndarray of int, shape (k,)
        Grid corner (az-major ravel) of each of a sensor's rows.
    """

    kind = "braking"

    def __init__(
        self,
        sensors: Sequence[SensorSpec],
        radius: float,
        n_az: int,
        n_el: int,
        widen_step: float = WIDEN_STEP,
        reduce: bool = True,
    ) -> None:
        if n_az < 2 or n_el < 2:
            raise ConfigError(f"cone_samples must be at least (2, 2), got ({n_az}, {n_el})")
        if not (math.isfinite(widen_step) and widen_step > 0):
            raise ConfigError(f"widen_step must be a positive angle [rad], got {widen_step!r}")
        self.n_az, self.n_el = int(n_az), int(n_el)
        self.radius = float(radius)
        self.n = len(sensors)
        self.grid = PyramidGrid(self.n_az, self.n_el)
        self.k_grid = self.grid.k
        keep = self.grid.essential if reduce else np.ones(self.k_grid, dtype=bool)
        self.corner_index = np.flatnonzero(keep)
        self.k = len(self.corner_index)
        self.frames = np.stack([sensor_frame(s.boresight) for s in sensors])
        vertical = np.array([abs(self.frames[i, 2, 0]) >= 0.9 for i in range(self.n)])
        hw = np.array([s.half_width for s in sensors], dtype=float)
        hh = np.array([s.half_height for s in sensors], dtype=float)
        wide = np.maximum(hw, hh)
        self.half_a = np.where(vertical, wide, hw)
        self.half_b = np.where(vertical, wide, hh)
        self.sensor_index = np.repeat(np.arange(self.n), self.k)
        self._lb = np.full(self.m, -np.inf)
        self._lb.flags.writeable = False
        self._build_tables(float(widen_step))

    @property
    def m(self) -> int:
        """Number of rows (constant): ``n·k``."""
        return self.n * self.k

    def _build_tables(self, step: float) -> None:
        n = self.n
        n_lv = math.ceil(0.5 * math.pi / step) + 1
        per_level = n * (self.k_grid * 3 + self.k * 4)
        if n_lv * per_level > _TABLE_FLOATS:
            n_lv = max(_TABLE_FLOATS // per_level, 16)
            step = 0.5 * math.pi / (n_lv - 1)
        self.widen_step = step
        # Levels sorted by increasing range: delta decreasing from pi/2 to 0.
        deltas = np.minimum(np.arange(n_lv - 1, -1, -1) * step, 0.5 * math.pi)
        with np.errstate(divide="ignore"):
            edges = np.where(deltas > 0, self.radius / np.sin(deltas), np.inf)
        if self.radius <= 0:
            deltas, edges = np.zeros(1), np.zeros(1)
        self._deltas = deltas
        # The first level (widening pi/2) also takes every range below ``radius``.
        self._edges = np.concatenate([[-np.inf], edges[1:]])
        self.n_levels = len(deltas)
        ta = np.tan(np.minimum(self.half_a[:, None] + deltas[None, :], MAX_HALF_ANGLE))
        tb = np.tan(np.minimum(self.half_b[:, None] + deltas[None, :], MAX_HALF_ANGLE))
        frames = np.repeat(self.frames, self.n_levels, axis=0)
        dirs, factor = self.grid.directions(frames, ta.ravel(), tb.ravel())
        nl = n * self.n_levels
        k, kg = self.k, self.k_grid
        # One table row per (sensor, level): [kept unit dirs (k·3) | factors (k) |
        # all grid unit dirs (k_grid·3)], body frame, so a tick needs one gather.
        self._table = np.ascontiguousarray(
            np.concatenate(
                [
                    dirs[:, self.corner_index].reshape(nl, k * 3),
                    factor[:, self.corner_index],
                    dirs.reshape(nl, kg * 3),
                ],
                axis=1,
            )
        )
        self._c_fac = k * 3
        self._c_full = k * 4
        self._offset = np.arange(n) * self.n_levels - 1
        for a in (self._table, self._offset, self._edges, self._deltas):
            a.flags.writeable = False
        # read-only throughout: filters of equal arrays share one BrakingCone
        for a in (self.frames, self.half_a, self.half_b, self.sensor_index, self.corner_index):
            a.flags.writeable = False

    def levels(self, widen_range: np.ndarray) -> np.ndarray:
        """Table row (sensor × widening level) for each sensor's widening range.

        Parameters
        ----------
        widen_range : ndarray, shape (n,)
            Range used to widen each cone [m] (``inf`` = no widening).

        Returns
        -------
        ndarray of int, shape (n,)
            Opaque row indices into the direction tables.
        """
        idx = np.searchsorted(self._edges, widen_range, side="right")
        idx += self._offset
        return idx

    def widening(self, widen_range: np.ndarray) -> np.ndarray:
        """Widening actually applied to each cone [rad], shape (n,): ``≥ asin(radius/d)``."""
        return self._deltas[self.levels(widen_range) - self._offset - 1]

    def fill(
        self,
        readings: SensorReadings,
        rotation: np.ndarray,
        A: np.ndarray,
        ub: np.ndarray,
        row: int = 0,
        lag: Lag | None = None,
    ) -> np.ndarray:
        """Write the world-frame rows into preallocated arrays (the per-tick hot path).

        Parameters
        ----------
        readings : SensorReadings
            Per-sensor stopping speeds and widening ranges.
        rotation : ndarray, shape (3, 3)
            Body-to-world rotation of the scan.
        A : ndarray, shape (≥ row + m, ≥ 3)
            C-contiguous float64; the unit row directions go into
            ``A[row : row + m, :3]``.
        ub : ndarray, shape (≥ row + m,)
            C-contiguous float64; receives ``v_stop·factor`` [m/s] at
            ``ub[row : row + m]`` (``+inf`` for sensors with nothing in range).
        row : int
            First row written.
        lag : Lag, optional
            The velocity loop's lag to compensate (:class:`~safefly.braking_law.Lag`):
            a sensor's stopping speed is then the law's at ``range − t_lag·ρ̇``, ``ρ̇``
            the largest approach speed ``u·v`` of the actual velocity over its cone grid
            (when positive), from the law of ``readings``.

        Returns
        -------
        ndarray of int, shape (n,)
            The table rows used this tick; pass them to :meth:`time_to_collision`.

        Raises
        ------
        InputError
            Readings of the wrong length, or outputs that cannot take the rows.
        """
        n = self.n
        widen, stop = kernel_array(readings.widen_range), kernel_array(readings.stop)
        if widen.shape != (n,) or stop.shape != (n,):
            raise InputError(
                f"readings have {widen.shape} widening ranges and {stop.shape} stopping "
                f"speeds, expected ({n},) each"
            )
        check_row_outputs(A, ub, row, self.m, "braking")
        R = kernel_array(rotation)
        rows = _fill_rows(
            self._table, self._edges, self._offset, widen, stop, R, self.k, A, ub, row
        )
        if lag is not None and lag.t_lag > 0.0:
            law = readings.law
            _lag_rows(
                self._table,
                rows,
                kernel_array(readings.ranges),
                stop,
                R,
                lag.velocity,
                lag.t_lag,
                law.standoff,
                2.0 * law.a_brake,
                law.a_brake * law.t_delay,
                self._c_full,
                self.k_grid,
                self.k,
                ub,
                row,
            )
        return rows

    def time_to_collision(
        self,
        rows: np.ndarray,
        ranges: np.ndarray,
        radius: float,
        v_world: np.ndarray,
        rotation: np.ndarray,
    ) -> float:
        """Worst-case time to collision along ``v_world`` (thesis eq. 4.2, ``t_c = ρ / ρ̇``)
        [s]; ``inf`` when no sensor with a finite range is approached.

        ``ρ`` is each sensor's clearance ``max(range − radius, 0)`` and ``ρ̇`` the largest
        approach speed ``u·v`` over all the corners of its (widened) cone grid.

        Parameters
        ----------
        rows : ndarray of int, shape (n,)
            Table rows returned by :meth:`fill` this tick.
        ranges : ndarray, shape (n,)
            The sensors' ranges [m] (``inf``: nothing in range).
        radius : float
            Body radius [m].
        v_world : ndarray, shape (3,)
            Velocity, world frame [m/s].
        rotation : ndarray, shape (3, 3)
            Body-to-world rotation of the scan.
        """
        return _time_to_collision(
            self._table,
            rows,
            kernel_array(ranges),
            float(radius),
            kernel_array(v_world),
            kernel_array(rotation),
            self._c_full,
            self.k_grid,
        )

    def directions(
        self, widen_range: np.ndarray, rotation: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Direct (untabulated, unrounded) corner directions and bound factors, all corners.

        The reference computation the tables are checked against.

        Parameters
        ----------
        widen_range : ndarray, shape (n,)
            Range used to widen each cone by exactly ``asin(radius / d)`` [m].
        rotation : ndarray, shape (3, 3), optional
            Body-to-world rotation; directions are in the body frame without it.

        Returns
        -------
        dirs : ndarray, shape (n, k_grid, 3)
        factor : ndarray, shape (n, k_grid)
        """
        ratio = np.minimum(self.radius / np.maximum(widen_range, 1e-12), 1.0)
        delta = np.arcsin(ratio)
        ta = np.tan(np.minimum(self.half_a + delta, MAX_HALF_ANGLE))
        tb = np.tan(np.minimum(self.half_b + delta, MAX_HALF_ANGLE))
        frames = self.frames if rotation is None else rotation @ self.frames
        return self.grid.directions(frames, ta, tb)

    def rows(self, readings: SensorReadings, rotation: np.ndarray) -> RowBlock:
        """Rows in the world frame (the same rows :meth:`fill` writes).

        Parameters
        ----------
        readings : SensorReadings
            Per-sensor stopping speeds and ranges.
        rotation : ndarray, shape (3, 3)
            Body-to-world rotation of the scan.

        Returns
        -------
        RowBlock
            ``m`` rows; ``ub = v_stop·factor`` (``+inf`` for sensors with nothing in range).
        """
        A = np.empty((self.m, 3))
        ub = np.empty(self.m)
        self.fill(readings, np.asarray(rotation, dtype=float), A, ub)
        return RowBlock(self.kind, A, self._lb, ub, self.sensor_index)


@jit
def _fill_rows(
    table: np.ndarray,
    edges: np.ndarray,
    offset: np.ndarray,
    widen_range: np.ndarray,
    stop: np.ndarray,
    R: np.ndarray,
    k: int,
    A: np.ndarray,
    ub: np.ndarray,
    row: int,
) -> np.ndarray:
    """:meth:`BrakingCone.fill`, compiled: per sensor ``s`` its table row
    (:meth:`BrakingCone.levels`: the level of ``widen_range[s]`` found as
    ``np.searchsorted(edges, ·, side="right")`` does, NaN past the last edge), its ``k``
    kept directions turned to the world (``R·u``) into ``A[row + s·k + j, :3]`` and
    ``ub[row + s·k + j] = stop[s] · factor_j``. Returns the table rows."""
    n = len(widen_range)
    rows = np.empty(n, dtype=np.int64)
    for s in range(n):
        x = widen_range[s]
        lo, hi = 0, len(edges)
        while lo < hi:  # first edge above x (NaN: none is)
            mid = (lo + hi) // 2
            if x < edges[mid]:
                hi = mid
            else:
                lo = mid + 1
        t = lo + offset[s]
        rows[s] = t
        for j in range(k):
            i = row + s * k + j
            ux, uy, uz = table[t, 3 * j], table[t, 3 * j + 1], table[t, 3 * j + 2]
            for c in range(3):
                A[i, c] = R[c, 0] * ux + R[c, 1] * uy + R[c, 2] * uz
            ub[i] = stop[s] * table[t, 3 * k + j]
    return rows


@jit
def _time_to_collision(
    table: np.ndarray,
    rows: np.ndarray,
    ranges: np.ndarray,
    radius: float,
    v: np.ndarray,
    R: np.ndarray,
    c_full: int,
    k_grid: int,
) -> float:
    """:meth:`BrakingCone.time_to_collision`, compiled: ``v`` taken to the body frame
    (``Rᵀ v``), the grid directions of sensor ``s`` at ``table[rows[s], c_full:]``
    (``k_grid`` × 3)."""
    bx = R[0, 0] * v[0] + R[1, 0] * v[1] + R[2, 0] * v[2]
    by = R[0, 1] * v[0] + R[1, 1] * v[1] + R[2, 1] * v[2]
    bz = R[0, 2] * v[0] + R[1, 2] * v[1] + R[2, 2] * v[2]
    best = np.inf
    for s in range(len(ranges)):
        d = ranges[s]
        if not d < np.inf:
            continue
        rate = _approach_rate(table, rows[s], c_full, k_grid, bx, by, bz)
        if rate > 1e-9:
            best = min(best, max(d - radius, 0.0) / rate)
    return best


@jit_inline
def _approach_rate(
    table: np.ndarray, t: int, c_full: int, k_grid: int, bx: float, by: float, bz: float
) -> float:
    """The largest ``u·v`` over the ``k_grid`` grid directions ``u`` of table row ``t``
    (from column ``c_full``), ``v = (bx, by, bz)`` in the body frame."""
    rate = -np.inf
    for j in range(k_grid):
        c = c_full + 3 * j
        rate = max(rate, table[t, c] * bx + table[t, c + 1] * by + table[t, c + 2] * bz)
    return rate


@jit
def _lag_rows(
    table: np.ndarray,
    rows: np.ndarray,
    ranges: np.ndarray,
    stop: np.ndarray,
    R: np.ndarray,
    v: np.ndarray,
    t_lag: float,
    standoff: float,
    two_a: float,
    at: float,
    c_full: int,
    k_grid: int,
    k: int,
    ub: np.ndarray,
    row: int,
) -> None:
    """Lower the bounds :func:`_fill_rows` wrote for the lag (:meth:`BrakingCone.fill`):
    a sensor with a finite stopping speed approached at ``ρ̇ > 0`` (:func:`_approach_rate`
    of the world velocity ``v`` taken to the body frame) gets the speed at
    ``ranges[s] − t_lag·ρ̇``, its rows' bounds that speed times their factors (never raised)."""
    bx = R[0, 0] * v[0] + R[1, 0] * v[1] + R[2, 0] * v[2]
    by = R[0, 1] * v[0] + R[1, 1] * v[1] + R[2, 1] * v[2]
    bz = R[0, 2] * v[0] + R[1, 2] * v[1] + R[2, 2] * v[2]
    for s in range(len(stop)):
        full = stop[s]
        if not (0.0 < full < np.inf):
            continue
        rate = _approach_rate(table, rows[s], c_full, k_grid, bx, by, bz)
        d = lagged_range(ranges[s], rate, t_lag)
        lagged = stop_speed(d, standoff, two_a, at)
        if lagged < full:
            t = rows[s]
            for j in range(k):
                ub[row + s * k + j] = lagged * table[t, 3 * k + j]
