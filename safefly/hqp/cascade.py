"""Hierarchical least squares as a cascade of small QPs with frozen slacks (Kanoun style).

Decision variable ``x = [v (3), s (3)]``: world velocity and the slacks of the soft
(reachable-velocity) rows. Fixed row layout (constant, so the solver pattern never
changes)::

    [0, m_hard)            hard rows on v              (braking, targets, speed box)
    [m_hard, +3)           soft rows   v − s           (reachable velocities)
    [+3, +6)               slack rows  s               (free; frozen at level 1's optimum)
    [+6, +6 + n_tasks)     task rows   J v             (free; frozen at level 2's optimum)

Level 1 (safety) minimises ``‖v − v_pilot‖²_W + λ‖v − v_prev‖² + ρ‖s‖²`` subject to the
hard rows: with no level-2 task this is the only QP (the fast path). With tasks, its slack
is frozen, level 2 minimises ``Σ‖J_k v − e_k‖²`` (+ a 1e-6 regulariser) in what remains,
its task values ``J_k v`` are frozen, and level 3 re-solves the pilot objective in that
null space. A failed lower level keeps the higher level's answer.

Every QP is posed to the backend under the name of its level (``note_level``, see
:class:`~safefly.solvers.base.QPSolver`), so a recording wrapper can label it.

On an iterative backend (``tolerance > 0``: OSQP) the task levels are posed differently,
because their objectives are flat: ``Σ‖J_k v − e_k‖²`` fixes only the task directions, so
each is in effect a small degenerate LP on the braking facets, on which ADMM stalls
(thousands of iterations, or none enough). Such a level is solved by proximal-point
steps instead: ``min f(x) + μ‖x − x_j‖²`` from ``x_0`` = the answer of the level above,
each a strictly convex QP with the same matrix (only ``q`` changes, so no
refactorisation), until a step moves the level's objective metric by less than the
backend's tolerance; the iterates converge to a minimiser of ``f`` over the frozen set.
Frozen quantities keep a band of :data:`FREEZE_FACTOR` × the backend's tolerance, so a
level above answered to that accuracy cannot make the one below infeasible. An exact
backend (``tolerance = 0``: DAQP) gets the single regularised QP per level.

A task level whose rows the answer above already meets (equality rows within
``met_tol``, bands within ``freeze_tol``) would return that answer again: it is frozen
there without a QP, and when every task level is met the pilot level is skipped too (its
objective is level 1's, on a subset of level 1's feasible set that still holds level 1's
optimum). On the single-level (equality rows) path, when a row marked ``over_soft`` stays
unmet (residual above ``met_tol``, or level 2 infeasible) because level 1 bought comfort
with the soft rows' slack, level 2 is re-solved with that slack free (level
``"tasks:soft"``): such a behaviour outranks the reachable-velocity rows, never the hard
ones.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from safefly.errors import ConfigError
from safefly.solvers.base import QPSolution, QPSolver
from safefly.tasks.base import TaskRow

_REG = 1e-6
#: Proximal weight μ of the task levels on an iterative backend [-] (the level
#: objectives have curvature 2 along each task row, so a step contracts by μ/(μ+1)).
PROX_WEIGHT = 0.5
#: Proximal steps of one task level at most (on an iterative backend).
PROX_STEPS = 25
#: Half-width of a frozen band on an iterative backend, in multiples of its tolerance
#: (3 × OSQP's 1e-5: the band stays narrower than 1e-4, which OSQP treats as an
#: equality row with a stiffer step, instead of a thin slab it converges on slowly).
FREEZE_FACTOR = 3.0


@dataclass(frozen=True)
class LevelInfo:
    """Outcome of one level of the cascade.

    Attributes
    ----------
    name : str
        ``"safety"``, ``"tasks"`` or ``"pilot"``.
    ok : bool
        The QP was solved.
    status : str
        Backend status.
    solve_us : float
        Backend time [µs].
    residual : float
        Level residual: slack norm (safety), task residual norm (tasks) [m/s]; NaN for pilot.
    """

    name: str
    ok: bool
    status: str
    solve_us: float
    residual: float


@dataclass(frozen=True)
class CascadeResult:
    """Result of :meth:`Cascade.solve`.

    Attributes
    ----------
    ok : bool
        Level 1 was solved (``v`` then satisfies the hard rows).
    v : ndarray, shape (3,)
        Velocity of the lowest level that solved [m/s] (NaN when not ok).
    slack : ndarray, shape (3,)
        Slack of the soft rows [m/s].
    levels : tuple of LevelInfo
        One entry per level solved, in order (the proximal steps of a task level on an
        iterative backend count as one entry, their times summed).
    """

    ok: bool
    v: np.ndarray
    slack: np.ndarray
    levels: tuple[LevelInfo, ...]


class Cascade:
    """Owns the preallocated QP arrays and runs the levels on one solver.

    Parameters
    ----------
    solver : QPSolver
        Backend (set up here, once).
    m_hard : int
        Number of hard rows on v.
    n_tasks : int
        Task slots (maximum number of level-2 rows).
    weights : ndarray, shape (3,)
        Pilot tracking weights W (diagonal) [-].
    slack_weight : float
        ρ, price of slack on the soft rows.
    freeze_tol : float
        Half-width of the band a frozen quantity may move in at lower levels [m/s]; must
        exceed the backend's feasibility accuracy (else an inexact level-1 answer makes
        level 2 infeasible): ~1e-7 for exact solvers. Raised to :data:`FREEZE_FACTOR`
        × ``solver.tolerance`` for an iterative backend.
    met_tol : float
        Task residual [m/s] up to which an equality row counts as met (skip of levels
        2–3, ``over_soft`` re-solve).
    """

    def __init__(
        self,
        solver: QPSolver,
        m_hard: int,
        n_tasks: int,
        weights: np.ndarray,
        slack_weight: float,
        freeze_tol: float = 1e-7,
        met_tol: float = 1e-3,
    ) -> None:
        self.solver = solver
        #: Accuracy of the backend's answers [m/s]; > 0 selects the proximal task levels.
        self.tolerance = float(getattr(solver, "tolerance", 0.0))
        self.freeze_tol = max(float(freeze_tol), FREEZE_FACTOR * self.tolerance)
        self._note = getattr(solver, "note_level", None)
        self.met_tol = float(met_tol)
        self.m_hard, self.n_tasks = int(m_hard), int(n_tasks)
        self.r_soft = self.m_hard
        self.r_slack = self.m_hard + 3
        self.r_task = self.m_hard + 6
        self.m = self.r_task + self.n_tasks
        self.W = np.asarray(weights, dtype=float)
        self._m2W_l = (-2.0 * self.W).tolist()
        self.rho = float(slack_weight)
        m = self.m
        self.A = np.zeros((m, 6))
        self.l = np.full(m, -np.inf)
        self.u = np.full(m, np.inf)
        self.A[self.r_soft : self.r_slack, 0:3] = np.eye(3)
        self.A[self.r_soft : self.r_slack, 3:6] = -np.eye(3)
        self.A[self.r_slack : self.r_task, 3:6] = np.eye(3)
        self.A[: self.m_hard, 0] = 1.0  # placeholder until the first data arrives
        self.A[self.r_task :, 0] = 1.0
        self.P = np.zeros((6, 6))
        self._P_reg = np.diag(np.full(6, 2.0 * _REG))
        self.q = np.zeros(6)
        self._P_cache: dict[float, np.ndarray] = {}
        A_pattern = np.zeros((m, 6), dtype=bool)
        A_pattern[: self.m_hard, 0:3] = True
        A_pattern[self.r_soft : self.r_slack, :] = self.A[self.r_soft : self.r_slack] != 0
        A_pattern[self.r_slack : self.r_task, 3:6] = np.eye(3, dtype=bool)
        A_pattern[self.r_task :, 0:3] = True
        P_pattern = np.zeros((6, 6), dtype=bool)
        P_pattern[0:3, 0:3] = True
        P_pattern[3:6, 3:6] = np.eye(3, dtype=bool)
        P0 = self._pilot_objective(np.zeros(3), np.zeros(3), 0.0)
        solver.setup(P0, self.q, self.A, self.l, self.u, P_pattern, A_pattern)
        self._hard_l = self.l[: self.m_hard]
        self._hard_u = self.u[: self.m_hard]
        self._lower_dirty = False  # slack/task rows hold a previous cascade's bounds

    @property
    def hard_l(self) -> np.ndarray:
        """View of the hard rows' lower bounds, shape (m_hard,) (write into it and pass it
        to :meth:`solve` to skip a copy)."""
        return self._hard_l

    @property
    def hard_u(self) -> np.ndarray:
        """View of the hard rows' upper bounds, shape (m_hard,) (as :attr:`hard_l`)."""
        return self._hard_u

    @property
    def hard_A(self) -> np.ndarray:
        """View of the hard rows' matrix, shape (m_hard, 3) (write into it)."""
        return self.A[: self.m_hard, 0:3]

    def _pilot_objective(self, v_pilot: np.ndarray, v_prev: np.ndarray, lam: float) -> np.ndarray:
        """Write the pilot level's ``q`` into :attr:`q`; return its (cached) ``P``."""
        P = self._P_cache.get(lam)
        if P is None:
            P = np.diag(np.concatenate([2.0 * (self.W + lam), np.full(3, 2.0 * self.rho)]))
            if len(self._P_cache) < 8:
                self._P_cache[lam] = P
        q = self.q
        wx, wy, wz = self._m2W_l
        px, py, pz = v_pilot.tolist()
        if lam:
            ax, ay, az = ((2.0 * lam) * c for c in v_prev.tolist())
            q[0], q[1], q[2] = wx * px - ax, wy * py - ay, wz * pz - az
        else:
            q[0], q[1], q[2] = wx * px, wy * py, wz * pz
        q[3] = q[4] = q[5] = 0.0
        return P

    def _qp(self, name: str, P: np.ndarray, q: np.ndarray) -> QPSolution:
        """One QP of level ``name`` on the cascade's rows (announced to the backend)."""
        if self._note is not None:
            self._note(name)
        return self.solver.solve(P, q, self.A, self.l, self.u)

    def _task_qp(self, name: str, P: np.ndarray, q: np.ndarray, x0: np.ndarray) -> QPSolution:
        """A task level ``min ½x'Px + q'x`` on the cascade's rows.

        One QP on an exact backend; on an iterative one, proximal-point steps
        ``min ½x'Px + q'x + μ‖x − x_j‖²`` from ``x0`` (6,) (the level above's answer),
        until the step's objective metric ``√(Δx'PΔx/2)`` is at most the backend's
        tolerance or after :data:`PROX_STEPS` steps. Returns the last solved step, with
        the summed time and iterations; failed if the first step fails.
        """
        if self.tolerance <= 0.0:
            return self._qp(name, P, q)
        mu2 = 2.0 * PROX_WEIGHT
        Pp = P + mu2 * np.eye(6)
        x = x0
        best: QPSolution | None = None
        sol = None
        total_us, iters = 0.0, 0
        for _ in range(PROX_STEPS):
            sol = self._qp(name, Pp, q - mu2 * x)
            total_us += sol.solve_us
            iters += max(sol.iterations, 0)
            if not sol.ok:
                break
            d = sol.x - x
            x = sol.x.copy()
            best = sol
            if math.sqrt(max(0.5 * float(d @ P @ d), 0.0)) <= self.tolerance:
                break
        assert sol is not None
        last = best if best is not None else sol
        return QPSolution(last.x, best is not None, last.status, total_us, iters)

    def solve(
        self,
        hard_lb: np.ndarray,
        hard_ub: np.ndarray,
        soft_lb: np.ndarray,
        soft_ub: np.ndarray,
        v_pilot: np.ndarray,
        v_prev: np.ndarray,
        smoothing: float,
        tasks: Sequence[TaskRow] = (),
    ) -> CascadeResult:
        """Run the cascade (hard rows' matrix already written into :attr:`hard_A`).

        Parameters
        ----------
        hard_lb, hard_ub : ndarray, shape (m_hard,)
            Hard row bounds [m/s].
        soft_lb, soft_ub : ndarray, shape (3,)
            Reachable-velocity bounds [m/s] (``±inf`` to drop the soft rows).
        v_pilot, v_prev : ndarray, shape (3,)
            Pilot command and previous output [m/s].
        smoothing : float
            λ for this tick.
        tasks : sequence of TaskRow
            Level-2 rows (at most ``n_tasks``).
        """
        if len(tasks) > self.n_tasks:
            raise ConfigError(f"{len(tasks)} tasks given but only {self.n_tasks} task slots")
        l, u, A = self.l, self.u, self.A  # noqa: E741
        if hard_lb is not self._hard_l:
            l[: self.m_hard] = hard_lb
        if hard_ub is not self._hard_u:
            u[: self.m_hard] = hard_ub
        l[self.r_soft : self.r_slack] = soft_lb
        u[self.r_soft : self.r_slack] = soft_ub
        if self._lower_dirty:
            l[self.r_slack :] = -np.inf
            u[self.r_slack :] = np.inf
            self._lower_dirty = False
        P1 = self._pilot_objective(v_pilot, v_prev, smoothing)
        sol = self._qp("safety", P1, self.q)
        x = sol.x
        if not sol.ok:
            nan3 = np.full(3, np.nan)
            levels = [LevelInfo("safety", False, sol.status, sol.solve_us, math.nan)]
            return CascadeResult(False, nan3, nan3.copy(), tuple(levels))
        v = x[0:3].copy()
        slack = x[3:6].copy()
        levels = [
            LevelInfo(
                "safety", True, sol.status, sol.solve_us, math.hypot(slack[0], slack[1], slack[2])
            )
        ]
        if not tasks:
            return CascadeResult(True, v, slack, (levels[0],))
        if any(t.level != 0 or t.is_band for t in tasks):
            return self._solve_levels(v, slack, levels, v_pilot, v_prev, smoothing, tasks)
        if max(_residuals(tasks, v)) <= self.met_tol:
            return CascadeResult(True, v, slack, (levels[0],))
        J = np.array([t.J for t in tasks], dtype=float)
        e = np.array([t.target for t in tasks], dtype=float)
        # Level 2: freeze slack, minimise the task residuals.
        self._lower_dirty = True
        l[self.r_slack : self.r_task] = slack - self.freeze_tol
        u[self.r_slack : self.r_task] = slack + self.freeze_tol
        P, q = self.P, self.q
        P[:] = 0.0
        P[0:3, 0:3] = 2.0 * (J.T @ J) + 2.0 * _REG * np.eye(3)
        P[3, 3] = P[4, 4] = P[5, 5] = 2.0 * _REG
        q[0:3] = -2.0 * (J.T @ e) - 2.0 * _REG * v
        q[3:6] = -2.0 * _REG * slack
        sol2 = self._task_qp("tasks", P, q, np.concatenate([v, slack]))
        res = _residuals(tasks, sol2.x) if sol2.ok else [math.nan]
        levels.append(LevelInfo("tasks", sol2.ok, sol2.status, sol2.solve_us, math.hypot(*res)))
        over = [r for r, t in zip(res, tasks, strict=False) if t.over_soft]
        if any(t.over_soft for t in tasks) and (not sol2.ok or max(over) > self.met_tol):
            # a behaviour that outranks the comfort rows: give level 1's slack back
            l[self.r_slack : self.r_task] = -np.inf
            u[self.r_slack : self.r_task] = np.inf
            q[3:6] = 0.0
            soft = self._task_qp("tasks:soft", P, q, np.concatenate([v, slack]))
            res_s = math.hypot(*_residuals(tasks, soft.x)) if soft.ok else math.nan
            levels.append(LevelInfo("tasks:soft", soft.ok, soft.status, soft.solve_us, res_s))
            if soft.ok:
                sol2 = soft
        if not sol2.ok:
            return CascadeResult(True, v, slack.copy(), tuple(levels))
        v2 = sol2.x[0:3].copy()
        slack = sol2.x[3:6].copy()
        # Level 3: freeze the task values, pilot objective in the remaining null space.
        k = len(tasks)
        Jv = J @ v2
        A[self.r_task : self.r_task + k, 0:3] = J
        l[self.r_task : self.r_task + k] = Jv - self.freeze_tol
        u[self.r_task : self.r_task + k] = Jv + self.freeze_tol
        return self._pilot_level(v2, slack, levels, v_pilot, v_prev, smoothing)

    def _solve_levels(
        self,
        v: np.ndarray,
        slack: np.ndarray,
        levels: list[LevelInfo],
        v_pilot: np.ndarray,
        v_prev: np.ndarray,
        smoothing: float,
        tasks: Sequence[TaskRow],
    ) -> CascadeResult:
        """Task rows at several priority levels, equality and band rows (then the pilot).

        Level by level (ascending ``TaskRow.level``): bands are first tried as
        constraints ``lower ≤ J v ≤ upper`` with the equality rows of the level as the
        least-squares objective; if that QP fails (the band is out of reach), the band
        rows join the objective with their ``target``. Each level's result is frozen
        (equalities at their achieved value ± ``freeze_tol``, bands at
        ``[min(lower, Jv), max(upper, Jv)]``) before the next one; a level met by the
        answer above is frozen there without a QP (:meth:`_met`). A failed level keeps
        the previous answer and ends the cascade.
        """
        groups = _level_groups(tasks)
        met = [self._met(eq, band, v) for _, _, eq, band in groups]  # at level 1's answer
        if all(met):
            return CascadeResult(True, v, slack, tuple(levels))
        l, u, A = self.l, self.u, self.A  # noqa: E741
        self._lower_dirty = True
        l[self.r_slack : self.r_task] = slack - self.freeze_tol
        u[self.r_slack : self.r_task] = slack + self.freeze_tol
        P, q = self.P, self.q
        x_above = np.concatenate([v, slack])
        used = 0
        solved = False  # a level moved v away from level 1's answer
        for (lev, rows, eq, band), met_above in zip(groups, met, strict=True):
            k0 = self.r_task + used
            kb = k0 + len(eq)
            used += len(rows)
            if self._met(eq, band, v) if solved else met_above:
                self._freeze(eq, band, v, k0, kb)
                continue
            for i, t in enumerate(band):
                A[kb + i, 0:3] = t.J
                l[kb + i], u[kb + i] = t.lower, t.upper
            sol = None
            for obj_rows, keep_band in ((eq, True), (rows, False)) if band else ((eq, False),):
                if not keep_band:
                    l[kb : kb + len(band)] = -np.inf
                    u[kb : kb + len(band)] = np.inf
                # the regulariser _REG·‖x − x_above‖², plus the rows' least squares
                np.copyto(P, self._P_reg)
                np.multiply(x_above, -2.0 * _REG, out=q)
                if obj_rows:
                    J = np.array([t.J for t in obj_rows], dtype=float)
                    e = np.array([t.target for t in obj_rows], dtype=float)
                    P[0:3, 0:3] += 2.0 * (J.T @ J)
                    q[0:3] -= 2.0 * (J.T @ e)
                sol = self._task_qp(f"tasks:{lev}", P, q, x_above)
                if sol.ok:
                    break
            assert sol is not None
            if not sol.ok:
                levels.append(LevelInfo(f"tasks:{lev}", False, sol.status, sol.solve_us, math.nan))
                return CascadeResult(True, v, slack.copy(), tuple(levels))
            v = sol.x[0:3].copy()
            x_above[0:3] = v
            solved = True
            levels.append(
                LevelInfo(
                    f"tasks:{lev}", True, sol.status, sol.solve_us, _level_residual(eq, band, v)
                )
            )
            self._freeze(eq, band, v, k0, kb)
        return self._pilot_level(v, slack, levels, v_pilot, v_prev, smoothing)

    def _met(self, eq: Sequence[TaskRow], band: Sequence[TaskRow], v: np.ndarray) -> bool:
        """``v`` (3,) already meets a level: its equality rows within ``met_tol`` and its
        bands within ``freeze_tol``, so the level's QP would return it again (to within
        ``met_tol``)."""
        if eq and not max(_residuals(eq, v)) <= self.met_tol:
            return False
        tol = self.freeze_tol
        for t, jv in zip(band, _dots(band, v), strict=True):
            if not t.lower - tol <= jv <= t.upper + tol:
                return False
        return True

    def _freeze(
        self, eq: Sequence[TaskRow], band: Sequence[TaskRow], v: np.ndarray, k0: int, kb: int
    ) -> None:
        """Freeze a level's rows at ``v`` (3,): equalities at ``J v ± freeze_tol`` into the
        task rows from ``k0``, bands at ``[min(lower, J v), max(upper, J v)] ± freeze_tol``
        from ``kb``."""
        A, l, u, tol = self.A, self.l, self.u, self.freeze_tol  # noqa: E741
        for i, (t, jv) in enumerate(zip(eq, _dots(eq, v), strict=True)):
            A[k0 + i, 0:3] = t.J
            l[k0 + i], u[k0 + i] = jv - tol, jv + tol
        for i, (t, jv) in enumerate(zip(band, _dots(band, v), strict=True)):
            A[kb + i, 0:3] = t.J
            l[kb + i] = min(t.lower, jv) - tol
            u[kb + i] = max(t.upper, jv) + tol

    def _pilot_level(
        self,
        v_above: np.ndarray,
        slack: np.ndarray,
        levels: list[LevelInfo],
        v_pilot: np.ndarray,
        v_prev: np.ndarray,
        smoothing: float,
    ) -> CascadeResult:
        """Last level: the pilot objective under everything frozen above.

        ``v_above`` (3,) [m/s] is the answer of the level above, kept if this QP fails.
        """
        P3 = self._pilot_objective(v_pilot, v_prev, smoothing)
        sol3 = self._qp("pilot", P3, self.q)
        levels.append(LevelInfo("pilot", sol3.ok, sol3.status, sol3.solve_us, float("nan")))
        v = sol3.x[0:3].copy() if sol3.ok else v_above
        return CascadeResult(True, v, slack.copy(), tuple(levels))


def _level_groups(
    tasks: Sequence[TaskRow],
) -> list[tuple[int, list[TaskRow], list[TaskRow], list[TaskRow]]]:
    """``(level, rows, equality rows, band rows)`` per priority level, ascending; the rows
    of each in the order given."""
    by_level: dict[int, tuple[list[TaskRow], list[TaskRow], list[TaskRow]]] = {}
    for t in tasks:
        rows, eq, band = by_level.setdefault(t.level, ([], [], []))
        rows.append(t)
        (band if t.is_band else eq).append(t)
    return [(lev, *by_level[lev]) for lev in sorted(by_level)]


def _dots(tasks: Sequence[TaskRow], x: np.ndarray) -> list[float]:
    """``J·v`` of each row at ``v = x[:3]`` [m/s], summed left to right in Python floats
    (for a few rows cheaper than numpy, and equal to its 3-element dot)."""
    vx, vy, vz = x[:3].tolist()
    out = []
    for t in tasks:
        J = t.J if type(t.J) is np.ndarray else np.asarray(t.J, dtype=float)
        jx, jy, jz = J.tolist()
        out.append(jx * vx + jy * vy + jz * vz)
    return out


def _residuals(tasks: Sequence[TaskRow], x: np.ndarray) -> list[float]:
    """``|J·v − target|`` of each row at ``v = x[:3]`` [m/s]."""
    return [abs(jv - t.target) for t, jv in zip(tasks, _dots(tasks, x), strict=True)]


def _level_residual(eq: Sequence[TaskRow], band: Sequence[TaskRow], v: np.ndarray) -> float:
    """A level's residual at ``v`` (3,): the equality rows' errors and the bands'
    distances outside, in quadrature [m/s]."""
    outside = zip(band, _dots(band, v), strict=True)
    return math.sqrt(
        sum(r**2 for r in _residuals(eq, v))
        + sum(max(t.lower - jv, jv - t.upper, 0.0) ** 2 for t, jv in outside)
    )
