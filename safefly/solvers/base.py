"""The QP solver protocol shared by every backend.

All backends solve the same problem class::

    minimise    0.5 x' P x + q' x
    subject to  l <= A x <= u

with dense ``P`` (n, n) symmetric positive definite and dense ``A`` (m, n). A backend is
set up once with the *pattern* of ``P`` (upper triangle) and ``A`` (boolean masks); every
later call passes full dense arrays whose nonzeros must lie inside that pattern, so the
sparsity (and for OSQP the symbolic factorisation) never changes. Unused rows are kept
and given bounds ``(-inf, +inf)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

#: Bounds with magnitude above this are treated as infinite by every backend.
INF_BOUND = 1e20


@dataclass(frozen=True)
class QPSolution:
    """Result of one QP solve.

    Attributes
    ----------
    x : ndarray, shape (n,)
        Primal solution; only meaningful when ``ok`` is True (never NaN-free otherwise).
    ok : bool
        The backend reported an optimal (or optimal-inaccurate with a finite x) solution.
    status : str
        Backend status text, e.g. ``"solved"``, ``"primal infeasible"``.
    solve_us : float
        Wall time of the backend call [µs].
    iterations : int
        Backend iterations (-1 if unknown).
    """

    x: np.ndarray
    ok: bool
    status: str
    solve_us: float
    iterations: int = -1


class QPSolver(Protocol):
    """A QP backend with a fixed problem structure (set up once, updated every tick)."""

    name: str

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
        """Fix the structure and the first data.

        Parameters
        ----------
        P : ndarray, shape (n, n)
            Symmetric positive definite cost matrix.
        q : ndarray, shape (n,)
            Linear cost.
        A : ndarray, shape (m, n)
            Constraint matrix.
        l, u : ndarray, shape (m,)
            Row bounds (``±inf`` allowed).
        P_pattern : ndarray of bool, shape (n, n)
            Entries of ``P`` that may ever be nonzero (symmetric).
        A_pattern : ndarray of bool, shape (m, n)
            Entries of ``A`` that may ever be nonzero.
        """

    def solve(
        self,
        P: np.ndarray,
        q: np.ndarray,
        A: np.ndarray,
        l: np.ndarray,  # noqa: E741
        u: np.ndarray,
    ) -> QPSolution:
        """Solve with new data (same shapes and pattern as at set-up)."""
        ...


def check_problem(
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    l: np.ndarray,  # noqa: E741
    u: np.ndarray,
) -> tuple[int, int]:
    """Check shapes of a QP; return ``(n, m)``.

    Raises
    ------
    SolverError
        If the shapes do not agree.
    """
    from safefly.errors import SolverError

    n = q.shape[0]
    m = A.shape[0]
    if P.shape != (n, n) or A.shape != (m, n) or l.shape != (m,) or u.shape != (m,):
        raise SolverError(
            f"QP shapes disagree: P {P.shape}, q {q.shape}, A {A.shape}, l {l.shape}, u {u.shape}"
        )
    return n, m
