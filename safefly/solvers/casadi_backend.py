"""casadi's ``conic`` QP interface with one plugin (for comparison; casadi loads on use)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from safefly.errors import SolverError
from safefly.solvers.base import QPBackend, QPData, QPSolution, quiet, timed_solution
from safefly.solvers.qpsolvers_backend import HIGHS_TIME_LIMIT

#: casadi conic plugins the solver comparison tries.
CASADI_PLUGINS = ("qpoases", "osqp", "daqp", "highs")


def casadi_options(plugin: str) -> dict[str, Any]:
    """Quiet options of a casadi conic plugin (OSQP at the filter's eps 1e-5, no polish)."""
    if plugin == "qpoases":
        return {"printLevel": "none"}
    if plugin == "osqp":
        return {"osqp": {"verbose": False, "eps_abs": 1e-5, "eps_rel": 1e-5, "polish": False}}
    if plugin == "highs":
        return {"highs": {"output_flag": False, "time_limit": HIGHS_TIME_LIMIT}}
    return {}


class CasadiConic(QPBackend):
    """casadi's ``conic`` QP interface with one plugin, built once per structure.

    Parameters
    ----------
    plugin : str
        casadi conic plugin, e.g. ``"qpoases"``, ``"osqp"``, ``"daqp"``, ``"highs"``.

    Raises
    ------
    SolverError
        The plugin is not in this casadi build.
    """

    def __init__(self, plugin: str) -> None:
        import casadi as ca

        if not ca.has_conic(plugin):
            raise SolverError(f"casadi conic plugin {plugin!r} is not available")
        self._ca = ca
        self.plugin = plugin
        self.name = f"casadi:{plugin}"
        self._fn: Any = None

    def _setup(self, qp: QPData, P_pattern: np.ndarray, A_pattern: np.ndarray) -> None:
        """Build the casadi Function for the pattern (and solve once, quietly)."""
        ca = self._ca
        self._Pi = np.nonzero(P_pattern.T)
        self._Ai = np.nonzero(A_pattern.T)
        self._Psp = ca.Sparsity.triplet(qp.n, qp.n, self._Pi[1], self._Pi[0])
        self._Asp = ca.Sparsity.triplet(qp.m, qp.n, self._Ai[1], self._Ai[0])
        opts = {"error_on_fail": False, **casadi_options(self.plugin)}
        with quiet():
            self._fn = ca.conic("qp", self.plugin, {"h": self._Psp, "a": self._Asp}, opts)
            self._solve(qp.P, qp.q, qp.A, qp.l, qp.u)

    def _solve(
        self, P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QPSolution:
        """One call of the casadi Function (values only)."""
        ca = self._ca
        t0 = time.perf_counter()
        h = ca.DM(self._Psp, P[self._Pi[1], self._Pi[0]])
        a = ca.DM(self._Asp, A[self._Ai[1], self._Ai[0]])
        r = self._fn(h=h, g=q, a=a, lba=lo, uba=hi)
        x = np.asarray(r["x"], dtype=float).ravel()
        stats = self._fn.stats()
        ok = bool(stats.get("success", False)) and bool(np.isfinite(x).all())
        return timed_solution(t0, x, ok, str(stats.get("return_status", "")))
