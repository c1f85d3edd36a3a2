"""NSB on a known map as a hierarchical QP with set-based (inequality) obstacle tasks.

The thesis' NSB (§4.4) has an equality obstacle task ``‖x − x_o‖ = R_thresh`` that must be
switched on and off by hand (task activation, §4.4.6) and locks where the null-space
contribution of the goal task vanishes (§5.3.1). Here the obstacle task is a *set*:
``clearance_i(p) ≥ d_safe`` for every known primitive, written at the velocity level as
the braking half-plane ::

    −n_i · v ≤ v_ok(c_i) = min( v_brake(c_i − d_safe), k_c · (c_i − d_safe) )

where ``c_i`` is the body clearance to primitive ``i`` [m], ``n_i`` the unit normal
pointing away from it, ``v_brake(s)`` the speed from which the drone stops within ``s``
after a reaction delay ``t_delay`` at deceleration ``a_brake``
(:class:`~safefly.braking_law.BrakingLaw`), and ``k_c`` a linear cap that makes the approach
to the boundary smooth. Inside the margin (``c_i < d_safe``) the bound is negative, i.e. the drone
backs out at up to ``recover_speed``.

Point rows (the local radar map: unmapped obstacles the radar sees) use a different law,
``v_ok = v_brake'(c_i − d_safe)`` with the radar filter's own braking model
(``point_a_brake``, ``point_t_delay``, by default :data:`~safefly.defaults.A_BRAKE` and
:data:`~safefly.defaults.T_DELAY` as in :class:`safefly.filter.FilterConfig`) and *no*
linear cap: the radar filter brakes for the same obstacles with the same model underneath,
so a stricter cascade row would only throttle a pass (with ``k_c`` a point at 1.5 m
clearance would allow 0.2 m/s of approach). A point row limits
the approach speed toward the point to what the drone can still stop from; the tangential
speed is free. Inside the margin points back off like every other row.

These rows are level 1 (hard) of :class:`safefly.hqp.Cascade`; the reach-goal task
``v = v_goal`` is its objective. An inactive set task has no
effect at all (no activation rule), and the goal task slides along a binding one, so there
is no "lock" unless the goal pulls exactly into the obstacle normal (then the planner in
:mod:`safefly.hybrid.planner` supplies an intermediate waypoint).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.braking_law import BrakingLaw, stop_speed
from safefly.defaults import A_BRAKE, D_SAFE, MAP_A_BRAKE, RADIUS, T_DELAY, V_MAX
from safefly.errors import ConfigError, InputError
from safefly.hqp.cascade import Cascade
from safefly.jit import jit, kernel_array
from safefly.solvers.registry import make_solver
from safefly.validation import check_numbers

_FD_STEP = 1e-4
#: No mapped primitives' distances; no local points. Writeable, as the kernels take them.
_NO_DIST, _NO_POINTS = np.zeros((7, 1)), np.zeros((0, 3))
_FACE_NAMES = ("wall_x0", "wall_x1", "wall_y0", "wall_y1", "floor", "roof")


@dataclass(frozen=True)
class GlobalHQPConfig:
    """Parameters of :class:`GlobalHQP` (SI units).

    Attributes
    ----------
    d_safe : float
        Clearance to keep to every known surface [m].
    radius : float
        Body radius [m].
    a_brake : float
        Deceleration assumed for stopping on the map rows [m/s²]
        (:data:`~safefly.defaults.MAP_A_BRAKE`, gentler than the radar filter's).
    t_delay : float
        Reaction delay before braking [s].
    k_clear : float
        Linear cap ``k_c`` of the allowed approach speed per metre of spare clearance [1/s]
        (map rows; inside the margin also the back-off gain of point rows).
    recover_speed : float
        Largest back-off speed asked for inside the margin [m/s].
    v_max : float
        Speed box per world axis [m/s].
    a_max : float
        Reachable-velocity bound ``|v − v_now| ≤ a_max·dt`` (soft rows) [m/s²].
    dt : float
        Controller period [s].
    influence : float
        Primitives with a clearance above this get no row this tick [m].
    point_a_brake : float
        Deceleration of the point rows' braking law [m/s²] (the radar filter's default).
    point_t_delay : float
        Reaction delay of the point rows' braking law [s] (the radar filter's default).
    n_points : int
        Row slots for extra point obstacles (the local radar map).
    backend : str
        QP backend name for :func:`safefly.solvers.registry.make_solver`.
    """

    d_safe: float = D_SAFE
    radius: float = RADIUS
    a_brake: float = MAP_A_BRAKE
    t_delay: float = T_DELAY
    k_clear: float = 0.4
    recover_speed: float = 0.5
    v_max: float = V_MAX
    a_max: float = 10.0
    dt: float = 0.05
    influence: float = 6.0
    point_a_brake: float = A_BRAKE
    point_t_delay: float = T_DELAY
    n_points: int = 8
    backend: str = "daqp"

    def __post_init__(self) -> None:
        positive = ("radius", "a_brake", "k_clear", "v_max", "a_max", "dt", "influence")
        positive += ("point_a_brake",)
        nonneg = ("d_safe", "t_delay", "recover_speed", "point_t_delay")
        check_numbers(self, "hybrid", positive, nonneg)
        val = self.n_points
        if isinstance(val, bool) or not isinstance(val, int) or not 0 <= val <= 64:
            raise ConfigError(f"hybrid.n_points must be an integer in [0, 64], got {val!r}")

    @property
    def map_law(self) -> BrakingLaw:
        """Braking law of the map rows (``a_brake``, ``t_delay``) on spare clearance."""
        return BrakingLaw.shared(0.0, 0.0, self.a_brake, self.t_delay)

    @property
    def point_law(self) -> BrakingLaw:
        """Braking law of the point rows (``point_a_brake``, ``point_t_delay``)."""
        return BrakingLaw.shared(0.0, 0.0, self.point_a_brake, self.point_t_delay)


@dataclass(frozen=True)
class GlobalStep:
    """One solve of :class:`GlobalHQP`.

    Attributes
    ----------
    velocity : ndarray, shape (3,)
        Commanded world velocity [m/s] (zeros when no level could be solved).
    ok : bool
        Level 1 was solved with the nominal bounds.
    status : str
        ``"free"`` (no row binding), ``"sliding"`` (some set task binding), ``"relaxed"``
        (nominal rows infeasible, solved without back-off), ``"stop"`` (nothing solved).
    binding : tuple of str
        Names of the obstacle rows at their bound.
    min_clearance : float
        Smallest body clearance to the known map and the extra points this tick [m].
    solve_us : float
        Total backend time over the levels [µs].
    """

    velocity: np.ndarray
    ok: bool
    status: str
    binding: tuple[str, ...]
    min_clearance: float
    solve_us: float


def approach_limit(clearance: np.ndarray, cfg: GlobalHQPConfig) -> np.ndarray:
    """Allowed approach speed ``v_ok`` [m/s] of map rows for body clearances (k,) [m].

    ``v_ok = min(v_brake(s), k_c·s)`` with ``s = c − d_safe``; for ``s < 0`` it is
    ``max(k_c·s, −recover_speed)`` (a back-off request).
    """
    c = np.array(clearance, dtype=float).reshape(-1)
    return _limits(c, len(c), cfg)


def point_approach_limit(clearance: np.ndarray, cfg: GlobalHQPConfig) -> np.ndarray:
    """Allowed approach speed ``v_ok`` [m/s] of point rows for body clearances (k,) [m].

    ``v_ok = v_brake'(s)`` with ``s = c − d_safe`` and the radar filter's braking model
    (``point_a_brake``, ``point_t_delay``), no linear cap; for ``s < 0`` the same back-off
    request as :func:`approach_limit`.
    """
    return _limits(np.array(clearance, dtype=float).reshape(-1), 0, cfg)


def _limits(c: np.ndarray, m_map: int, cfg: GlobalHQPConfig) -> np.ndarray:
    """:func:`approach_limit` of the first ``m_map`` clearances ``c`` (k,) [m] and
    :func:`point_approach_limit` of the others, in one compiled pass."""
    out = np.empty(len(c))
    mp, pt = cfg.map_law, cfg.point_law
    _approach_limits(
        c,
        m_map,
        cfg.d_safe,
        cfg.k_clear,
        cfg.recover_speed,
        2.0 * mp.a_brake,
        mp.a_brake * mp.t_delay,
        2.0 * pt.a_brake,
        pt.a_brake * pt.t_delay,
        out,
    )
    return out


@jit
def _fill_clearances(
    p: np.ndarray,
    size: np.ndarray,
    radius: float,
    d: np.ndarray,
    two_step: float,
    q: np.ndarray,
    c: np.ndarray,
    n: np.ndarray,
) -> None:
    """:meth:`GlobalHQP.clearances`, compiled, into ``c`` (m_obst,) and ``n`` (m_obst, 3)
    (the face normals already in ``n[0:6]``, the rest zero, ``c`` all ``inf``).

    The six tank faces' clearances at ``p`` (3,) in a tank of ``size`` (3,) [m]; per mapped
    primitive ``j`` (columns ``1 …`` of ``d`` (7, 1 + n_obs), its distances at ``p``, then
    at ``p`` plus and minus a step along x, y, z, ``two_step`` apart) the clearance and
    the central-difference gradient, normalised (left as it is when shorter than 1e-9);
    then the points ``q`` (j, 3) [m] in the slots after them, in the order given, each at
    least 1e-9 m away. Clearances less ``radius`` [m].
    """
    px, py, pz = p[0], p[1], p[2]
    sx, sy, sz = size[0], size[1], size[2]
    c[0], c[1] = px - radius, (sx - px) - radius
    c[2], c[3] = py - radius, (sy - py) - radius
    c[4], c[5] = pz - radius, (sz - pz) - radius
    n_obs = d.shape[1] - 1
    for j in range(n_obs):
        g0 = (d[1, j + 1] - d[4, j + 1]) / two_step
        g1 = (d[2, j + 1] - d[5, j + 1]) / two_step
        g2 = (d[3, j + 1] - d[6, j + 1]) / two_step
        norm = np.sqrt((g0 * g0 + g1 * g1) + g2 * g2)
        if not norm > 1e-9:
            norm = 1.0
        c[6 + j] = d[0, j + 1] - radius
        n[6 + j, 0], n[6 + j, 1], n[6 + j, 2] = g0 / norm, g1 / norm, g2 / norm
    j0 = 6 + n_obs
    for s in range(q.shape[0]):
        dx, dy, dz = px - q[s, 0], py - q[s, 1], pz - q[s, 2]
        dd = max(np.sqrt((dx * dx + dy * dy) + dz * dz), 1e-9)
        c[j0 + s] = dd - radius
        n[j0 + s, 0], n[j0 + s, 1], n[j0 + s, 2] = dx / dd, dy / dd, dz / dd


@jit
def _approach_limits(
    c: np.ndarray,
    m_map: int,
    d_safe: float,
    k_clear: float,
    recover: float,
    map_two_a: float,
    map_at: float,
    point_two_a: float,
    point_at: float,
    out: np.ndarray,
) -> None:
    """:func:`_limits`, compiled: per clearance the braking law's speed on the spare
    clearance ``s = c − d_safe`` (:meth:`~safefly.braking_law.BrakingLaw.speed` of a law
    without stand-off), capped at ``k_c·s`` on the first ``m_map``; a back-off request
    ``max(k_c·s, −recover)`` where ``s < 0``."""
    for i in range(len(c)):
        s = c[i] - d_safe
        if not s >= 0.0:
            out[i] = max(k_clear * s, -recover)
            continue
        if i < m_map:
            out[i] = min(stop_speed(s, 0.0, map_two_a, map_at), k_clear * s)
        else:
            out[i] = stop_speed(s, 0.0, point_two_a, point_at)


@jit
def _within(
    A: np.ndarray,
    m: int,
    lb: np.ndarray,
    ub: np.ndarray,
    v: np.ndarray,
    soft_lb: np.ndarray,
    soft_ub: np.ndarray,
) -> bool:
    """:meth:`GlobalHQP._admissible`, compiled: ``lb − 1e-9 ≤ A[:m, :3]·v ≤ ub + 1e-9``
    (``A`` the cascade's (·, 6) matrix) and ``soft_lb ≤ v ≤ soft_ub``."""
    for k in range(3):
        if not soft_lb[k] <= v[k] <= soft_ub[k]:
            return False
    for i in range(m):
        a = A[i, 0] * v[0] + A[i, 1] * v[1] + A[i, 2] * v[2]
        if not (a <= ub[i] + 1e-9 and a >= lb[i] - 1e-9):
            return False
    return True


class GlobalHQP:
    """Set-based NSB on a known map, solved as a cascade of QPs.

    Parameters
    ----------
    world : safefly.world.World
        The map (pass ``world.known_only()``: only what the drawing shows).
    config : GlobalHQPConfig, optional
        Parameters.

    Raises
    ------
    ConfigError
        Bad config or unknown backend.
    """

    def __init__(self, world: object, config: GlobalHQPConfig | None = None) -> None:
        self.config = cfg = config or GlobalHQPConfig()
        self.world = world
        self.size = np.asarray(getattr(world, "tank").size, dtype=float)  # noqa: B009
        self.n_obs = len(getattr(world, "obstacles"))  # noqa: B009
        self.names = (
            _FACE_NAMES
            + tuple(f"obstacle{i}" for i in range(self.n_obs))
            + tuple(f"point{i}" for i in range(cfg.n_points))
        )
        self.m_obst = len(self.names)
        self.m_hard = self.m_obst + 3
        try:
            solver = make_solver(cfg.backend)
        except Exception as exc:  # any backend failure becomes a ConfigError naming it
            raise ConfigError(f"hybrid.backend: {exc}") from None
        tol = 1e-7 if cfg.backend == "daqp" else 1e-4
        self.cascade = Cascade(solver, self.m_hard, 0, np.ones(3), 1e3, freeze_tol=tol)
        self.cascade.hard_A[self.m_obst :, :] = np.eye(3)
        self.lb = np.full(self.m_hard, -np.inf)
        self.ub = np.full(self.m_hard, np.inf)
        self.lb[self.m_obst :] = -cfg.v_max
        self.ub[self.m_obst :] = cfg.v_max
        # inward unit normals of the six tank faces, in _FACE_NAMES order
        self._face_n = np.array(
            [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float
        )
        self._fd = np.vstack([np.zeros(3), _FD_STEP * np.eye(3), -_FD_STEP * np.eye(3)])

    def clearances(
        self, position: np.ndarray, points: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Body clearances and away-normals of every obstacle row.

        Parameters
        ----------
        position : ndarray, shape (3,)
            Drone position [m].
        points : ndarray, shape (k, 3), optional
            Extra point obstacles (at most ``n_points`` are used: the nearest).

        Returns
        -------
        clearance : ndarray, shape (m_obst,)
            Body clearance [m] (``inf`` for unused point slots).
        normal : ndarray, shape (m_obst, 3)
            Unit vector pointing away from the obstacle.
        """
        p = kernel_array(np.reshape(position, 3))
        c = np.full(self.m_obst, np.inf)
        n = np.zeros((self.m_obst, 3))
        n[0:6] = self._face_n
        # the mapped primitives' distances at p and at p ± _FD_STEP along each axis
        d = kernel_array(self.world.obstacle_distances(p + self._fd)) if self.n_obs else _NO_DIST  # type: ignore[attr-defined]
        k = self.config.n_points
        q = _NO_POINTS
        if points is not None and k:
            pts = np.asarray(points, dtype=float).reshape(-1, 3)
            # the k nearest, nearest first in np.argsort's order: points at equal distances
            # are common (a range arc is at one distance from the pose that read it), and
            # which of them get a slot changes the flight
            q = kernel_array(pts[np.argsort(np.linalg.norm(p - pts, axis=1))[:k]])
        _fill_clearances(p, self.size, self.config.radius, d, 2.0 * _FD_STEP, q, c, n)
        return c, n

    def solve(
        self,
        position: np.ndarray,
        velocity: np.ndarray,
        v_goal: np.ndarray,
        points: np.ndarray | None = None,
        ignore_floor: bool = False,
    ) -> GlobalStep:
        """One tick of the cascade.

        Parameters
        ----------
        position, velocity : ndarray, shape (3,)
            Drone position [m] and velocity [m/s].
        v_goal : ndarray, shape (3,)
            Reach-goal velocity (lowest-priority task) [m/s].
        points : ndarray, shape (k, 3), optional
            Extra point obstacles (local radar map), world frame [m].
        ignore_floor : bool
            Drop the floor row (take-off and landing).

        Raises
        ------
        InputError
            Non-finite or wrongly shaped inputs.
        """
        p = _vec3(position, "position")
        v_now = _vec3(velocity, "velocity")
        vg = _vec3(v_goal, "v_goal")
        cfg = self.config
        c, n = self.clearances(p, points)
        use = c < cfg.influence
        if ignore_floor:
            use[4] = False
        vok = _limits(c, self.m_map, cfg)
        A = self.cascade.hard_A
        A[: self.m_obst] = -n
        self.ub[: self.m_obst] = np.where(use, vok, np.inf)
        self.lb[: self.m_obst] = -np.inf
        reach = cfg.a_max * cfg.dt
        soft_lb, soft_ub = v_now - reach, v_now + reach
        if self._admissible(vg, soft_lb, soft_ub):
            # the goal velocity keeps every row: it is the cascade's answer, no solve needed
            return self._step(vg.copy(), True, "free", c, use, ignore_floor, 0.0)
        res = self.cascade.solve(self.lb, self.ub, soft_lb, soft_ub, vg, v_now, 0.0)
        status = "free"
        ok = res.ok
        if not res.ok:
            # corner between back-off requests: keep position instead of pushing away
            self.ub[: self.m_obst] = np.where(use, np.maximum(vok, 0.0), np.inf)
            res = self.cascade.solve(self.lb, self.ub, soft_lb, soft_ub, vg, v_now, 0.0)
            status = "relaxed"
        us = float(sum(lv.solve_us for lv in res.levels))
        if not res.ok or not all(map(math.isfinite, res.v.tolist())):
            return self._step(None, False, "stop", c, use, ignore_floor, us)
        v = np.minimum(np.maximum(res.v, -cfg.v_max), cfg.v_max)
        return self._step(v, ok, status, c, use, ignore_floor, us)

    @property
    def m_map(self) -> int:
        """Number of map rows: the tank's six faces and the mapped primitives."""
        return self.m_obst - self.config.n_points

    def map_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """The map rows of the last :meth:`solve`: ``A`` (m_map, 3) and ``ub`` (m_map,).

        Each row is ``−n·v ≤ v_ok`` (``+inf`` beyond the influence distance); copies.
        """
        m = self.m_map
        return self.cascade.hard_A[:m].copy(), self.ub[:m].copy()

    def _admissible(self, v: np.ndarray, soft_lb: np.ndarray, soft_ub: np.ndarray) -> bool:
        """Whether ``v`` (3,) [m/s] meets every hard row (as set for this tick) and the
        reachable-velocity rows ``soft_lb ≤ v ≤ soft_ub``."""
        return _within(self.cascade.A, self.m_hard, self.lb, self.ub, v, soft_lb, soft_ub)

    def _step(
        self,
        v: np.ndarray | None,
        ok: bool,
        status: str,
        c: np.ndarray,
        use: np.ndarray,
        ignore_floor: bool,
        us: float,
    ) -> GlobalStep:
        """The :class:`GlobalStep` of answer ``v`` (None: stop) given this tick's rows."""
        c_l, use_l = c.tolist(), use.tolist()  # (finite or +inf: the position is checked)
        cmin = min(c_l[:4] + c_l[5:]) if ignore_floor else min(c_l)
        if v is None:
            return GlobalStep(np.zeros(3), False, "stop", (), cmin, us)
        slack = self.ub[: self.m_obst] - self.cascade.hard_A[: self.m_obst] @ v
        rows = zip(self.names, use_l, slack.tolist(), strict=True)
        binding = tuple(name for name, u, s in rows if u and s < 1e-4)
        if binding and status == "free":
            status = "sliding"
        return GlobalStep(v, ok, status, binding, cmin, us)


def _vec3(x: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (3,) or not all(map(math.isfinite, a.tolist())):
        raise InputError(f"GlobalHQP: {what} must be 3 finite numbers, got {x!r}")
    return a
