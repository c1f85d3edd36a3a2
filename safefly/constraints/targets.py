"""Target rows (``targets`` mode): a small cone around each detection's bearing."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from safefly.braking_law import Lag, lagged_range, root
from safefly.constraints.cone import MAX_HALF_ANGLE
from safefly.constraints.rows import RowBlock, check_row_outputs
from safefly.errors import InputError
from safefly.jit import jit, jit_inline, kernel_array
from safefly.radar.scan import RadarScan


def point_rows(
    d: np.ndarray,
    t: np.ndarray,
    angle: np.ndarray,
    radius: float,
    d_safe: float,
    a_brake: float,
    t_delay: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``u·v ≤ v_stop(d)`` over a cone around each point's direction.

    Parameters
    ----------
    d : ndarray, shape (k,)
        Distances to the points [m].
    t : ndarray, shape (k, 3)
        Unit directions to them (world frame).
    angle : ndarray, shape (k,)
        Angular uncertainty of each direction [rad]; the cone's half-angle is
        ``angle + asin(radius / d)`` (capped at :data:`MAX_HALF_ANGLE`).
    radius, d_safe, a_brake, t_delay : float
        Body radius [m], clearance [m], deceleration [m/s²], delay [s].

    Returns
    -------
    A : ndarray, shape (4k, 3)
        The cone's four corner directions per point (a square pyramid).
    ub : ndarray, shape (4k,)
        ``v_stop(d)`` with the margin of :mod:`safefly.constraints.cone` (one cell, so
        ``h = 1``: the corner rows are divided by ``|w|``) [m/s].
    """
    k = len(d)
    A, ub = np.empty((4 * k, 3)), np.empty(4 * k)
    fill_point_rows(d, t, angle, radius, d_safe, a_brake, t_delay, A, ub, 0, k)
    return A, ub


def fill_point_rows(
    d: np.ndarray,
    t: np.ndarray,
    angle: np.ndarray,
    radius: float,
    d_safe: float,
    a_brake: float,
    t_delay: float,
    A: np.ndarray,
    ub: np.ndarray,
    row: int,
    slots: int,
    lag: Lag | None = None,
    planes: PlaneQuery | None = None,
) -> None:
    """:func:`point_rows` of the first ``slots`` points written into ``A[row : row +
    4·slots]`` and ``ub[...]``; the rows of slots without a point get ``ub = inf``. With
    ``lag`` each point's ``v_stop`` is taken at ``d − t_lag·ρ̇``, ``ρ̇`` the largest
    approach speed of the actual velocity over its cone's corners (when positive). With
    ``planes``, a point that lies on a plane it finds gets the plane's rows
    (:func:`_plane_rows`) instead of its cone's.

    Raises
    ------
    InputError
        More points than ``slots``, or outputs that cannot take the rows.
    """
    k = len(d)
    if k > slots or np.shape(t) != (k, 3) or np.shape(angle) != (k,):
        raise InputError(
            f"point rows: {k} distances, directions {np.shape(t)} and angles "
            f"{np.shape(angle)} for {slots} slots"
        )
    check_row_outputs(A, ub, row, 4 * slots, "point")
    _fill_point_rows(
        kernel_array(d),
        kernel_array(t),
        kernel_array(angle),
        float(radius),
        float(d_safe + radius),
        2.0 * a_brake,
        a_brake * t_delay,
        float(MAX_HALF_ANGLE),
        A,
        ub,
        int(row),
        int(slots),
        *_lag_args(lag),
        _NO_PLANES if planes is None or k == 0 else planes(d, t, False),
    )


def _lag_args(lag: Lag | None) -> tuple[np.ndarray, float]:
    """The kernels' ``(v, t_lag)`` of ``lag`` (no lag: zero velocity, 0 s)."""
    return (_NO_VELOCITY, 0.0) if lag is None else (lag.velocity, float(lag.t_lag))


#: The kernels' velocity without a lag: writeable like every array they take (one compiled
#: signature with or without a lag); no kernel writes it.
_NO_VELOCITY = np.zeros(3)
#: No planes (:data:`PlaneQuery` not given): every point gets its cone.
_NO_PLANES = np.zeros((0, 10))

#: ``planes(d, u, targets)``: for points at distances ``d`` (k,) [m] in world directions
#: ``u`` (k, 3) from the drone, their plane frames (k, 10), the rows of
#: :meth:`~safefly.radar.persistence.PointMemory.planes`; ``targets`` True when the points
#: are this scan's targets (:meth:`TargetCones.fill` asks first), which the planes of
#: the tick's later queries need as their feet.
PlaneQuery = Callable[[np.ndarray, np.ndarray, bool], np.ndarray]


@jit
def _fill_point_rows(
    d: np.ndarray,
    t: np.ndarray,
    angle: np.ndarray,
    radius: float,
    standoff: float,
    two_a: float,
    at: float,
    max_half: float,
    A: np.ndarray,
    ub: np.ndarray,
    row: int,
    slots: int,
    v: np.ndarray,
    t_lag: float,
    planes: np.ndarray,
) -> None:
    """:func:`fill_point_rows` compiled (:func:`_cone_rows` per point, :func:`_plane_rows`
    for a point with a plane: a row ``i`` of ``planes`` (k, 10) whose first column is
    1; ``planes`` may be empty)."""
    k = len(d)
    for i in range(k):
        if i < len(planes) and planes[i, 0] == 1.0:
            _plane_rows(A, ub, row + 4 * i, planes[i], standoff, two_a, at, v[0], v[1], v[2], t_lag)
            continue
        _cone_rows(
            A, ub, row + 4 * i, t[i, 0], t[i, 1], t[i, 2], d[i], angle[i], radius, standoff,
            two_a, at, max_half, v[0], v[1], v[2], t_lag,
        )  # fmt: skip
    for i in range(row + 4 * k, row + 4 * slots):
        ub[i] = np.inf


@jit_inline
def _cone_rows(
    A: np.ndarray,
    ub: np.ndarray,
    row: int,
    tx: float,
    ty: float,
    tz: float,
    d: float,
    angle: float,
    radius: float,
    standoff: float,
    two_a: float,
    at: float,
    max_half: float,
    vx: float,
    vy: float,
    vz: float,
    t_lag: float,
) -> None:
    """The four rows of one point into ``A[row : row + 4]``, ``ub[row : row + 4]``: the
    frame ``(e1, e2)`` ⟂ ``t`` (``e1`` from the vertical, or from ``x`` for a near-vertical
    ``t``), the corners ``t + tan(α)·(±e1 ± e2)`` normalised, and
    ``v_stop(d)/sqrt(1 + 2·tan²α)``, ``d`` lowered to ``d − t_lag·ρ̇`` when ``t_lag > 0``
    and the corners' largest approach speed ``ρ̇ = max u·v`` (``v = (vx, vy, vz)``, the
    actual velocity) is positive (:class:`~safefly.braking_law.Lag`)."""
    if abs(tz) < 0.9:  # e1 = z × t
        ax, ay, az = -ty, tx, 0.0
    else:  # e1 = x × t
        ax, ay, az = 0.0, -tz, ty
    n = np.sqrt(ax * ax + ay * ay + az * az)
    ax, ay, az = ax / n, ay / n, az / n
    bx, by, bz = ty * az - tz * ay, tz * ax - tx * az, tx * ay - ty * ax  # e2 = t × e1
    ratio = radius / max(d, 1e-12)
    alpha = angle + np.arcsin(min(max(ratio, 0.0), 1.0))
    ta = np.tan(min(alpha, max_half))
    rate = -np.inf
    for c in range(4):
        s1 = 1.0 if c < 2 else -1.0
        s2 = 1.0 if c % 2 == 0 else -1.0
        cx = tx + ta * (s1 * ax + s2 * bx)
        cy = ty + ta * (s1 * ay + s2 * by)
        cz = tz + ta * (s1 * az + s2 * bz)
        cn = np.sqrt(cx * cx + cy * cy + cz * cz)
        A[row + c, 0] = cx / cn
        A[row + c, 1] = cy / cn
        A[row + c, 2] = cz / cn
        rate = max(rate, A[row + c, 0] * vx + A[row + c, 1] * vy + A[row + c, 2] * vz)
    _corner_bounds(ub, row, d, rate, t_lag, standoff, two_a, at, 1.0 + 2.0 * ta * ta)


@jit_inline
def _plane_rows(
    A: np.ndarray,
    ub: np.ndarray,
    row: int,
    frame: np.ndarray,
    standoff: float,
    two_a: float,
    at: float,
    vx: float,
    vy: float,
    vz: float,
    t_lag: float,
) -> None:
    """The four rows of a point on a plane (a row of
    :meth:`~safefly.radar.persistence.PointMemory.planes`) into ``A[row : row + 4]``,
    ``ub[row : row + 4]``: the corners ``n ± tan_a·a ± tan_b·(n × a)`` of the normal's
    uncertainty, normalised, and ``v_stop(distance)/|corner|``, the distance lowered to
    ``distance − t_lag·ρ̇`` as in :func:`_cone_rows`. Every direction of that cone is a
    combination of the corners with weights summing to at least 1, so it moves towards
    the plane at most at ``v_stop``; the body's points all approach a plane along its
    normal, so the cone is not widened for the radius."""
    nx, ny, nz = frame[1], frame[2], frame[3]
    ax, ay, az = frame[4], frame[5], frame[6]
    bx, by, bz = ny * az - nz * ay, nz * ax - nx * az, nx * ay - ny * ax
    ta, tb = frame[7], frame[8]
    rate = -np.inf
    for c in range(4):
        s1 = 1.0 if c < 2 else -1.0
        s2 = 1.0 if c % 2 == 0 else -1.0
        cx = nx + ta * s1 * ax + tb * s2 * bx
        cy = ny + ta * s1 * ay + tb * s2 * by
        cz = nz + ta * s1 * az + tb * s2 * bz
        cn = np.sqrt(cx * cx + cy * cy + cz * cz)
        A[row + c, 0] = cx / cn
        A[row + c, 1] = cy / cn
        A[row + c, 2] = cz / cn
        rate = max(rate, A[row + c, 0] * vx + A[row + c, 1] * vy + A[row + c, 2] * vz)
    _corner_bounds(ub, row, frame[9], rate, t_lag, standoff, two_a, at, 1.0 + ta * ta + tb * tb)


@jit_inline
def _corner_bounds(
    ub: np.ndarray,
    row: int,
    d: float,
    rate: float,
    t_lag: float,
    standoff: float,
    two_a: float,
    at: float,
    corner2: float,
) -> None:
    """``ub[row : row + 4]`` of four corner rows at range ``d`` [m]: ``v_stop`` of the
    range, lowered to ``d − t_lag·rate`` when ``t_lag > 0`` (the approach speed ``rate``),
    over the corners' length ``sqrt(corner2)``."""
    room = (lagged_range(d, rate, t_lag) if t_lag > 0.0 else d) - standoff
    stop = max(root(two_a * max(room, 0.0), at), 0.0)
    bound = stop * (1.0 / np.sqrt(corner2))
    for c in range(4):
        ub[row + c] = bound


@jit
def _nearest_targets(
    targets: np.ndarray, counts: np.ndarray, slots: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Each sensor's ``slots`` nearest targets, in order of range.

    Parameters
    ----------
    targets : ndarray, shape (k, 4)
        The targets ``[range, ux, uy, uz]`` of all sensors, sensor after sensor.
    counts : ndarray of int, shape (n,)
        How many of them are each sensor's.
    slots : int
        Row slots per sensor.

    Returns
    -------
    d : ndarray, shape (p,)
        Ranges of the picked targets [m].
    t : ndarray, shape (p, 3)
        Their directions normalised (``x / sqrt((x₀² + x₁²) + x₂²)``, numpy's
        ``linalg.norm`` order).
    slot : ndarray of int, shape (p,)
        Slot of each: ``sensor·slots + rank``.
    distinct : bool
        False when a sensor's ranges are not all distinct (a tie or NaN): numpy's sort
        orders ties its own way, so the caller picks those with it.
    """
    p = 0
    for i in range(len(counts)):
        p += min(counts[i], slots)
    d = np.empty(p)
    t = np.empty((p, 3))
    slot = np.empty(p, dtype=np.int64)
    order = np.empty(targets.shape[0], dtype=np.int64)
    start = out = 0
    for i in range(len(counts)):
        c = counts[i]
        for a in range(c):  # insertion sort of the sensor's indices by range
            order[a] = start + a
            b = a
            while b > 0 and targets[order[b - 1], 0] > targets[order[b], 0]:
                order[b - 1], order[b] = order[b], order[b - 1]
                b -= 1
        for a in range(1, c):
            if not targets[order[a - 1], 0] < targets[order[a], 0]:
                return d, t, slot, False
        for a in range(min(c, slots)):
            j = order[a]
            x, y, z = targets[j, 1], targets[j, 2], targets[j, 3]
            norm = np.sqrt(x * x + y * y + z * z)
            d[out] = targets[j, 0]
            t[out, 0], t[out, 1], t[out, 2] = x / norm, y / norm, z / norm
            slot[out] = i * slots + a
            out += 1
        start += c
    return d, t, slot, True


@jit
def _target_rows(
    d: np.ndarray,
    t: np.ndarray,
    slot: np.ndarray,
    R: np.ndarray,
    A: np.ndarray,
    ub: np.ndarray,
    row: int,
    m: int,
    angle: float,
    radius: float,
    standoff: float,
    two_a: float,
    at: float,
    max_half: float,
    v: np.ndarray,
    t_lag: float,
    planes: np.ndarray,
) -> None:
    """:meth:`TargetCones.fill` compiled: the rows of point ``i`` (:func:`_cone_rows` of
    its body-frame bearing ``t[i]`` turned to the world, ``R·t``, or :func:`_plane_rows`
    when row ``i`` of ``planes`` (k, 10; may be empty) has a plane) at rows
    ``row + 4·slot[i]`` of ``A`` and ``ub``, every other of the ``m`` rows from ``row``
    ``[1, 0, 0] ≤ inf``."""
    for r in range(row, row + m):
        A[r, 0], A[r, 1], A[r, 2] = 1.0, 0.0, 0.0
        ub[r] = np.inf
    for i in range(len(d)):
        if i < len(planes) and planes[i, 0] == 1.0:
            _plane_rows(
                A, ub, row + 4 * slot[i], planes[i], standoff, two_a, at, v[0], v[1], v[2], t_lag
            )
            continue
        bx, by, bz = t[i, 0], t[i, 1], t[i, 2]
        wx = R[0, 0] * bx + R[0, 1] * by + R[0, 2] * bz
        wy = R[1, 0] * bx + R[1, 1] * by + R[1, 2] * bz
        wz = R[2, 0] * bx + R[2, 1] * by + R[2, 2] * bz
        _cone_rows(
            A, ub, row + 4 * slot[i], wx, wy, wz, d[i], angle, radius, standoff, two_a, at,
            max_half, v[0], v[1], v[2], t_lag,
        )  # fmt: skip


#: No targets: ``(d, t, slot)`` of :func:`_nearest_targets`, empty.
_NO_TARGETS = (np.zeros(0), np.zeros((0, 3)), np.zeros(0, dtype=np.int64))


class TargetCones:
    """For each detection at range ``d`` and bearing ``t``: ``u·v ≤ v_stop(d)`` over a cone.

    The cone around ``t`` has half-angle ``angle_noise + asin(radius/d)`` and is sampled by
    its four corners (a square pyramid, one cell containing the bearing, so ``h = 1``), with
    the margin of :mod:`safefly.constraints.cone`: rows ``u_k·v ≤ v_stop / |w_k|``.

    Parameters
    ----------
    n_sensors : int
        Number of sensors.
    max_targets : int
        Target slots per sensor (the closest ones are used).
    angle_noise : float
        Angular uncertainty of a bearing [rad].
    radius, d_safe, a_brake, t_delay : float
        Body radius [m], clearance [m], deceleration [m/s²], delay [s].
    """

    kind = "target"

    def __init__(
        self,
        n_sensors: int,
        max_targets: int,
        angle_noise: float,
        radius: float,
        d_safe: float,
        a_brake: float,
        t_delay: float,
    ) -> None:
        self.n = int(n_sensors)
        self.slots = int(max_targets)
        self.angle_noise = float(angle_noise)
        self.radius, self.d_safe = float(radius), float(d_safe)
        self.a_brake, self.t_delay = float(a_brake), float(t_delay)
        self.sensor_index = np.repeat(np.arange(self.n), 4 * self.slots)

    @property
    def m(self) -> int:
        """Number of rows (constant): ``4·n·max_targets``."""
        return 4 * self.n * self.slots

    def rows(self, scan: RadarScan, use: np.ndarray) -> RowBlock:
        """Rows in the world frame for sensors with ``use[i]`` True (others ``+inf``)."""
        A, ub = np.empty((self.m, 3)), np.empty(self.m)
        self.fill(scan, use, A, ub)
        return RowBlock(self.kind, A, np.full(self.m, -np.inf), ub, self.sensor_index)

    def fill(
        self,
        scan: RadarScan,
        use: np.ndarray,
        A: np.ndarray,
        ub: np.ndarray,
        row: int = 0,
        lag: Lag | None = None,
        planes: PlaneQuery | None = None,
    ) -> None:
        """:meth:`rows` written into preallocated arrays (the per-tick hot path).

        ``A`` (≥ row + m, ≥ 3) receives the unit row directions in
        ``A[row : row + m, :3]`` (unused slots ``[1, 0, 0]``), ``ub`` (≥ row + m,) their
        bounds [m/s] at ``ub[row : row + m]`` (unused slots ``+inf``); both C-contiguous
        float64. With ``lag`` and ``planes``, as :func:`fill_point_rows`.

        Raises
        ------
        InputError
            Targets not of shape (k, 4), or outputs that cannot take the rows.
        """
        check_row_outputs(A, ub, row, self.m, "target")
        arrays: list[np.ndarray] = []
        counts = [0] * self.n
        for i, u in enumerate(use.tolist()):
            if u:
                tg = np.asarray(scan.targets[i], dtype=float)
                if len(tg):
                    arrays.append(tg)
                    counts[i] = len(tg)
        if arrays:
            tg = kernel_array(np.concatenate(arrays) if len(arrays) > 1 else arrays[0])
            if tg.ndim != 2 or tg.shape[1] != 4:
                raise InputError(
                    f"targets must have shape (k, 4) [range, ux, uy, uz], got {tg.shape}"
                )
            d, t, slot, distinct = _nearest_targets(tg, np.array(counts), self.slots)
            if not distinct:
                d, t, slot = self._nearest_by_numpy(arrays, counts)
        else:
            d, t, slot = _NO_TARGETS
        R = kernel_array(scan.rotation)
        frames = _NO_PLANES
        if planes is not None and len(d):
            frames = planes(d, t @ R.T, True)
        _target_rows(
            d,
            t,
            slot,
            R,
            A,
            ub,
            row,
            self.m,
            self.angle_noise,
            self.radius,
            self.d_safe + self.radius,
            2.0 * self.a_brake,
            self.a_brake * self.t_delay,
            float(MAX_HALF_ANGLE),
            *_lag_args(lag),
            frames,
        )

    def _nearest_by_numpy(
        self, arrays: list[np.ndarray], counts: list[int]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`_nearest_targets` with numpy's sort (which orders equal ranges its own
        way): ``(d, t, slot)`` of the targets ``arrays`` of the sensors with ``counts``."""
        picked: list[np.ndarray] = []
        slots: list[int] = []
        sensors = [i for i, c in enumerate(counts) if c]
        for i, tg in zip(sensors, arrays, strict=True):
            tg = tg[np.argsort(tg[:, 0])[: self.slots]]
            picked.append(tg)
            slots.extend(range(i * self.slots, i * self.slots + len(tg)))
        tg = np.concatenate(picked)
        t = tg[:, 1:] / np.linalg.norm(tg[:, 1:], axis=1, keepdims=True)
        return (
            np.ascontiguousarray(tg[:, 0]),
            np.ascontiguousarray(t),
            np.array(slots, dtype=np.int64),
        )
