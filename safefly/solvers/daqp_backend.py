"""DAQP through its native ``daqp.Model`` API (dual active set, exact)."""

from __future__ import annotations

import time

import numpy as np

from safefly.errors import SolverError
from safefly.solvers.base import QPSolution, check_problem

_DAQP_INF = 1e30
_EQUALITY = 5


class DaqpSolver:
    """Native DAQP backend: one workspace set up once, data updated each tick.

    Parameters
    ----------
    primal_tol : float
        Primal feasibility tolerance (default 1e-8).
    """

    name = "daqp"

    def __init__(self, primal_tol: float = 1e-8) -> None:
        try:
            import daqp
        except ImportError as exc:
            raise SolverError("backend 'daqp' is not installed (pip install daqp)") from exc
        self._daqp = daqp
        self._primal_tol = float(primal_tol)
        self._model: object | None = None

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
        """Allocate the workspace (the patterns are not needed: DAQP is dense)."""
        n, m = check_problem(P, q, A, l, u)
        self._n, self._m = n, m
        self._model = self._daqp.Model()
        self._sense = np.zeros(m, dtype=np.int32)
        self._bl = np.empty(m)
        self._bu = np.empty(m)
        self._fill(l, u)
        flag = self._model.setup(
            np.ascontiguousarray(P, dtype=float),
            np.ascontiguousarray(q, dtype=float),
            np.ascontiguousarray(A, dtype=float),
            self._bu,
            self._bl,
            self._sense,
        )
        exitflag = flag[0] if isinstance(flag, tuple) else flag
        if exitflag is not None and exitflag < 0:
            raise SolverError(f"daqp setup failed with exit flag {exitflag}")
        settings = self._model.settings
        settings["primal_tol"] = self._primal_tol
        self._model.settings = settings

    def _fill(self, l: np.ndarray, u: np.ndarray) -> None:  # noqa: E741
        np.maximum(l, -_DAQP_INF, out=self._bl)
        np.minimum(u, _DAQP_INF, out=self._bu)
        np.minimum(self._bl, _DAQP_INF, out=self._bl)
        np.maximum(self._bu, -_DAQP_INF, out=self._bu)
        np.multiply(self._bl == self._bu, _EQUALITY, out=self._sense, casting="unsafe")

    def solve(
        self,
        P: np.ndarray,
        q: np.ndarray,
        A: np.ndarray,
        l: np.ndarray,  # noqa: E741
        u: np.ndarray,
    ) -> QPSolution:
        """Update all data and solve."""
        if self._model is None:
            raise SolverError("DaqpSolver.solve called before setup")
        t0 = time.perf_counter()
        self._fill(l, u)
        self._model.update(
            H=np.ascontiguousarray(P, dtype=float),
            f=np.ascontiguousarray(q, dtype=float),
            A=np.ascontiguousarray(A, dtype=float),
            bupper=self._bu,
            blower=self._bl,
            sense=self._sense,
        )
        x, _fval, exitflag, info = self._model.solve()
        dt = (time.perf_counter() - t0) * 1e6
        x = np.array(x, dtype=float)
        ok = exitflag >= 1 and bool(np.all(np.isfinite(x)))
        iters = int(info.get("iterations", -1)) if isinstance(info, dict) else -1
        return QPSolution(x, ok, f"daqp exitflag {exitflag}", dt, iters)
