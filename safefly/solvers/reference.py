"""Exact reference answers of recorded QPs and the measures a backend is judged by."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from safefly.solvers.base import INF_BOUND, quiet
from safefly.solvers.recording import QPProblem

#: A reference answer must meet every row to within this [m/s] (quadprog) ...
EXACT_TOL = 1e-8
#: ... or this when it comes from tight OSQP [m/s].
TIGHT_TOL = 1e-6


def violation(p: QPProblem, x: np.ndarray) -> float:
    """Largest row violation of ``x`` (n,) in ``p`` [row units]; inf when not finite."""
    if x.shape != p.q.shape or not np.isfinite(x).all():
        return math.inf
    Ax = p.A @ x
    lo = np.where(p.l > -INF_BOUND, p.l - Ax, -np.inf)
    hi = np.where(p.u < INF_BOUND, Ax - p.u, -np.inf)
    return max(float(lo.max(initial=0.0)), float(hi.max(initial=0.0)), 0.0)


def velocity_error(p: QPProblem, x: np.ndarray, ref: np.ndarray) -> float:
    """Disagreement of ``x`` with the reference ``ref`` in the velocity part [m/s].

    ``‖v − v_ref‖`` for every level except the task levels (``"tasks…"``): there only
    the task values ``J v`` matter to the levels below (the other directions carry a
    small regulariser or proximal term and are re-solved by the pilot level), so the
    error is ``√(Δv' (P_vv / 2) Δv)``, which is ``≈ ‖J Δv‖``.
    """
    dv = x[:3] - ref[:3]
    if p.level.startswith("tasks"):
        return float(math.sqrt(max(float(dv @ (0.5 * p.P[:3, :3]) @ dv), 0.0)))
    return float(np.linalg.norm(dv))


def tight_osqp(p: QPProblem) -> np.ndarray | None:
    """``p`` solved by OSQP at eps 1e-10 with polishing; None unless solved and finite."""
    import osqp
    import scipy.sparse as sp

    prob = osqp.OSQP()
    with quiet():
        prob.setup(
            sp.csc_matrix(np.triu(p.P)),
            p.q,
            sp.csc_matrix(p.A),
            np.maximum(p.l, -1e30),
            np.minimum(p.u, 1e30),
            eps_abs=1e-10,
            eps_rel=1e-10,
            polishing=True,
            verbose=False,
            max_iter=200000,
        )
        res = prob.solve(raise_error=False)
    ok = res.info.status_val == int(osqp.SolverStatus.OSQP_SOLVED)
    x = np.asarray(res.x, dtype=float)
    return x.copy() if ok and np.isfinite(x).all() and np.abs(x).max() < 1e8 else None


def reference_solutions(problems: Sequence[QPProblem]) -> tuple[list[np.ndarray | None], str]:
    """Tight answer of each problem (None = infeasible / unsolvable) and the method used.

    quadprog (exact dual active set) when installed, each answer checked feasible to
    :data:`EXACT_TOL`; tight OSQP (:func:`tight_osqp`, checked to :data:`TIGHT_TOL`)
    where quadprog fails or is missing.
    """
    import qpsolvers

    from safefly.solvers.qpsolvers_backend import QpsolversSolver

    use_qp = "quadprog" in qpsolvers.available_solvers
    method = "quadprog (exact), tight OSQP where it fails" if use_qp else "OSQP eps 1e-10 + polish"
    qp = QpsolversSolver("quadprog") if use_qp else None
    out: list[np.ndarray | None] = []
    for p in problems:
        x: np.ndarray | None = None
        if qp is not None:
            sol = qp.solve(p.P, p.q, p.A, p.l, p.u)
            if sol.ok and violation(p, sol.x) <= EXACT_TOL:
                x = sol.x
        if x is None:
            x = tight_osqp(p)
            if x is not None and violation(p, x) > TIGHT_TOL:
                x = None
        out.append(x)
    return out, method
