"""DAQP through its native ``daqp.Model`` API (dual active set, exact)."""

from __future__ import annotations

import math
import time

import numpy as np

from safefly.errors import SolverError
from safefly.solvers.base import (
    QPBackend,
    QPData,
    QPSolution,
    failed_solution,
    timed_solution,
)

_DAQP_INF = 1e30
_EQUALITY = 5


class DaqpSolver(QPBackend):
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

    def _setup(self, qp: QPData, P_pattern: np.ndarray, A_pattern: np.ndarray) -> None:
        """Allocate the workspace (the patterns are not needed: DAQP is dense)."""
        m = qp.m
        self._model = self._daqp.Model()
        self._sense = np.zeros(m, dtype=np.int32)
        self._bl = np.empty(m)
        self._bu = np.empty(m)
        self._eq: np.ndarray | None = None
        self._any_eq = False
        np.maximum(qp.l, -_DAQP_INF, out=self._bl)
        np.minimum(qp.u, _DAQP_INF, out=self._bu)
        self._eq = self._bl == self._bu
        self._any_eq = bool(self._eq.any())
        np.multiply(self._eq, _EQUALITY, out=self._sense, casting="unsafe")
        self._H = np.array(qp.P, dtype=float)
        flag = self._model.setup(
            self._H.copy(),
            np.ascontiguousarray(qp.q, dtype=float),
            np.ascontiguousarray(qp.A, dtype=float),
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

    def _fill(self, l: np.ndarray, u: np.ndarray) -> bool | None:  # noqa: E741
        """Clip the bounds into the buffers.

        Returns None if some row has ``l > u`` (infeasible), else whether the set of
        equality rows changed (then the senses must be sent, resetting the working set).
        """
        # One-sided clips suffice: a lower bound of +inf (or upper of -inf) leaves l > u.
        np.maximum(l, -_DAQP_INF, out=self._bl)
        np.minimum(u, _DAQP_INF, out=self._bu)
        gap = float((self._bu - self._bl).min())
        if not gap >= 0.0:
            return None
        has_eq = gap == 0.0
        if not has_eq and self._eq is not None and not self._any_eq:
            return False
        eq = self._bl == self._bu
        if self._eq is not None and not (eq != self._eq).any():
            return False
        self._eq = eq
        self._any_eq = has_eq
        np.multiply(eq, _EQUALITY, out=self._sense, casting="unsafe")
        return True

    def _solve(
        self, P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QPSolution:
        """Update the data and solve, warm-started from the previous working set.

        ``H`` is sent only when it changed; the constraint senses only when the set of
        equality rows changed (sending them resets DAQP's working set).
        """
        t0 = time.perf_counter()
        new_sense = self._fill(lo, hi)
        if new_sense is None:
            # DAQP's update path does not detect a row with l > u (it answers "solved").
            return failed_solution(t0, self._n, "daqp: l > u (infeasible)")
        new_H = bool((P != self._H).any())
        if new_H:
            self._H = np.array(P, dtype=float)
        self._model.update(
            H=self._H if new_H else None,
            f=_dense(q),
            A=_dense(A),
            bupper=self._bu,
            blower=self._bl,
            sense=self._sense if new_sense else None,
        )
        x, _fval, exitflag, info = self._model.solve()
        x = np.array(x, dtype=float)
        ok = exitflag >= 1 and math.isfinite(float(x.sum()))
        if not ok:
            self._eq = None  # cold start next time: the working set may be meaningless
        iters = int(info.get("iterations", -1)) if isinstance(info, dict) else -1
        return timed_solution(t0, x, ok, f"daqp exitflag {exitflag}", iters)


def _dense(a: np.ndarray) -> np.ndarray:
    """``a`` itself if already C-contiguous float64, else a converted copy."""
    if a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=float)
