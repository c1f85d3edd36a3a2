"""The safety filter: pilot command + radar scan → closest safe velocity."""

from __future__ import annotations

import functools
import itertools
import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from safefly.braking_law import Lag
from safefly.constraints.base import Constraint, FilterTick, check_constraint, one_sided
from safefly.constraints.braking import BrakingCone
from safefly.constraints.coverage import Coverage, face_normals, sample_grid
from safefly.constraints.limits import ReachableVelocity
from safefly.constraints.readings import check_scan, read_scan
from safefly.constraints.rows import RowBlock
from safefly.constraints.targets import PlaneQuery, TargetCones, fill_point_rows
from safefly.errors import InputError
from safefly.filter.config import FilterConfig
from safefly.filter.fallback import MinViolation
from safefly.filter.result import FilterResult, FilterStatus, HardRows
from safefly.hqp.cascade import Cascade, LevelInfo
from safefly.jit import jit
from safefly.radar.persistence import (
    PLANE_COLUMNS,
    PlaneFitConfig,
    PointMemory,
    PointMemoryConfig,
)
from safefly.radar.scan import RADAR_MODES, RadarScan, SensorSpec, default_sensors
from safefly.solvers.base import QPSolver
from safefly.solvers.registry import make_solver
from safefly.state import VehicleState
from safefly.tasks.base import Task, TaskRow
from safefly.tasks.recovery import RecoveryConfig, recovery_row

#: Hard-row violation accepted from a QP layer [m/s].
HARD_TOL = 1e-4
#: A row within this of its bound counts as binding [m/s].
ACTIVE_TOL = 1e-4
#: Remembered detection points outside every sensor's view that get rows each tick.
POINT_SLOTS = 4
#: Scans whose attitudes count for the blind-zone coverage (2 s at 20 Hz).
ATTITUDE_MEMORY = 40
_AXES = ("x", "y", "z")
#: ``(v clipped to the box, max hard violation, binding row indices)``
_Checked = tuple[np.ndarray, float, list[int]]
_ZERO3 = np.zeros(3)
_NO_FEET = np.zeros((0, 3))
_NEG_INF3 = np.full(3, -np.inf)
_POS_INF3 = np.full(3, np.inf)
for _a in (_ZERO3, _NEG_INF3, _POS_INF3, _NO_FEET):
    _a.flags.writeable = False


class _Layout:
    """Everything that depends on the array geometry and mode (rebuilt when they change).

    Besides the constraint builders and the solvers it holds the per-row lookup tables the
    hot path uses instead of per-tick Python work: row names, row → sensor names.
    """

    def __init__(
        self,
        scan: RadarScan,
        cfg: FilterConfig,
        make: Callable[[], QPSolver],
        user: tuple[tuple[str, int], ...] = (),
    ) -> None:
        self.sensors = scan.sensors
        self.key = _layout_key(scan)
        self.names = tuple(s.name for s in scan.sensors)
        n_az, n_el = cfg.cone_samples
        shape = _ArrayShape(scan.sensors)
        self.braking = _braking_cone(shape, cfg.radius, n_az, n_el)
        self.targets = None
        if scan.mode == "targets" and cfg.max_targets > 0:
            self.targets = TargetCones(
                len(scan.sensors),
                cfg.max_targets,
                cfg.target_angle_noise,
                cfg.radius,
                cfg.margin,
                cfg.a_brake,
                cfg.t_delay,
            )
        self.coverage = _coverage(shape, cfg.blind_margin) if cfg.blind_zones else None
        self.home = 0
        self.mb = self.braking.m
        self.mt = self.targets.m if self.targets is not None else 0
        self.mz = Coverage.slots if self.coverage is not None and self.coverage.blind else 0
        self.points = None
        if cfg.persistence and scan.mode != "boolean":
            grids = [sample_grid(s) for s in scan.sensors]
            self.points = PointMemory(
                np.array([face_normals(s) for s in scan.sensors]),
                np.array([g for g, _ in grids]),
                np.array([a for _, a in grids]),
                PointMemoryConfig(
                    ttl=cfg.persist_age,
                    clear_scans=cfg.persist_scans,
                    tolerance=cfg.persist_tolerance,
                ),
            )
        self.plane_fit = None
        if cfg.surfaces and self.points is not None:
            self.plane_fit = PlaneFitConfig(
                radius=cfg.surface_radius,
                min_points=cfg.surface_points,
                min_extent=cfg.surface_extent,
                tolerance=cfg.surface_tolerance,
            )
        self.mp = 4 * POINT_SLOTS if self.points is not None and self.mz else 0
        self.mu = 2 * sum(m for _, m in user)  # user rows, each as two one-sided rows
        self.r_points = self.mb + self.mt + self.mz  # first point row, then the user rows
        self.r_user = self.r_points + self.mp
        self.m_brake = self.r_user + self.mu
        self.m_hard = self.m_brake + 3
        self.row_kind = np.array(["braking"] * self.mb + ["target"] * self.mt)
        sensor_of = [self.names[j] for j in self.braking.sensor_index]
        if self.targets is not None:
            sensor_of += [self.names[j] for j in self.targets.sensor_index]
        self.row_names = (
            tuple(f"{kind}:{name}" for kind, name in zip(self.row_kind, sensor_of, strict=False))
            + ("blind",) * self.mz
            + ("point",) * self.mp
            + tuple(kind for kind, m in user for _ in range(2 * m))
            + tuple(f"speed:{a}" for a in _AXES)
        )
        self.row_sensor_names = tuple(sensor_of) + (None,) * (self.mz + self.mp + self.mu + 3)
        # integer ids of each row's name and sensor, numbered in order of first appearance
        # so that the sorted ids of the binding rows list them as the rows come
        self.name_list, self.name_id = _first_ids(self.row_names)
        self.sensor_list, self.sensor_id = _first_ids(self.row_sensor_names)
        self.recovery = (
            RecoveryConfig(cfg.recovery_gain, cfg.recovery_speed)
            if cfg.recovery and scan.mode != "boolean"
            else None
        )
        self.boresights = np.array([s.boresight for s in scan.sensors], dtype=float)
        n_tasks = cfg.max_tasks + (self.recovery is not None)  # recovery has its own slot
        self.cascade = Cascade(
            make(), self.m_hard, n_tasks, np.array(cfg.weights), cfg.slack_weight
        )
        self.cascade.hard_A[self.m_brake :, :] = np.eye(3)
        self.fallback = MinViolation(make(), self.m_brake, cfg.v_max)
        self.lb = self.cascade.hard_l
        self.ub = self.cascade.hard_u
        self.lb[:] = -np.inf
        self.ub[:] = np.inf
        self.lb[self.m_brake :] = -cfg.v_max
        self.ub[self.m_brake :] = cfg.v_max
        self.binding = np.empty(self.m_hard, dtype=np.int64)  # _check's binding rows
        self.max_range = np.array([s.max_range for s in scan.sensors])
        self.prev_stamps: np.ndarray | None = None
        self.attitudes = np.zeros((ATTITUDE_MEMORY, 3, 3))
        self.att_k = self.att_n = self.home_att = 0

    def plane_query(self, position: np.ndarray, angle: float) -> PlaneQuery | None:
        """This tick's :data:`PlaneQuery` from ``position`` (3,) [m] with the bearing
        uncertainty ``angle`` [rad] (:meth:`PointMemory.planes`), or None without
        ``[filter] surfaces``: the scan's targets, asked first, are the feet of every
        plane of the tick."""
        points, fit = self.points, self.plane_fit
        if points is None or fit is None:
            return None
        feet = [_NO_FEET, _NO_FEET]

        def planes(d: np.ndarray, u: np.ndarray, targets: bool) -> np.ndarray:
            w = position + d[:, None] * u
            if targets:
                feet[:] = w, u
            elif not len(feet[0]):  # no target this scan: no plane has a foot
                return np.zeros((len(d), len(PLANE_COLUMNS)))
            return points.planes(w, position, fit, feet[0], feet[1], angle)

        return planes

    def point_rows(
        self, cfg: FilterConfig, lag: Lag | None, planes: PlaneQuery | None = None
    ) -> None:
        """Rows for the point memory's nearest points outside every sensor's view."""
        assert self.points is not None
        d, t, ang = self.points.blind_points(POINT_SLOTS)
        fill_point_rows(
            d,
            t,
            ang,
            cfg.radius,
            cfg.margin,
            cfg.a_brake,
            cfg.t_delay,
            self.cascade.A,
            self.ub,
            self.r_points,
            POINT_SLOTS,
            lag,
            planes,
        )

    def remember_attitude(self, R: np.ndarray) -> None:
        """Keep ``R`` among the attitudes of the last :data:`ATTITUDE_MEMORY` scans."""
        self.attitudes[self.att_k] = R
        self.att_k = (self.att_k + 1) % ATTITUDE_MEMORY
        self.att_n = min(self.att_n + 1, ATTITUDE_MEMORY)

    def blind_rows(self, d_world: np.ndarray, stop_blind: bool, row: int) -> None:
        """Write the home sensor's blind-zone rows for a command along ``d_world`` into
        the hard rows from ``row`` (:meth:`~safefly.constraints.coverage.Coverage.fill`).

        With ``stop_blind`` a command into a blind direction also gets the row
        ``û·v ≤ 0`` (see :mod:`safefly.constraints.coverage`).
        """
        cov = self.coverage
        assert cov is not None
        self.home_att, self.home = cov.fill(
            d_world,
            self.attitudes[: self.att_n],
            self.home,
            self.home_att,
            stop_blind,
            self.cascade.A,
            self.ub,
            row,
        )


class _ArrayShape:
    """A sensor set, hashed and compared by the exact values its geometry tables come
    from (names, boresights, half-angles, ranges), so that equal arrays share them."""

    __slots__ = ("_key", "sensors")

    def __init__(self, sensors: tuple[SensorSpec, ...]) -> None:
        self.sensors = sensors
        self._key = tuple(
            (s.name, tuple(s.boresight.tolist()), s.half_width, s.half_height, s.max_range)
            for s in sensors
        )

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _ArrayShape) and other._key == self._key


# The braking-cone tables and the coverage depend on the array and a few numbers only and
# nothing writes them after they are built (the BrakingCone's arrays are read-only; the
# coverage's stay writeable because a kernel takes them), so layouts of equal arrays share
# them: a campaign's flights build them once per worker, not per flight.
@functools.lru_cache(maxsize=8)
def _braking_cone(shape: _ArrayShape, radius: float, n_az: int, n_el: int) -> BrakingCone:
    return BrakingCone(shape.sensors, radius, n_az, n_el)


@functools.lru_cache(maxsize=8)
def _coverage(shape: _ArrayShape, margin: float) -> Coverage:
    return Coverage(shape.sensors, margin)


def _layout_key(scan: RadarScan) -> tuple:
    geo = tuple(
        (
            s.name,
            tuple(np.round(np.asarray(s.boresight, dtype=float), 12)),
            s.half_width,
            s.half_height,
        )
        for s in scan.sensors
    )
    return (scan.mode, geo)


class SafetyFilter:
    """Per-tick QP safety filter (docs/filter.md).

    Parameters
    ----------
    config : FilterConfig, optional
        Parameters (defaults: :class:`FilterConfig`).
    solver_factory : callable, optional
        Returns a fresh :class:`~safefly.solvers.base.QPSolver`; default builds
        ``config.backend``. Used by tests to inject failing backends.
    constraints : sequence of Constraint, optional
        User constraints (:class:`~safefly.constraints.Constraint`): hard rows added to
        the radar's every tick (docs/extending.md).
    tasks : sequence of Task, optional
        Standing level-2 tasks, solved every tick after the ones passed to
        :meth:`filter`.

    Raises
    ------
    SolverError
        Unknown or unavailable backend.
    ConfigError
        A constraint without a ``kind``, a row count ``m >= 1`` or a ``rows`` method.

    Examples
    --------
    >>> f = SafetyFilter()
    >>> res = f.filter(np.array([1.0, 0.0, 0.0]), scan)   # doctest: +SKIP
    >>> res.velocity, res.status
    """

    def __init__(
        self,
        config: FilterConfig | None = None,
        solver_factory: Callable[[], QPSolver] | None = None,
        *,
        constraints: Sequence[Constraint] = (),
        tasks: Sequence[Task] = (),
    ) -> None:
        self.config = config if config is not None else FilterConfig()
        cfg = self.config
        self.constraints = tuple(constraints)
        self._user = tuple(check_constraint(c) for c in self.constraints)
        self.tasks = tuple(tasks)
        if solver_factory is None:
            make_solver(cfg.backend, cfg.eps)  # fail early on a bad backend name

            def solver_factory() -> QPSolver:
                return make_solver(cfg.backend, cfg.eps)

        self._make = solver_factory
        self._reach = ReachableVelocity(cfg.a_max, cfg.dt)
        self._layout: _Layout | None = None
        self._v_prev: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous output (smoothing reference), the stamps and the memory."""
        self._v_prev = None
        if self._layout is not None:
            if self._layout.points is not None:
                self._layout.points.reset()
            self._layout.prev_stamps = None
            self._layout.att_n = self._layout.att_k = 0

    def warm_up(self, sensors: tuple[SensorSpec, ...] | None = None) -> None:
        """Run every compiled kernel of the tick once, then :meth:`reset`.

        numba compiles a kernel (or loads it from its cache) on its first call, which on a
        fresh installation takes seconds: a process that flies calls this before its first
        real tick. Two ticks per radar mode on ``sensors`` (default: six sectors with
        up/down) with every sensor reading 2 m and the drone rising 0.5 m between them, so
        the detection memory judges its points and some leave every view; in ``targets``
        mode the first sensor reports one target more than it has row slots (a fold); and
        the user constraints' row writer once.
        """
        sensors = default_sensors(up_down=True) if sensors is None else tuple(sensors)
        n = len(sensors)
        extra = self.config.max_targets + 1
        for mode in RADAR_MODES:
            targets = tuple(
                np.array([[2.0, *s.boresight]] * (extra if i == 0 else 1))
                for i, s in enumerate(sensors)
            )
            for k in range(2):
                scan = RadarScan(
                    t=0.05 * k,
                    mode=mode,
                    sensors=sensors,
                    rotation=np.eye(3),
                    detected=np.ones(n, dtype=bool),
                    ranges=np.full(n, np.nan if mode == "boolean" else 2.0),
                    stamps=np.full(n, 0.05 * k),
                    healthy=np.ones(n, dtype=bool),
                    targets=targets if mode == "targets" else (),
                )
                state = VehicleState(
                    t=0.05 * k,
                    position=np.array([0.0, 0.0, 0.5 * k]),
                    velocity=np.array([0.0, 0.0, 1.0]),
                    euler=np.zeros(3),
                    omega=np.zeros(3),
                )
                self.filter(np.array([1.0, 0.0, 0.5]), scan, state)
            self.reset()
        self._layout = None
        # the user constraints' row writer, on scratch rows
        block = RowBlock("warm-up", np.eye(3), np.full(3, -1.0), np.ones(3), np.full(3, -1))
        one_sided(block, "warm-up", 3, np.zeros((6, 6)), np.zeros(6), 0)

    def _layout_for(self, scan: RadarScan) -> _Layout:
        lay = self._layout
        # a tuple of SensorSpecs cannot change in place (their boresights are read-only)
        if (
            lay is not None
            and lay.sensors is scan.sensors
            and type(scan.sensors) is tuple
            and lay.key[0] == scan.mode
        ):
            return lay
        if lay is None or lay.key != _layout_key(scan):
            lay = _Layout(scan, self.config, self._make, self._user)
            self._layout = lay
        lay.sensors = scan.sensors
        return lay

    def filter(
        self,
        pilot_cmd: np.ndarray,
        radar: RadarScan,
        state: VehicleState | None = None,
        tasks: Sequence[Task | TaskRow] = (),
        *,
        blind: str = "stop",
    ) -> FilterResult:
        """Closest safe velocity to ``pilot_cmd`` given the scan.

        Parameters
        ----------
        pilot_cmd : array_like, shape (3,)
            Pilot's world velocity command [m/s].
        radar : RadarScan
            Latest scan.
        state : VehicleState, optional
            Current state: enables the reachable-velocity rows and state-based tasks.
        tasks : sequence of Task or TaskRow
            Level-2 behaviours (e.g. :class:`~safefly.tasks.WallDistance`), or rows
            computed by the caller.
        blind : {"stop", "slide"}
            A command into a direction no sensor covers: ``"stop"`` (a pilot's stick) does
            not move towards it at all; ``"slide"`` (a planner's command) moves along its
            part inside the home sensor's pyramid.

        Returns
        -------
        FilterResult

        Raises
        ------
        InputError
            Bad pilot command, bad scan (see :func:`~safefly.constraints.read_scan`).
        """
        t0 = time.perf_counter()
        cfg = self.config
        v_p = _check_pilot(pilot_cmd)
        if blind not in ("stop", "slide"):
            raise InputError(f"blind must be 'stop' or 'slide', got {blind!r}")
        if not isinstance(radar, RadarScan):
            raise InputError(f"radar must be a RadarScan, got {type(radar).__name__}")
        lay = self._layout_for(radar)
        chk = check_scan(radar, cfg.stale_timeout, lay.prev_stamps)
        R = chk.rotation
        ranges, held = chk.ranges, None
        position = None if state is None else _checked_vector(state.position, "state.position")
        if lay.points is not None and position is not None:
            ranges, held = lay.points.update(
                float(radar.t),
                chk.ranges,
                ~chk.fault,
                lay.max_range,
                position,
                R,
                radar.targets if radar.mode == "targets" else (),
                cfg.target_angle_noise,
            )
        # a faulty sensor's stamp (NaN, in the future) is not the one to compare with next
        stamps = np.array(radar.stamps, dtype=float)
        prev = lay.prev_stamps
        if prev is not None and any(chk.reasons):
            stamps = np.where(chk.fault, prev, stamps)
        lay.prev_stamps = stamps
        readings = read_scan(
            radar,
            cfg.margin,
            cfg.radius,
            cfg.a_brake,
            cfg.t_delay,
            cfg.stale_timeout,
            max_targets=cfg.max_targets,
            checked=chk,
            ranges=ranges,
            sector=held,
        )
        hard_A = lay.cascade.hard_A
        ub = lay.ub
        v_now = None if state is None else _checked_vector(state.velocity, "state.velocity")
        lag = None if v_now is None or cfg.t_lag == 0.0 else Lag(v_now, cfg.t_lag)
        table_rows = lay.braking.fill(readings, R, lay.cascade.A, ub, lag=lag)
        constrained = min(readings.stop.tolist()) < math.inf
        planes = None  # only targets give planes (a range reading's samples are no surface)
        if position is not None and radar.mode == "targets":
            planes = lay.plane_query(position, cfg.target_angle_noise)
        if lay.targets is not None:
            lay.targets.fill(radar, readings.use_targets, lay.cascade.A, ub, lay.mb, lag, planes)
            constrained = constrained or bool(readings.use_targets.any())
        soft_lb, soft_ub = _NEG_INF3, _POS_INF3
        if v_now is not None:
            if constrained:  # with nothing in range, accelerations are the reference's
                reach = self._reach.reach
                soft_lb, soft_ub = v_now - reach, v_now + reach
        if self.tasks:
            tasks = (*tasks, *self.tasks)
        task_rows = _task_rows(tasks, radar, state) if tasks else ()
        back = None
        if lay.recovery is not None:
            back = self._recovery(lay, radar, chk.fault, ranges, R)
            if back is not None:
                task_rows = [*task_rows, back]
        if lay.mu:
            self._user_rows(lay, FilterTick(float(radar.t), radar, R, state, v_p))
        if lay.mp:
            if position is not None:
                lay.point_rows(cfg, lag, planes)
            else:
                ub[lay.r_points : lay.r_user] = np.inf
        if lay.mz:
            rows = slice(lay.mb + lay.mt, lay.mb + lay.mt + lay.mz)
            lay.remember_attitude(R)
            if back is not None:  # the retreat leads: the home is the sensor it flies into
                wanted = back.J * back.target
            elif max(map(abs, v_p.tolist())) > 1e-6:
                wanted = v_p
            else:
                wanted = _task_velocity(task_rows)
            lay.blind_rows(wanted, blind == "stop" and wanted is v_p, rows.start)
        lam = cfg.smoothing if constrained else 0.0
        v_prev = self._v_prev if self._v_prev is not None else v_p
        # A pilot command that meets every hard row passes unchanged when nothing pulls
        # elsewhere (no task, no smoothing towards another previous output): the soft
        # reachable-velocity rows shape a command only where a hard row binds, leaving
        # acceleration limits to the reference filter and the low-level loop.
        check = (
            self._check(lay, v_p)
            if not task_rows and (lam == 0.0 or v_prev.tolist() == v_p.tolist())
            else None
        )
        if check is not None and check[1] == 0.0:
            levels: tuple[LevelInfo, ...] = ()
            slack, status = _ZERO3, FilterStatus.CONSTRAINED
        else:
            check, levels, slack, status = self._solve(
                lay, v_p, v_prev, lam, soft_lb, soft_ub, task_rows
            )
        v, viol, active_idx = check
        solve_us = sum(lv.solve_us for lv in levels) if len(levels) != 1 else levels[0].solve_us
        if active_idx:
            name_id, sensor_id = lay.name_id, lay.sensor_id
            active = tuple(lay.name_list[k] for k in sorted({name_id[i] for i in active_idx}))
            act_sensors = tuple(
                lay.sensor_list[k]
                for k in sorted({sensor_id[i] for i in active_idx})
                if lay.sensor_list[k] is not None
            )
        else:
            active = act_sensors = ()
        if (
            status is FilterStatus.CONSTRAINED
            and not active
            and max(map(abs, slack.tolist())) <= 1e-4
        ):
            status = FilterStatus.NOMINAL
        self._v_prev = v.copy()
        intervention = math.dist(v.tolist(), v_p.tolist())
        ttc = (
            lay.braking.time_to_collision(table_rows, readings.ranges, cfg.radius, v_p, R)
            if constrained
            else math.inf
        )
        fault_names = _flagged(lay.names, readings.fault)
        fault_reasons = _flagged(readings.reasons, readings.fault) if fault_names else ()
        held_names = () if held is None else _flagged(lay.names, held)
        folded_names = _flagged(lay.names, readings.folded) if radar.mode == "targets" else ()
        return FilterResult(
            velocity=v,
            status=status,
            pilot=v_p,
            sensor_fault=bool(fault_names),
            fault_sensors=fault_names,
            fault_reasons=fault_reasons,
            held_sensors=held_names,
            folded_sensors=folded_names,
            home_sensor=lay.names[lay.home] if lay.mz else None,
            active=active,
            active_sensors=act_sensors,
            slack=slack.copy(),
            intervention=intervention,
            ttc=ttc,
            override=bool(ttc < cfg.t_safe and intervention > 1e-3),
            max_violation=viol,
            solve_us=solve_us,
            total_us=(time.perf_counter() - t0) * 1e6,
            levels=levels,
            rows=HardRows(lay.row_names, hard_A.copy(), ub.copy()),
        )

    def _solve(
        self,
        lay: _Layout,
        v_p: np.ndarray,
        v_prev: np.ndarray,
        lam: float,
        soft_lb: np.ndarray,
        soft_ub: np.ndarray,
        task_rows: Sequence[TaskRow],
    ) -> tuple[_Checked, tuple[LevelInfo, ...], np.ndarray, FilterStatus]:
        """The cascade, then its fallbacks: ``(check, levels, slack, status)``."""
        ub = lay.ub
        cas = lay.cascade.solve(lay.lb, ub, soft_lb, soft_ub, v_p, v_prev, lam, task_rows)
        levels = cas.levels
        check = self._check(lay, cas.v) if cas.ok else None
        if check is not None:
            return check, levels, cas.slack, FilterStatus.CONSTRAINED
        cas = lay.cascade.solve(lay.lb, ub, _NEG_INF3, _POS_INF3, v_p, v_prev, lam, ())
        levels += cas.levels
        check = self._check(lay, cas.v) if cas.ok else None
        if check is not None:
            return check, levels, _ZERO3, FilterStatus.FALLBACK_NO_SOFT
        sol = lay.fallback.solve(lay.cascade.hard_A[: lay.m_brake], ub[: lay.m_brake], v_p)
        levels += (LevelInfo("min_violation", sol.ok, sol.status, sol.solve_us, float("nan")),)
        # v = 0 satisfies every braking row (all bounds are >= 0), so an answer that
        # violates them is worse than stopping and is rejected.
        check = self._check(lay, sol.x[:3]) if sol.ok else None
        if check is not None:
            return check, levels, _ZERO3, FilterStatus.FALLBACK_MIN_VIOLATION
        stop = self._check(lay, np.zeros(3), accept_any=True)
        assert stop is not None
        return stop, levels, _ZERO3, FilterStatus.FALLBACK_STOP

    def _recovery(
        self,
        lay: _Layout,
        radar: RadarScan,
        fault: np.ndarray,
        ranges: np.ndarray,
        R: np.ndarray,
    ) -> TaskRow | None:
        """The retreat row when a reading is inside the margin (:mod:`~safefly.tasks.recovery`).

        Faulty sensors do not count. Directions: the sensors' boresights, or in
        ``targets`` mode the nearest target's bearing.
        """
        cfg = self.config
        margin = cfg.margin + cfg.radius
        fault_l = fault.tolist()
        seen = zip(ranges.tolist(), fault_l, strict=True)
        nearest = min([math.inf if f else r for r, f in seen])
        if not nearest < margin - lay.recovery.deadband:  # the common case: nothing inside
            return None
        ranges = np.where(fault, np.inf, ranges)
        dirs = lay.boresights.copy()
        if radar.mode == "targets":
            for i, tg in enumerate(radar.targets):
                if len(tg) and not fault_l[i]:
                    tg = np.asarray(tg, dtype=float)
                    col = tg[:, 0].tolist()
                    # the first nearest, as np.argmin finds it (which also takes a NaN)
                    k = col.index(min(col)) if not math.isnan(sum(col)) else int(np.argmin(col))
                    u = tg[k, 1:]
                    dirs[i] = u / math.sqrt(u.dot(u))  # np.linalg.norm(u)
                    ranges[i] = min(ranges[i], col[k])
        return recovery_row(ranges, dirs @ R.T, margin, lay.recovery)

    def _user_rows(self, lay: _Layout, tick: FilterTick) -> None:
        """Write the user constraints' rows, each as two one-sided rows (module doc)."""
        k = lay.r_user
        for c, (kind, m) in zip(self.constraints, self._user, strict=True):
            one_sided(c.rows(tick), kind, m, lay.cascade.A, lay.ub, k)
            k += 2 * m

    def _check(self, lay: _Layout, v: np.ndarray, accept_any: bool = False) -> _Checked | None:
        """``(v clipped to the box, max hard violation, binding row indices)`` or None.

        None when ``v`` is not finite, leaves the box, or violates a hard row by more
        than :data:`HARD_TOL` (unless ``accept_any``).
        """
        vmax = self.config.v_max
        x, y, z = v.tolist()
        ax, ay, az = abs(x), abs(y), abs(z)
        # NaN compares False, so a non-finite v is rejected here too.
        if not max(ax, ay, az) <= vmax + HARD_TOL:
            return None
        if ax > vmax or ay > vmax or az > vmax:
            x, y, z = (min(max(c, -vmax), vmax) for c in (x, y, z))
        v = np.array((x, y, z))
        binding = lay.binding
        viol, k = _hard_margins(lay.cascade.A, lay.ub, lay.m_brake, v, vmax, binding)
        if viol > HARD_TOL and not accept_any:
            return None
        return v, viol, binding[:k].tolist()


def _first_ids(names: tuple) -> tuple[tuple, tuple[int, ...]]:
    """``(distinct names in order of first appearance, id of each entry)``."""
    distinct = tuple(dict.fromkeys(names))
    index = {n: k for k, n in enumerate(distinct)}
    return distinct, tuple(index[n] for n in names)


def _task_rows(
    tasks: Sequence[Task | TaskRow], radar: RadarScan, state: VehicleState | None
) -> list[TaskRow]:
    """This tick's task rows: ``rows()`` of multi-row tasks, else ``row()`` when not None.

    A :class:`~safefly.tasks.base.TaskRow` given directly is taken as it is.
    """
    out: list[TaskRow] = []
    for t in tasks:
        if isinstance(t, TaskRow):
            out.append(t)
            continue
        many = getattr(t, "rows", None)
        if many is not None:
            out.extend(many(radar, state))
        else:
            r = t.row(radar, state)
            if r is not None:
                out.append(r)
    return out


def _task_velocity(rows: Sequence[TaskRow]) -> np.ndarray:
    """The velocity the task rows ask for, ``Σ Jᵀ·target / |J|²`` [m/s] (zero if none).

    With the pilot's stick at rest, the blind-zone home follows this direction (an
    altitude hold climbing under the up sensor, say).
    """
    out = np.zeros(3)
    for r in rows:
        J = np.asarray(r.J, dtype=float)
        jj = float(J @ J)
        if jj > 0.0 and math.isfinite(r.target):
            out += J * (r.target / jj)
    return out


def _flagged(names: tuple[str, ...], flags: np.ndarray) -> tuple[str, ...]:
    """The ``names`` whose entry of ``flags`` (bool, one per name) is set."""
    f = flags.tolist()
    return tuple(itertools.compress(names, f)) if any(f) else ()


def _checked_vector(x: object, name: str) -> np.ndarray:
    """``x`` as a float array, or :class:`InputError` naming ``name`` unless it is finite
    with shape (3,)."""
    p = np.asarray(x, dtype=float)
    if p.shape != (3,) or not math.isfinite(sum(p.tolist())):
        raise InputError(f"{name} must be finite with shape (3,), got {p}")
    return p


def _check_pilot(pilot_cmd: np.ndarray) -> np.ndarray:
    if type(pilot_cmd) is np.ndarray and pilot_cmd.dtype == np.float64:
        v = pilot_cmd.copy()  # the common case: skip the conversion machinery
    else:
        try:
            v = np.array(pilot_cmd, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"pilot_cmd must be a numeric array of shape (3,): {exc}") from exc
    if v.shape != (3,):
        raise InputError(f"pilot_cmd must have shape (3,), got {v.shape}")
    x, y, z = v.tolist()
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise InputError(f"pilot_cmd must be finite, got {v}")
    return v


@jit
def _hard_margins(
    A: np.ndarray,
    ub: np.ndarray,
    m_brake: int,
    v: np.ndarray,
    vmax: float,
    binding: np.ndarray,
) -> tuple[float, int]:
    """Margins of the hard rows at ``v`` (3,), compiled: ``ub − A[:, :3]·v`` for the rows
    before ``m_brake`` (``A`` the cascade's (m, 6) matrix, ``ub`` (m_hard,)), ``v_max −
    |v_i|`` for the three box rows after them. Writes the rows with a margin below
    :data:`ACTIVE_TOL` into ``binding``; returns the largest violation ``max(−min margin,
    0)`` [m/s] and how many rows bind."""
    worst = np.inf
    k = 0
    for i in range(len(ub)):
        if i < m_brake:
            margin = ub[i] - (A[i, 0] * v[0] + A[i, 1] * v[1] + A[i, 2] * v[2])
        else:
            margin = vmax - abs(v[i - m_brake])
        worst = min(worst, margin)
        if margin < ACTIVE_TOL:
            binding[k] = i
            k += 1
    return max(-worst, 0.0), k
