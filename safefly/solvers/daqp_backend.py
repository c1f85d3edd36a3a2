"""DAQP through its native ``daqp.Model`` API (dual active set, exact)."""

from __future__ import annotations

import math
import time

import numpy as np

from safefly.errors import SolverError
from safefly.jit import jit, kernel_array
from safefly.solvers.base import (
    QPBackend,
    QPData,
    QPSolution,
    failed_solution,
    timed_solution,
)

_DAQP_INF = 1e30
_EQUALITY = 5
#: Status text of DAQP's exit flags (others are formatted when they occur).
_STATUS = {flag: f"daqp exitflag {flag}" for flag in range(-6, 3)}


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
        self._warm = False

    def _setup(self, qp: QPData, P_pattern: np.ndarray, A_pattern: np.ndarray) -> None:
        """Allocate the workspace (the patterns are not needed: DAQP is dense)."""
        m = qp.m
        self._model = self._daqp.Model()
        self._bl = np.empty(m)
        self._bu = np.empty(m)
        self._eq = np.zeros(m, dtype=np.bool_)
        self._sense = np.zeros(m, dtype=np.int32)
        l, u = kernel_array(qp.l), kernel_array(qp.u)  # noqa: E741
        feasible = _clip_bounds(l, u, self._bl, self._bu, self._eq, self._sense, False) >= 0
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
        self._warm = feasible

    def _solve(
        self, P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QPSolution:
        """Update the data and solve, warm-started from the previous working set.

        ``H`` is sent only when it changed; the constraint senses only when the set of
        equality rows changed (sending them resets DAQP's working set), or after a failed
        solve (whose working set may be meaningless).
        """
        t0 = time.perf_counter()
        lo, hi, H = kernel_array(lo), kernel_array(hi), kernel_array(P)
        m = self._m
        if lo.shape != (m,) or hi.shape != (m,) or H.shape != self._H.shape:
            raise SolverError(
                f"QP shapes changed since setup: P {H.shape}, l {lo.shape}, u {hi.shape}"
            )
        eq = _clip_bounds(lo, hi, self._bl, self._bu, self._eq, self._sense, self._warm)
        if eq < 0:
            # DAQP's update path does not detect a row with l > u (it answers "solved").
            return failed_solution(t0, self._n, "daqp: l > u (infeasible)")
        new_H = _differs(H, self._H)
        if new_H:
            self._H = np.array(H)
        self._model.update(
            H=self._H if new_H else None,
            f=_dense(q),
            A=_dense(A),
            bupper=self._bu,
            blower=self._bl,
            sense=self._sense if eq else None,
        )
        x, _fval, exitflag, info = self._model.solve()
        if type(x) is not np.ndarray or x.dtype != np.float64:
            x = np.array(x, dtype=float)  # (a fresh float64 array from every solve)
        ok = exitflag >= 1 and math.isfinite(sum(x.tolist()))
        self._warm = ok
        iters = int(info.get("iterations", -1)) if isinstance(info, dict) else -1
        status = _STATUS.get(exitflag) or f"daqp exitflag {exitflag}"
        return timed_solution(t0, x, ok, status, iters)


@jit
def _clip_bounds(
    lo: np.ndarray,
    hi: np.ndarray,
    bl: np.ndarray,
    bu: np.ndarray,
    eq: np.ndarray,
    sense: np.ndarray,
    warm: bool,
) -> int:
    """Bounds ``lo``, ``hi`` (m,) clipped at ``±DAQP_INF`` into ``bl``, ``bu``, and the
    equality rows.

    Returns -1 (``bl``, ``bu`` written, nothing else) if some row has ``lo > hi`` or a
    NaN bound; else 1 if the senses must be sent (the equality rows ``eq`` (m,) changed,
    or not ``warm``), with ``eq`` and ``sense`` (m,) (``5`` on an equality row, else 0)
    updated in place; 0 if they stand.
    """
    m = len(lo)
    feasible = True
    for i in range(m):
        a, b = lo[i], hi[i]
        if a < -_DAQP_INF:
            a = -_DAQP_INF
        if b > _DAQP_INF:
            b = _DAQP_INF
        bl[i], bu[i] = a, b
        if not b - a >= 0.0:
            feasible = False
    if not feasible:
        return -1
    changed = not warm
    for i in range(m):
        e = bl[i] == bu[i]
        if e != eq[i]:
            eq[i] = e
            changed = True
    if changed:
        for i in range(m):
            sense[i] = _EQUALITY if eq[i] else 0
    return 1 if changed else 0


@jit
def _differs(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the matrices ``a`` and ``b`` (same shape) differ anywhere (NaN differs)."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if a[i, j] != b[i, j]:
                return True
    return False


def _dense(a: np.ndarray) -> np.ndarray:
    """``a`` itself if already C-contiguous float64, else a converted copy."""
    if a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=float)
