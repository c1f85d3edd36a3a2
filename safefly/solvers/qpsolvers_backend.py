"""Any backend of the ``qpsolvers`` package (for comparison; set-up is redone per call)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from safefly.errors import SolverError
from safefly.solvers.base import (
    INF_BOUND,
    QPBackend,
    QPData,
    QPSolution,
    failed_solution,
    timed_solution,
)

#: Time limit per HiGHS call [s] (a real-time filter cannot wait longer anyway).
HIGHS_TIME_LIMIT = 0.05


class QpsolversSolver(QPBackend):
    """A ``qpsolvers`` backend behind the :class:`~safefly.solvers.base.QPSolver` protocol.

    Parameters
    ----------
    solver : str
        qpsolvers backend name, e.g. ``"daqp"``, ``"quadprog"``, ``"clarabel"``, ``"proxqp"``.

    Raises
    ------
    SolverError
        If the backend is not available in this environment.

    Notes
    -----
    ``proxqp`` is called with ``check_duality_gap=True``: at its defaults it returns
    feasible but suboptimal answers. Set-up is optional: :meth:`solve` works without it.
    """

    needs_setup = False

    def __init__(self, solver: str) -> None:
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise SolverError(
                f"qpsolvers backend {solver!r} is not available; installed: "
                f"{sorted(qpsolvers.available_solvers)}"
            )
        self._qps = qpsolvers
        self._solver = solver
        self.name = f"qpsolvers:{solver}"
        self._kwargs: dict[str, Any] = {}
        if solver == "proxqp":
            self._kwargs = {"check_duality_gap": True, "eps_abs": 1e-8, "eps_rel": 0.0}
        elif solver == "highs":  # HiGHS can cycle on degenerate infeasible QPs: bound its time
            self._kwargs = {"time_limit": HIGHS_TIME_LIMIT}

    def _setup(self, qp: QPData, P_pattern: np.ndarray, A_pattern: np.ndarray) -> None:
        """Nothing to do beyond the shape check: qpsolvers builds its problem every call."""

    def _solve(
        self, P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QPSolution:
        """Convert ``lo <= A x <= hi`` to ``G x <= h`` / ``A_eq x = b`` and solve."""
        t0 = time.perf_counter()
        eq = np.isfinite(lo) & np.isfinite(hi) & (np.abs(hi - lo) < 1e-12)
        upper = (hi < INF_BOUND) & ~eq
        lower = (lo > -INF_BOUND) & ~eq
        G = np.vstack([A[upper], -A[lower]])
        h = np.concatenate([hi[upper], -lo[lower]])
        kwargs: dict[str, Any] = dict(self._kwargs)
        if np.any(eq):
            kwargs["A"] = A[eq]
            kwargs["b"] = hi[eq]
        try:
            x = self._qps.solve_qp(
                P, q, G if len(h) else None, h if len(h) else None, solver=self._solver, **kwargs
            )
        except Exception as exc:  # backends raise their own error types
            return failed_solution(t0, len(q), f"error: {exc}")
        if x is None:
            return failed_solution(t0, len(q), "no solution")
        x = np.asarray(x, dtype=float)
        return timed_solution(t0, x, bool(np.all(np.isfinite(x))), "solved")
