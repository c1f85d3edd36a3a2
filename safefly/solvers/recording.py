"""Record the QPs a :class:`~safefly.filter.core.SafetyFilter` solves, for offline replay.

Nothing here changes the filter: recording works through the filter's public
``solver_factory`` argument. :class:`QPRecorder` hands out :class:`RecordingSolver`
instances that wrap a real backend and copy every problem ``(P, q, A, l, u)`` they are
asked to solve; :func:`record_filter` builds a recording filter and
:class:`LabellingFilter` names each recorded problem after the cascade level that posed
it (``"safety"``, ``"tasks"`` or ``"tasks:<k>"``, ``"pilot"``, ``"min_violation"``), using
``FilterResult.levels``, which lists the QPs of a tick in the order they were solved.

Example
-------
>>> from safefly import FilterConfig
>>> rec = QPRecorder()
>>> filt = record_filter(FilterConfig(), rec, source="demo")    # doctest: +SKIP
>>> filt.filter(v_pilot, scan)                                   # doctest: +SKIP
>>> rec.problems[0].level                                        # doctest: +SKIP
'safety'
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from safefly.errors import InputError
from safefly.solvers.base import QPBackend, QPData, QPSolution, QPSolver
from safefly.solvers.registry import make_solver


@dataclass(frozen=True)
class QPStructure:
    """Fixed sparsity pattern of one solver instance (one QP family of the filter).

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
    """One QP as the filter posed it: ``min ½x'Px + q'x  s.t.  l ≤ Ax ≤ u``.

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
    tick : int
        Filter call number within the source (0-based).
    level : str
        Cascade level that posed it (``"safety"``, ``"tasks"``, ``"pilot"``,
        ``"min_violation"``), or ``"unknown"`` when the tick could not be labelled.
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
    tick: int
    level: str
    x: np.ndarray
    ok: bool
    solve_us: float

    def with_level(self, level: str) -> QPProblem:
        """Copy with another level label."""
        return QPProblem(
            self.P,
            self.q,
            self.A,
            self.l,
            self.u,
            self.structure,
            self.source,
            self.tick,
            level,
            self.x,
            self.ok,
            self.solve_us,
        )


@dataclass
class QPRecorder:
    """Collects the problems of every :class:`RecordingSolver` it created.

    Attributes
    ----------
    structures : list of QPStructure
        One entry per solver instance created (in creation order).
    problems : list of QPProblem
        Every recorded problem, in solve order.
    source : str
        Label given to problems recorded from now on.
    tick : int
        Tick number given to problems recorded from now on.
    """

    structures: list[QPStructure] = field(default_factory=list)
    problems: list[QPProblem] = field(default_factory=list)
    source: str = ""
    tick: int = 0

    def factory(
        self, make: Callable[[], QPSolver] | str = "osqp", eps: float = 1e-5
    ) -> Callable[[], QPSolver]:
        """A ``solver_factory`` for :class:`~safefly.filter.core.SafetyFilter`.

        Parameters
        ----------
        make : callable or str
            Factory of the real backend, or a backend name for
            :func:`~safefly.solvers.registry.make_solver`.
        eps : float
            Tolerance passed to :func:`make_solver` when ``make`` is a name.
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

    def _register(self, P_pattern: np.ndarray, A_pattern: np.ndarray) -> int:
        idx = len(self.structures)
        self.structures.append(
            QPStructure(idx, np.array(P_pattern, dtype=bool), np.array(A_pattern, dtype=bool))
        )
        return idx

    def _add(self, problem: QPProblem) -> None:
        self.problems.append(problem)

    def label_last(self, levels: Sequence[str], count: int) -> None:
        """Name the last ``count`` problems after ``levels`` (same length, else "unknown")."""
        if count <= 0:
            return
        start = len(self.problems) - count
        names = list(levels) if len(levels) == count else ["unknown"] * count
        for i, name in enumerate(names):
            self.problems[start + i] = self.problems[start + i].with_level(str(name))


class RecordingSolver(QPBackend):
    """A :class:`~safefly.solvers.base.QPSolver` that wraps another and records every call.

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
        self.structure = -1

    def _setup(self, qp: QPData, P_pattern: np.ndarray, A_pattern: np.ndarray) -> None:
        """Register the pattern, then set up the inner backend."""
        self.structure = self.recorder._register(P_pattern, A_pattern)
        self.inner.setup(qp.P, qp.q, qp.A, qp.l, qp.u, P_pattern, A_pattern)

    def _solve(
        self, P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QPSolution:
        """Solve with the inner backend and store copies of the data and the answer."""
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
                rec.tick,
                "unknown",
                np.array(sol.x, dtype=float),
                bool(sol.ok),
                float(sol.solve_us),
            )
        )
        return sol


class LabellingFilter:
    """Wraps a recording :class:`~safefly.filter.core.SafetyFilter`; labels each tick's QPs.

    Has the filter's ``filter``/``reset`` methods and ``config`` attribute, so it can stand
    in for ``SafetyController.filter``.

    Parameters
    ----------
    inner : SafetyFilter
        Filter built with ``solver_factory=recorder.factory(...)``.
    recorder : QPRecorder
        The recorder behind that factory.
    """

    def __init__(self, inner: Any, recorder: QPRecorder) -> None:
        self.inner = inner
        self.recorder = recorder
        self.config = inner.config

    def reset(self) -> None:
        """Reset the wrapped filter."""
        self.inner.reset()

    def filter(self, *args: Any, **kwargs: Any) -> Any:
        """Call the wrapped filter, then label the QPs it solved with ``result.levels``."""
        rec = self.recorder
        before = len(rec.problems)
        res = self.inner.filter(*args, **kwargs)
        rec.label_last([lv.name for lv in res.levels], len(rec.problems) - before)
        rec.tick += 1
        return res


def record_filter(
    config: Any, recorder: QPRecorder, source: str = "", backend: str | None = None
) -> LabellingFilter:
    """A labelling, recording safety filter.

    Parameters
    ----------
    config : FilterConfig
        Filter parameters; ``config.backend`` solves unless ``backend`` is given.
    recorder : QPRecorder
        Receives the problems; its ``source`` is set and ``tick`` reset to 0.
    source : str
        Label of this flight.
    backend : str, optional
        Backend name overriding ``config.backend``.

    Returns
    -------
    LabellingFilter
    """
    from safefly.filter.core import SafetyFilter

    recorder.source = str(source)
    recorder.tick = 0
    name = config.backend if backend is None else backend
    return LabellingFilter(SafetyFilter(config, recorder.factory(name, config.eps)), recorder)
