"""Certified polishing of an approximate QP answer (for the iterative OSQP backend).

For ``min ½x'Px + q'x  s.t.  l ≤ Ax ≤ u`` with ``P`` positive definite, an approximate
answer ``x̃`` (OSQP's iterate) suggests the active rows. :func:`polish`
solves the QP with those rows as equalities exactly (null-space method) and accepts the
result only if it *certifies* itself: it meets every row, and multipliers of the right
signs (upper-bound rows ``y ≥ 0``, lower-bound rows ``y ≤ 0``, equality rows free)
solve the stationarity condition ``Px + q + A_S'y = 0`` (non-negative least squares).
Those are the KKT conditions, sufficient for a convex QP, so a certified answer is
*the* optimum to rounding, whatever ADMM's convergence was. Degenerate vertices (more
active rows than variables, e.g. a braking facet pair ``(a, b, ±c)`` meeting at
``v_z = 0``), where ADMM's dual stalls, are handled: the equality system is solved in
NNLS picks an independent subset of the active rows and a multiplier among the
non-unique ones.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from safefly.solvers.base import INF_BOUND

#: Bounds within this of the approximate answer are candidates for the active set
#: [row units] ...
ACTIVE_TOL = 1e-4
#: ... if their multiplier exceeds this in magnitude.
DUAL_TOL = 1e-7
#: A certified answer meets every row to within this [row units] ...
PRIMAL_TOL = 1e-8
#: ... and the stationarity residual is at most this × max(1, ‖Px + q‖∞).
DUAL_RES_TOL = 1e-8
#: Active-set refinements of the first guess at most.
STEPS = 12


def polish(
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    l: np.ndarray,  # noqa: E741
    u: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
) -> np.ndarray | None:
    """The certified optimum near ``x`` (n,), or None if none is found.

    Parameters
    ----------
    P : ndarray, shape (n, n)
        Positive definite cost matrix.
    q : ndarray, shape (n,)
        Linear cost.
    A : ndarray, shape (m, n)
        Constraint matrix.
    l, u : ndarray, shape (m,)
        Row bounds (``±inf`` or beyond :data:`~safefly.solvers.base.INF_BOUND` = none).
    x, y : ndarray, shapes (n,), (m,)
        Approximate primal and dual (OSQP sign convention: ``y > 0`` at an upper bound).

    Notes
    -----
    The first guess is the bounds within :data:`ACTIVE_TOL` of ``x`` whose multiplier in
    ``y`` exceeds :data:`DUAL_TOL` (a thin band: the bound its sign says), largest first,
    each kept only if the guessed rows can all hold at once. Each of at most
    :data:`STEPS` rounds solves the equality QP on the guess; a point that violates a
    row adds the most violated one (first in the consistency pass, the others in row
    order, or in a second attempt by ``|y|``); a point that meets every row but fails the
    multiplier test keeps only the rows non-negative least squares gives a multiplier
    (a primal-dual active-set step). The first point that certifies is returned.
    """
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        return None
    for by_dual in (False, True):
        try:
            sol = _refine((P, q, A, l, u), x, y, by_dual)
        except np.linalg.LinAlgError:  # P not positive definite on the guessed face
            return None
        if sol is not None:
            return sol
    return None


def _refine(
    qp: tuple[np.ndarray, ...], x: np.ndarray, y: np.ndarray, by_dual: bool
) -> np.ndarray | None:
    """The active-set rounds of :func:`polish` on ``qp = (P, q, A, l, u)``; after adding
    a violated row, the others are re-admitted by ``|y|`` (``by_dual``) or in row order."""
    P, q, A, l, u = qp  # noqa: E741
    Ax = A @ x
    has_u, has_l = u < INF_BOUND, l > -INF_BOUND
    eq = has_u & has_l & (u == l)
    carried = np.abs(y) > DUAL_TOL
    up = has_u & ~eq & (Ax >= u - ACTIVE_TOL) & carried & (y > 0)
    lo = has_l & ~eq & (Ax <= l + ACTIVE_TOL) & carried & (y < 0)
    weight = np.abs(y)
    up, lo = _consistent(A, np.where(lo, l, u), eq, up, lo, weight)
    for _ in range(STEPS):
        S = eq | up | lo
        sol = _equality_qp(P, q, A[S], np.where(lo, l, u)[S])
        if sol is None:
            return None
        Ax = A @ sol
        over = np.where(has_u & ~eq, Ax - u, 0.0)
        under = np.where(has_l & ~eq, l - Ax, 0.0)
        k = int(np.argmax(np.maximum(over, under)))
        if max(over[k], under[k]) > PRIMAL_TOL:  # hold the most violated row at its bound
            up[k], lo[k] = bool(over[k] > under[k]), bool(under[k] >= over[k])
            first = weight.copy() if by_dual else np.where(up | lo, 1.0, 0.0)
            first[k] = np.inf
            up, lo = _consistent(A, np.where(lo, l, u), eq, up, lo, first)
            continue
        g = P @ sol + q
        iu, il = np.flatnonzero(up), np.flatnonzero(lo)
        M = np.hstack([A[iu].T, -A[il].T, A[eq].T, -A[eq].T])
        if not M.shape[1]:
            return sol if float(np.abs(g).max()) <= DUAL_RES_TOL else None
        w, rnorm = nnls(M, -g)
        if rnorm <= DUAL_RES_TOL * max(1.0, float(np.abs(g).max())):
            return sol
        keep_u, keep_l = w[: len(iu)] > 0, w[len(iu) : len(iu) + len(il)] > 0
        if keep_u.all() and keep_l.all():
            return None  # no row to drop: this guess cannot be certified
        up[iu[~keep_u]] = False
        lo[il[~keep_l]] = False
    return None


def _consistent(
    A: np.ndarray,
    b: np.ndarray,
    eq: np.ndarray,
    up: np.ndarray,
    lo: np.ndarray,
    weight: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The guessed bound rows, largest ``weight`` first, each kept only if the rows
    ``A_S x = b_S`` kept so far (with the equality rows) still have a solution.

    ADMM's multipliers can spread over rows that cannot all be active at once (a soft
    row, its frozen slack and a frozen task row on the same velocity); the greedy pass
    keeps the ones that carry the most.
    """
    keep = eq.copy()
    for i in sorted(np.flatnonzero(up | lo).tolist(), key=lambda k: -weight[k]):
        keep[i] = True
        A_S, b_S = A[keep], b[keep]
        x0 = np.linalg.lstsq(A_S, b_S, rcond=None)[0]
        if np.abs(A_S @ x0 - b_S).max() > PRIMAL_TOL:
            keep[i] = False
    return up & keep, lo & keep


def _equality_qp(
    P: np.ndarray, q: np.ndarray, A_S: np.ndarray, b_S: np.ndarray
) -> np.ndarray | None:
    """``argmin ½x'Px + q'x  s.t.  A_S x = b_S`` (null-space method; rows may be
    dependent); None if the rows are inconsistent."""
    n = len(q)
    if A_S.shape[0]:
        U, s, Vt = np.linalg.svd(A_S)
        rank = int(np.sum(s > 1e-10 * s[0])) if s[0] > 0 else 0
        x0 = Vt[:rank].T @ ((U[:, :rank].T @ b_S) / s[:rank])
        if np.abs(A_S @ x0 - b_S).max() > PRIMAL_TOL:
            return None
        N = Vt[rank:].T
    else:
        x0, N = np.zeros(n), np.eye(n)
    if not N.shape[1]:
        return x0
    return x0 + N @ np.linalg.solve(N.T @ P @ N, -(N.T @ (P @ x0 + q)))
