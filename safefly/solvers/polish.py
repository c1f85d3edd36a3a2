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
the least-squares sense and NNLS picks multipliers among the non-unique ones.

Where the guess does not lead to a certificate (ADMM's multipliers zero, or spread over
nearly dependent rows, or its iterate far off), :func:`dual_active_set` solves the QP
exactly (the dual active-set method of Goldfarb and Idnani), started from the part of
the guess whose multipliers have the right signs; its answer is certified the same way.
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
#: :func:`dual_active_set` treats a constraint as dependent on the active ones when the
#: curvature ``dz'Pdz`` of its step is below this × its curvature with none active.
DEPENDENT_TOL = 1e-14


def polish(
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    l: np.ndarray,  # noqa: E741
    u: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
) -> np.ndarray | None:
    """The certified optimum of the QP (n,), found from ``x``, ``y``; None if none is.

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
    The guess is the bounds within :data:`ACTIVE_TOL` of ``x`` whose multiplier in ``y``
    exceeds :data:`DUAL_TOL` (a thin band: the bound its sign says), largest first, each
    kept only if the guessed rows can all hold at once. The equality QP on the guess is
    solved and returned if it certifies itself (most answers: ADMM's active rows are the
    optimum's). Otherwise :func:`dual_active_set` solves the QP exactly, started from the
    guess (its independent rows, those of wrong-signed multipliers dropped), and its
    answer is certified by the same test. None therefore means infeasible rows (or ``P``
    not positive definite, or rows so nearly dependent that rounding loses the
    method's face, see :func:`dual_active_set`), not a bad guess.
    """
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        return None
    qp = (P, q, A, l, u)
    try:
        eq, up, lo, weight = _guess(qp, x, y)
        sol = _certified_guess(qp, eq, up, lo)
        return sol if sol is not None else _exact(qp, eq, up, lo, weight)
    except np.linalg.LinAlgError:  # P not positive definite (on the guessed face)
        return None


def _certified_guess(
    qp: tuple[np.ndarray, ...], eq: np.ndarray, up: np.ndarray, lo: np.ndarray
) -> np.ndarray | None:
    """The equality QP on the guessed rows (``eq``, ``up``, ``lo`` masks, (m,)) of
    ``qp = (P, q, A, l, u)`` if it meets every row and certifies; else None."""
    P, q, A, l, u = qp  # noqa: E741
    S = eq | up | lo
    sol = _equality_qp(P, q, A[S], np.where(lo, l, u)[S])
    if sol is None or not _meets(A, l, u, sol):
        return None
    return sol if _stationary(P, q, A, sol, up, lo, eq) else None


def _meets(A: np.ndarray, l: np.ndarray, u: np.ndarray, x: np.ndarray) -> bool:  # noqa: E741
    """Whether ``x`` meets every row to :data:`PRIMAL_TOL`."""
    Ax = A @ x
    return bool(np.all(Ax - u <= PRIMAL_TOL) and np.all(l - Ax <= PRIMAL_TOL))


def _guess(
    qp: tuple[np.ndarray, ...], x: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(eq, up, lo, weight)``: the equality rows, the guess of the active upper
    and lower bounds (see :func:`polish`) and the guess's weights ``|y|`` (m,)."""
    _, _, A, l, u = qp  # noqa: E741
    Ax = A @ x
    has_u, has_l = u < INF_BOUND, l > -INF_BOUND
    eq = has_u & has_l & (u == l)
    carried = np.abs(y) > DUAL_TOL
    up = has_u & ~eq & (Ax >= u - ACTIVE_TOL) & carried & (y > 0)
    lo = has_l & ~eq & (Ax <= l + ACTIVE_TOL) & carried & (y < 0)
    weight = np.abs(y)
    up, lo = _consistent(A, np.where(lo, l, u), eq, up, lo, weight)
    return eq, up, lo, weight


def _stationary(
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    x: np.ndarray,
    up: np.ndarray,
    lo: np.ndarray,
    eq: np.ndarray,
) -> bool:
    """Whether multipliers of the right signs on the rows ``up`` (``≥ 0``), ``lo``
    (``≤ 0``) and ``eq`` (free) make ``x`` stationary to :data:`DUAL_RES_TOL` (NNLS)."""
    g = P @ x + q
    M = np.hstack([A[up].T, -A[lo].T, A[eq].T, -A[eq].T])
    if not M.shape[1]:
        return float(np.abs(g).max()) <= DUAL_RES_TOL
    rnorm = nnls(M, -g)[1]
    return bool(rnorm <= DUAL_RES_TOL * max(1.0, float(np.abs(g).max())))


def _exact(
    qp: tuple[np.ndarray, ...],
    eq: np.ndarray,
    up: np.ndarray,
    lo: np.ndarray,
    weight: np.ndarray,
) -> np.ndarray | None:
    """The QP ``qp = (P, q, A, l, u)`` solved by :func:`dual_active_set` from the guess
    (``up``, ``lo`` masks (m,), by ``weight``), and certified; None if infeasible or
    not certified."""
    P, q, A, l, u = qp  # noqa: E741
    m = len(u)
    # one-sided rows: A x <= u (index i), -A x <= -l (index m + i); no bound: +inf
    N = np.vstack([A, -A])
    b = np.concatenate([np.where(u < INF_BOUND, u, np.inf), np.where(l > -INF_BOUND, -l, np.inf)])
    start = sorted(
        [*np.flatnonzero(up).tolist(), *(m + np.flatnonzero(lo)).tolist()],
        key=lambda k: -weight[k % m],
    )
    found = dual_active_set(P, q, N, b, start)
    if found is None:
        return None
    sol, active = found
    held = np.zeros(2 * m, dtype=bool)
    held[active] = True
    ok = _stationary(P, q, A, sol, held[:m] & ~eq, held[m:] & ~eq, eq)
    return sol if ok and _meets(A, l, u, sol) else None


def dual_active_set(
    P: np.ndarray,
    q: np.ndarray,
    N: np.ndarray,
    b: np.ndarray,
    start: list[int] | tuple[int, ...] = (),
    max_iter: int | None = None,
) -> tuple[np.ndarray, list[int]] | None:
    """``argmin ½x'Px + q'x  s.t.  N x ≤ b`` exactly, by the dual active-set method.

    Goldfarb and Idnani's method: from a point that minimises the cost on a set of
    active constraints with non-negative multipliers (dual feasible), the most violated
    constraint is added, its multiplier raised while the point moves along the active
    face; an active multiplier that would turn negative drops its constraint first (a
    partial step), a constraint dependent on the active ones moves the multipliers only.
    Each full step raises the cost, so no active set returns: the method ends, at the
    optimum or with a violated constraint whose multiplier can rise without bound (the
    constraints are infeasible).

    Parameters
    ----------
    P, q : ndarray, shapes (n, n), (n,)
        The cost, as in :func:`polish` (``P`` positive definite).
    N : ndarray, shape (k, n)
        One-sided constraint normals.
    b : ndarray, shape (k,)
        Bounds (``+inf``: no constraint).
    start : sequence of int
        Constraints to start from, in order of preference: the independent ones are held
        as equalities, then those with negative multipliers dropped (most negative first)
        until the start is dual feasible.
    max_iter : int, optional
        Additions and drops at most (default ``50 + 4 k``).

    Returns
    -------
    (x, active) or None
        The optimum (n,) (every constraint met to :data:`PRIMAL_TOL`) and the indices of
        the constraints active there, or None if the constraints are infeasible, the
        iteration limit is reached or rounding loses the active face (see Notes).

    Raises
    ------
    numpy.linalg.LinAlgError
        ``P`` is not positive definite.

    Notes
    -----
    Rows that are nearly dependent and inconsistent (a band on ``−v_x``, a slack row
    ``v_x − s_x`` and the slack's band ``s_x``, which together bound ``2·10⁻⁵ v_y``)
    drive the multipliers towards infinity as infeasible rows do, and the equality
    systems become singular to rounding; a point that no longer meets its active
    constraints is then given up (None), never returned.
    """
    np.linalg.cholesky(P)  # raises unless positive definite
    limit = 50 + 4 * len(b) if max_iter is None else int(max_iter)
    active: list[int] = []
    for k in start:  # the independent part of the start, in its order
        if len(active) < len(q) and np.isfinite(b[k]) and _independent(N[active], N[k]):
            active.append(k)
    x, lam = _kkt(P, q, N[active], b[active])
    while active and lam.min() < 0:  # dual feasibility repair
        del active[int(np.argmin(lam))]
        x, lam = _kkt(P, q, N[active], b[active])
    while True:
        s = N @ x - b
        if active and s[active].max() > PRIMAL_TOL:
            return None  # the face is lost to rounding (nearly dependent rows, see Notes)
        s[active] = -np.inf
        p = int(np.argmax(s))
        if not s[p] > PRIMAL_TOL:
            return x, active
        n_p = N[p]
        free = float(n_p @ np.linalg.solve(P, n_p))  # curvature with nothing active
        while True:
            if limit <= 0:
                return None
            limit -= 1
            dx, dlam = _kkt_step(P, N[active], n_p)
            curv = -float(n_p @ dx)  # = dx'P dx
            dependent = curv <= DEPENDENT_TOL * free
            falling = np.flatnonzero(dlam < -1e-13)
            t_dual, k = np.inf, -1
            if falling.size:
                ratios = lam[falling] / -dlam[falling]
                j = int(np.argmin(ratios))
                t_dual, k = float(ratios[j]), int(falling[j])
            t_full = np.inf if dependent else float(n_p @ x - b[p]) / curv
            if not np.isfinite(min(t_dual, t_full)):
                return None  # infeasible: the multiplier of p rises without bound
            t = min(t_dual, t_full)
            if not dependent:
                x = x + t * dx
            lam = lam + t * dlam
            if t_full <= t_dual:  # p holds: add it, and re-solve on the new face
                active.append(p)
                x, lam = _kkt(P, q, N[active], b[active])
                break
            del active[k]  # a multiplier reached zero: drop its constraint
            lam = np.delete(lam, k)


def _independent(N_A: np.ndarray, n_k: np.ndarray) -> bool:
    """Whether ``n_k`` is outside the span of the rows of ``N_A`` (relative 1e-9)."""
    if not N_A.shape[0]:
        return bool(np.abs(n_k).max() > 0)
    c = np.linalg.lstsq(N_A.T, n_k, rcond=None)[0]
    return bool(np.linalg.norm(n_k - N_A.T @ c) > 1e-9 * np.linalg.norm(n_k))


def _kkt(
    P: np.ndarray, q: np.ndarray, N_A: np.ndarray, b_A: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Minimiser (n,) of the cost with ``N_A x = b_A`` and its multipliers (k,)."""
    n, k = len(q), N_A.shape[0]
    K = np.block([[P, N_A.T], [N_A, np.zeros((k, k))]])
    z = np.linalg.solve(K, np.concatenate([-q, b_A]))
    return z[:n], z[n:]


def _kkt_step(P: np.ndarray, N_A: np.ndarray, n_p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Change of the point (n,) and of the active multipliers (k,) per unit of the
    multiplier of ``n_p`` (stationarity and the active constraints kept)."""
    n, k = len(n_p), N_A.shape[0]
    K = np.block([[P, N_A.T], [N_A, np.zeros((k, k))]])
    z = np.linalg.solve(K, np.concatenate([-n_p, np.zeros(k)]))
    return z[:n], z[n:]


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
