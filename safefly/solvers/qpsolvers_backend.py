"""Any backend of the ``qpsolvers`` package (for comparison; set-up is redone per call)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from safefly.errors import SolverError
from safefly.solvers.base import INF_BOUND, QPSolution, check_problem


class QpsolversSolver:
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
    feasible but suboptimal answers.
    """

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

    def setup(
        self,
        P: np.ndarray,
        q: np.ndarray,
        A: np.ndarray,
        l: np.ndarray,  # noqa: E741
        u: np.ndarray,
        P_pattern: np.ndarray,
        A_pattern: np.ndarray,
    ) -> None:
        """Only checks shapes: qpsolvers builds its problem on every call."""
        self._n, self._m = check_problem(P, q, A, l, u)

    def solve(
        self,
        P: np.ndarray,
        q: np.ndarray,
        A: np.ndarray,
        l: np.ndarray,  # noqa: E741
        u: np.ndarray,
    ) -> QPSolution:
        """Convert ``l <= A x <= u`` to ``G x <= h`` / ``A_eq x = b`` and solve."""
        t0 = time.perf_counter()
        eq = np.isfinite(l) & np.isfinite(u) & (np.abs(u - l) < 1e-12)
        hi = (u < INF_BOUND) & ~eq
        lo = (l > -INF_BOUND) & ~eq
        G = np.vstack([A[hi], -A[lo]])
        h = np.concatenate([u[hi], -l[lo]])
        kwargs: dict[str, Any] = dict(self._kwargs)
        if np.any(eq):
            kwargs["A"] = A[eq]
            kwargs["b"] = u[eq]
        try:
            x = self._qps.solve_qp(
                P, q, G if len(h) else None, h if len(h) else None, solver=self._solver, **kwargs
            )
        except Exception as exc:  # backends raise their own error types
            dt = (time.perf_counter() - t0) * 1e6
            return QPSolution(np.full(len(q), np.nan), False, f"error: {exc}", dt)
        dt = (time.perf_counter() - t0) * 1e6
        if x is None:
            return QPSolution(np.full(len(q), np.nan), False, "no solution", dt)
        x = np.asarray(x, dtype=float)
        return QPSolution(x, bool(np.all(np.isfinite(x))), "solved", dt)
