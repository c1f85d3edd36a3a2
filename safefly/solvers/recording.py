"""Record the QPs a solver is asked to solve, for offline replay (:mod:`safefly.solvers.replay`).

A :class:`RecordingSolver` wraps a real backend and copies every problem
``(P, q, A, l, u)`` it solves, with the backend's answer and the name of the cascade
level that posed it (the :class:`~safefly.hqp.cascade.Cascade` announces each QP through
``note_level``; the filter's fallback announces ``"min_violation"``). A
:class:`QPRecorder` collects the problems of every wrapper it made. Nothing here knows
the filter; there are two ways to attach a recorder:

* ``with recorder.recording(source="flight"):`` — every solver that
  :func:`~safefly.solvers.registry.make_solver` builds inside the block is wrapped
  (through :func:`~safefly.solvers.registry.wrapping_solvers`), so a whole closed-loop
  flight is recorded without touching the controller;
* ``SafetyFilter(config, solver_factory=recorder.factory("daqp"))`` — one filter only.

Example
-------
>>> rec = QPRecorder()
>>> with rec.recording(source="demo"):                          # doctest: +SKIP
...     SafetyFilter().filter(v_pilot, scan)
>>> rec.problems[0].level                                       # doctest: +SKIP
'safety'
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np

from safefly.errors import InputError
from safefly.solvers.base import QPBackend, QPData, QPSolution, QPSolver
from safefly.solvers.registry import make_solver, wrapping_solvers

#: Level label of a QP whose poser announced no level.
UNLABELLED = "unlabelled"


@dataclass(frozen=True)
class QPStructure:
    """Fixed sparsity pattern of one solver instance (one QP family).

    Attributes
    ----------
    index : int
        Position in :attr:`QPRecorder.structures`.
    P_pattern : ndarray of bool, shape (n, n)
        Entries of ``P`` that may be nonzero.
    A_pattern : ndarray of bool, shape (m, n)
        Entries of ``A`` that may be nonzero.
    """

    index: int
    P_pattern: np.ndarray
    A_pattern: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """``(n, m)``: variables and rows."""
        return int(self.P_pattern.shape[0]), int(self.A_pattern.shape[0])


@dataclass(frozen=True)
class QPProblem:
    """One recorded QP: ``min ½x'Px + q'x  s.t.  l ≤ Ax ≤ u``.

    Attributes
    ----------
    P : ndarray, shape (n, n)
        Cost matrix.
    q : ndarray, shape (n,)
        Linear cost.
    A : ndarray, shape (m, n)
        Constraint matrix.
    l, u : ndarray, shape (m,)
        Row bounds (``±inf`` allowed).
    structure : int
        Index of the :class:`QPStructure` (solver instance) that solved it.
    source : str
        Label of the flight it came from (e.g. the scenario name).
    run : int
        Cascade run within the source (0-based): the number of level-1 (``"safety"``)
        QPs recorded from the source before this one's run began. A filter tick that
        falls back runs the cascade twice.
    level : str
        Level that posed it (``"safety"``, ``"tasks"``, ``"tasks:<k>"``,
        ``"tasks:soft"``, ``"pilot"``, ``"min_violation"``), or :data:`UNLABELLED`.
    x : ndarray, shape (n,)
        The recording backend's answer (NaN where it failed).
    ok : bool
        The recording backend reported success.
    solve_us : float
        The recording backend's solve time during the flight [µs].
    """

    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    l: np.ndarray  # noqa: E741
    u: np.ndarray
    structure: int
    source: str
    run: int
    level: str
    x: np.ndarray
    ok: bool
    solve_us: float

    def with_level(self, level: str) -> QPProblem:
        """Copy with another level label."""
        return replace(self, level=str(level))


@dataclass
class QPRecorder:
    """Collects the problems of every :class:`RecordingSolver` it created.

    Attributes
    ----------
    structures : list of QPStructure
        One entry per solver instance set up (in set-up order).
    problems : list of QPProblem
        Every recorded problem, in solve order.
    source : str
        Label given to problems recorded from now on.
    run : int
        Cascade run number given to problems recorded from now on (see
        :attr:`QPProblem.run`); reset to 0 by :meth:`recording`.
    """

    structures: list[QPStructure] = field(default_factory=list)
    problems: list[QPProblem] = field(default_factory=list)
    source: str = ""
    run: int = 0
    _safety_seen: bool = field(default=False, repr=False)

    def wrap(self, solver: QPSolver) -> RecordingSolver:
        """``solver`` wrapped so that its problems come here."""
        return RecordingSolver(solver, self)

    def factory(
        self, make: Callable[[], QPSolver] | str = "daqp", eps: float = 1e-5
    ) -> Callable[[], QPSolver]:
        """A ``solver_factory`` (e.g. for :class:`~safefly.filter.core.SafetyFilter`).

        Parameters
        ----------
        make : callable or str
            Factory of the real backend, or a backend name for
            :func:`~safefly.solvers.registry.make_solver`.
        eps : float
            Tolerance passed to :func:`make_solver` when ``make`` is a name.

        Raises
        ------
        SolverError
            Unknown backend name (at once, not at the first solve).
        """
        if isinstance(make, str):
            name = make
            make_solver(name, eps)  # fail early on a bad name

            def make() -> QPSolver:
                return make_solver(name, eps)

        inner_make = make

        def build() -> QPSolver:
            return RecordingSolver(inner_make(), self)

        return build

    @contextmanager
    def recording(self, source: str = "") -> Iterator[QPRecorder]:
        """Record every solver :func:`make_solver` builds inside the block.

        Parameters
        ----------
        source : str
            Label of the problems recorded in the block (its run count starts at 0).
        """
        self.source, self.run, self._safety_seen = str(source), 0, False
        with wrapping_solvers(self.wrap):
            yield self

    def _register(self, P_pattern: np.ndarray, A_pattern: np.ndarray) -> int:
        idx = len(self.structures)
        self.structures.append(
            QPStructure(idx, np.array(P_pattern, dtype=bool), np.array(A_pattern, dtype=bool))
        )
        return idx

    def _add(self, problem: QPProblem) -> None:
        self.problems.append(problem)

    def _run_of(self, level: str) -> int:
        """Run number of a problem of ``level`` (a ``"safety"`` QP starts a new run)."""
        if level == "safety":
            if self._safety_seen:
                self.run += 1
            self._safety_seen = True
        return self.run


class RecordingSolver(QPBackend):
    """A :class:`~safefly.solvers.base.QPSolver` that wraps another and records every call.

    It passes the inner backend's answers through unchanged and has its ``tolerance``,
    so a cascade poses the same QPs with or without the wrapper.

    Parameters
    ----------
    inner : QPSolver
        The backend that really solves.
    recorder : QPRecorder
        Where problems go.

    Notes
    -----
    :meth:`solve` before :meth:`setup` raises :class:`~safefly.errors.InputError`.
    """

    unready_error = InputError

    def __init__(self, inner: QPSolver, recorder: QPRecorder) -> None:
        self.inner = inner
        self.recorder = recorder
        self.name = f"recording:{inner.name}"
        self.tolerance = float(getattr(inner, "tolerance", 0.0))
        self.structure = -1
        self._level = UNLABELLED

    def note_level(self, name: str) -> None:
        """Label the next solve with the level ``name``."""
        self._level = str(name)

    def _setup(self, qp: QPData, P_pattern: np.ndarray, A_pattern: np.ndarray) -> None:
        """Register the pattern, then set up the inner backend."""
        self.structure = self.recorder._register(P_pattern, A_pattern)
        self.inner.setup(qp.P, qp.q, qp.A, qp.l, qp.u, P_pattern, A_pattern)

    def _solve(
        self, P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QPSolution:
        """Solve with the inner backend and store copies of the data and the answer."""
        level, self._level = self._level, UNLABELLED
        sol = self.inner.solve(P, q, A, lo, hi)
        rec = self.recorder
        rec._add(
            QPProblem(
                np.array(P, dtype=float),
                np.array(q, dtype=float),
                np.array(A, dtype=float),
                np.array(lo, dtype=float),
                np.array(hi, dtype=float),
                self.structure,
                rec.source,
                rec._run_of(level),
                level,
                np.array(sol.x, dtype=float),
                bool(sol.ok),
                float(sol.solve_us),
            )
        )
        return sol
