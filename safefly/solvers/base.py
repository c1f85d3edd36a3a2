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

import contextlib
import io
import os
import sys
import time
from abc import abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from safefly.errors import SafeflyError, SolverError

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
    """A QP backend with a fixed problem structure (set up once, updated every tick).

    Two optional members are read with ``getattr`` by the callers that use them:

    * ``tolerance`` (float): the accuracy of the backend's answers, in the units of the
      rows (absolute feasibility and optimality); 0 or absent for an exact
      (active-set) backend. :class:`~safefly.hqp.cascade.Cascade` poses its task levels
      for an iterative backend (> 0) as proximal steps and widens its frozen bands.
    * ``note_level(name)``: called with the name of the cascade level that is about to
      be solved (``"safety"``, ``"tasks:<k>"``, ``"pilot"``, …), for recording wrappers.
    """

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
    n = q.shape[0]
    m = A.shape[0]
    if P.shape != (n, n) or A.shape != (m, n) or l.shape != (m,) or u.shape != (m,):
        raise SolverError(
            f"QP shapes disagree: P {P.shape}, q {q.shape}, A {A.shape}, l {l.shape}, u {u.shape}"
        )
    return n, m


@dataclass(frozen=True)
class QPData:
    """The data of one QP, ``min ½x'Px + q'x  s.t.  l ≤ Ax ≤ u`` (shapes already checked).

    Attributes
    ----------
    P, q, A, l, u : ndarray
        Cost (n, n), linear cost (n,), constraints (m, n) and row bounds (m,) with
        ``±inf`` allowed: the arguments of :meth:`QPSolver.setup`.
    """

    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    l: np.ndarray  # noqa: E741
    u: np.ndarray

    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.q.shape[0])

    @property
    def m(self) -> int:
        """Number of constraint rows."""
        return int(self.A.shape[0])


def timed_solution(
    t0: float, x: np.ndarray, ok: bool, status: str, iterations: int = -1
) -> QPSolution:
    """A :class:`QPSolution` whose ``solve_us`` is the wall time since ``t0``.

    Parameters
    ----------
    t0 : float
        ``time.perf_counter()`` at the start of the backend call [s].
    x : ndarray, shape (n,)
        Primal answer.
    ok, status, iterations
        As in :class:`QPSolution`.
    """
    return QPSolution(x, ok, status, (time.perf_counter() - t0) * 1e6, iterations)


def failed_solution(t0: float, n: int, status: str) -> QPSolution:
    """A failed :class:`QPSolution`: ``x`` all NaN (shape ``(n,)``), timed since ``t0``."""
    return timed_solution(t0, np.full(n, np.nan), False, status)


class QPBackend(QPSolver):
    """Shared front of the backends: shape checks, set-up state and pattern conversion.

    Subclasses implement :meth:`_setup` (given checked data and boolean patterns) and
    :meth:`_solve` (given the new data; returns the :class:`QPSolution`, usually through
    :func:`timed_solution` / :func:`failed_solution`). :meth:`solve` before a successful
    :meth:`setup` raises ``unready_error`` unless ``needs_setup`` is False.

    Attributes
    ----------
    name : str
        Backend label.
    tolerance : float
        Accuracy of the answers (class attribute; 0 = exact, see :class:`QPSolver`).
    needs_setup : bool
        Whether :meth:`solve` requires a prior :meth:`setup` (class attribute).
    unready_error : type of SafeflyError
        Raised by :meth:`solve` before :meth:`setup` (class attribute).
    """

    name: str = "qp"
    #: Accuracy of the answers (see :class:`QPSolver`); 0 = exact.
    tolerance: float = 0.0
    needs_setup: bool = True
    unready_error: type[SafeflyError] = SolverError
    #: Variables and rows of the set-up problem (-1 before :meth:`setup`).
    _n: int = -1
    _m: int = -1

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
        """Check the shapes, then :meth:`_setup` (arguments as :meth:`QPSolver.setup`)."""
        n, m = check_problem(P, q, A, l, u)
        self._setup(
            QPData(P, q, A, l, u),
            np.asarray(P_pattern, dtype=bool),
            np.asarray(A_pattern, dtype=bool),
        )
        self._n, self._m = n, m

    def solve(
        self,
        P: np.ndarray,
        q: np.ndarray,
        A: np.ndarray,
        l: np.ndarray,  # noqa: E741
        u: np.ndarray,
    ) -> QPSolution:
        """Refuse before set-up, else :meth:`_solve` (arguments as :meth:`QPSolver.solve`)."""
        if self._n < 0 and self.needs_setup:
            raise self.unready_error(f"{type(self).__name__}.solve called before setup")
        return self._solve(P, q, A, l, u)

    @abstractmethod
    def _setup(self, qp: QPData, P_pattern: np.ndarray, A_pattern: np.ndarray) -> None:
        """Backend set-up; ``P_pattern`` (n, n) and ``A_pattern`` (m, n) are boolean."""

    @abstractmethod
    def _solve(
        self, P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QPSolution:
        """Backend solve with the new data; ``lo``, ``hi`` are the row bounds ``l``, ``u``."""


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Silence stdout at the file-descriptor level (C libraries print banners)."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
