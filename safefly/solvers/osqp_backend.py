"""OSQP through its native API: set up once, then ``update`` + warm start every tick."""

from __future__ import annotations

import contextlib
import io
import time

import numpy as np
import scipy.sparse as sp

from safefly.errors import SolverError
from safefly.solvers.base import QPBackend, QPData, QPSolution, timed_solution
from safefly.solvers.polish import polish

#: OSQP's own infinity (``OSQP_INFTY``); bounds beyond it are clipped to it.
_OSQP_INF = 1e30


class OsqpSolver(QPBackend):
    """Native OSQP backend with a fixed sparsity pattern.

    Parameters
    ----------
    eps : float
        Absolute and relative tolerance (default 1e-5).
    max_iter : int
        Iteration limit.
    check_termination : int
        Check the stopping criteria every this many iterations (OSQP default 25; warm
        started, the filter's QPs converge in 10–25, so 5 saves up to 20 iterations).
    adaptive_rho_interval : int
        Iterations between step-size (ρ) adaptations; a fixed interval keeps runs
        reproducible (OSQP's default 0 adapts by measured set-up time).
    scaling : int
        Ruiz equilibration iterations. Default 0: the filter's rows are unit vectors and
        the box identity rows, and the scaling would be computed once, at set-up, from
        placeholder data anyway; without it the warm-started solves take fewer
        iterations at the same accuracy (measured by ``benchmarks/filter_latency.py``).
    eps_prim_inf : float
        Primal infeasibility tolerance (OSQP's default 1e-4 is the width of the
        cascade's frozen bands: it certified feasible levels infeasible).
    certify : bool
        Polish every answer with :func:`safefly.solvers.polish.polish` (default True):
        the rows OSQP finds active are solved as equalities exactly and the result is
        kept if the KKT conditions certify it; where they do not, a dual active-set
        method solves the QP exactly from those rows. A certified answer is exact even
        where ADMM stopped at ``max_iter`` (degenerate vertices stall its dual), and
        then counts as solved; without one (infeasible rows) OSQP's own answer and
        status stay.
    **settings
        Any further OSQP setting, passed to ``setup`` as is (OSQP's own polishing is
        off unless ``polishing=True`` is given here).

    Notes
    -----
    Output is silenced. OSQP returns ``x ≈ 1e9`` on an infeasible problem, so
    :meth:`solve` reports ``ok`` only for a solved (or certified) status *and* a finite x.
    """

    name = "osqp"

    def __init__(
        self,
        eps: float = 1e-5,
        max_iter: int = 1000,
        check_termination: int = 5,
        adaptive_rho_interval: int = 10,
        scaling: int = 0,
        eps_prim_inf: float = 1e-7,
        certify: bool = True,
        **settings: object,
    ) -> None:
        try:
            import osqp
        except ImportError as exc:  # pragma: no cover - osqp is a hard dependency
            raise SolverError("backend 'osqp' is not installed") from exc
        self._osqp = osqp
        self._eps = float(eps)
        #: OSQP stops at absolute and relative residuals ``eps`` (see :class:`QPSolver`).
        self.tolerance = self._eps
        self._max_iter = int(max_iter)
        self._certify = bool(certify)
        self._settings: dict[str, object] = {
            "check_termination": int(check_termination),
            "adaptive_rho_interval": int(adaptive_rho_interval),
            "scaling": int(scaling),
            "eps_prim_inf": float(eps_prim_inf),
            **settings,
        }
        self._prob: object | None = None
        self._solved = {
            int(osqp.SolverStatus.OSQP_SOLVED),
            int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE),
        }
        # statuses whose iterate may be polished (not the infeasibility certificates)
        self._polishable = self._solved | {int(osqp.SolverStatus.OSQP_MAX_ITER_REACHED)}

    def _setup(self, qp: QPData, P_pattern: np.ndarray, A_pattern: np.ndarray) -> None:
        """Fix the pattern (see :class:`safefly.solvers.base.QPSolver`)."""
        P, A, n, m = qp.P, qp.A, qp.n, qp.m
        pu = np.triu(P_pattern)
        # CSC order: column-major traversal of the pattern.
        pr, pc = np.nonzero(pu.T)
        self._p_rows, self._p_cols = pc, pr
        ar, ac = np.nonzero(A_pattern.T)
        self._a_rows, self._a_cols = ac, ar
        P_csc = sp.csc_matrix((P[self._p_rows, self._p_cols], (self._p_rows, self._p_cols)), (n, n))
        A_csc = sp.csc_matrix((A[self._a_rows, self._a_cols], (self._a_rows, self._a_cols)), (m, n))
        # Make sure the explicit zeros stay in the pattern.
        P_csc = _with_pattern(P_csc, self._p_rows, self._p_cols, (n, n))
        A_csc = _with_pattern(A_csc, self._a_rows, self._a_cols, (m, n))
        prob = self._osqp.OSQP()
        with contextlib.redirect_stdout(io.StringIO()):
            prob.setup(
                P_csc,
                qp.q,
                A_csc,
                np.clip(qp.l, -_OSQP_INF, _OSQP_INF),
                np.clip(qp.u, -_OSQP_INF, _OSQP_INF),
                **{
                    "eps_abs": self._eps,
                    "eps_rel": self._eps,
                    "polishing": False,
                    "verbose": False,
                    "warm_starting": True,
                    "max_iter": self._max_iter,
                    **self._settings,
                },
            )
        self._prob = prob
        self._core = getattr(prob, "_solver", None)
        self._l = np.empty(m)
        self._u = np.empty(m)
        self._Px = P_csc.data.copy()
        self._Ax = A_csc.data.copy()

    def _solve(
        self, P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QPSolution:
        """Update the data in place (values only) and solve, warm-started.

        The matrices are sent (and OSQP refactorises) only when their values changed.
        """
        t0 = time.perf_counter()
        # (np.clip's Python wrapper costs ~4 µs; two ufuncs each ~0.5 µs)
        np.minimum(np.maximum(lo, -_OSQP_INF, out=self._l), _OSQP_INF, out=self._l)
        np.minimum(np.maximum(hi, -_OSQP_INF, out=self._u), _OSQP_INF, out=self._u)
        Px = P[self._p_rows, self._p_cols]
        Ax = A[self._a_rows, self._a_cols]
        new_P = bool((Px != self._Px).any())
        new_A = bool((Ax != self._Ax).any())
        core = self._core
        if core is not None:
            core.update_data_vec(q=q, l=self._l, u=self._u)
            if new_P or new_A:
                core.update_data_mat(
                    P_x=Px if new_P else None, P_i=None, A_x=Ax if new_A else None, A_i=None
                )
            core.solve()
            info = core.info
            x, y = core.solution.x, core.solution.y
            status_val, status, iters = info.status_val, info.status, info.iter
        else:  # pragma: no cover - other OSQP wrappers without the ``_solver`` core
            kw = {"q": q, "l": self._l, "u": self._u}
            if new_P:
                kw["Px"] = Px
            if new_A:
                kw["Ax"] = Ax
            self._prob.update(**kw)
            res = self._prob.solve(raise_error=False)
            x, y = np.array(res.x, dtype=float), np.array(res.y, dtype=float)
            status_val, status, iters = res.info.status_val, res.info.status, res.info.iter
        if new_P:
            self._Px = Px
        if new_A:
            self._Ax = Ax
        # OSQP answers x ~ 1e9 when infeasible; NaN fails the comparison too.
        finite = float(np.abs(x).max()) < 1e8
        ok = status_val in self._solved and finite
        status = str(status)
        if self._certify and finite and status_val in self._polishable:
            exact = polish(P, q, A, lo, hi, x, y)
            if exact is not None:
                x, status = exact, status if ok else f"{status}, certified by polish"
                ok = True
        return timed_solution(t0, x, ok, status, int(iters))


def _with_pattern(
    M: sp.csc_matrix, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]
) -> sp.csc_matrix:
    """Rebuild ``M`` so every (row, col) of the pattern is stored, even if zero."""
    vals = np.asarray(M[rows, cols]).ravel()
    out = sp.csc_matrix((np.ones(len(rows)), (rows, cols)), shape)
    out.sort_indices()
    # ``out`` stores entries in CSC order equal to the (rows, cols) order by construction.
    out.data = vals.astype(float)
    return out


class OsqpColdSolver(QPBackend):
    """OSQP native, set up from scratch on every call (no reuse, no warm start).

    For comparison with :class:`OsqpSolver`; same settings, ``tolerance`` = ``eps``.
    """

    name = "osqp-cold"

    def __init__(self, eps: float = 1e-5) -> None:
        self.eps = float(eps)
        self.tolerance = self.eps

    def _setup(self, qp: QPData, P_pattern: np.ndarray, A_pattern: np.ndarray) -> None:
        """Remember the patterns only."""
        self._pat = (P_pattern, A_pattern)

    def _solve(
        self, P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QPSolution:
        """Set up a fresh :class:`OsqpSolver` and solve once."""
        t0 = time.perf_counter()
        s = OsqpSolver(eps=self.eps)
        s.setup(P, q, A, lo, hi, *self._pat)
        sol = s.solve(P, q, A, lo, hi)
        return timed_solution(t0, sol.x, sol.ok, sol.status, sol.iterations)
