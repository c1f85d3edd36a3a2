"""Backend selection by one config value: ``"osqp" | "daqp" | "qpsolvers:<name>"``."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar

from safefly.errors import SolverError
from safefly.solvers.base import QPSolver
from safefly.solvers.daqp_backend import DaqpSolver
from safefly.solvers.osqp_backend import OsqpSolver
from safefly.solvers.qpsolvers_backend import QpsolversSolver

BACKENDS = ("osqp", "daqp", "qpsolvers:<name>")

#: Wrappers of the open :func:`wrapping_solvers` blocks, outermost first.
_WRAPPERS: ContextVar[tuple[Callable[[QPSolver], QPSolver], ...]] = ContextVar(
    "safefly_solver_wrappers", default=()
)


@contextmanager
def wrapping_solvers(wrap: Callable[[QPSolver], QPSolver]) -> Iterator[None]:
    """Inside the block, :func:`make_solver` returns ``wrap(solver)``.

    The hook through which :class:`~safefly.solvers.recording.QPRecorder` records every
    QP of a flight: whoever builds solvers by name (the safety filter, the hybrid's
    global layer) gets wrapped ones, with no change to their code. Blocks nest (the
    outer wrapper wraps the inner one's result) and are local to the thread / context.

    Parameters
    ----------
    wrap : callable
        ``QPSolver -> QPSolver``.
    """
    token = _WRAPPERS.set((*_WRAPPERS.get(), wrap))
    try:
        yield
    finally:
        _WRAPPERS.reset(token)


def make_solver(backend: str, eps: float = 1e-5) -> QPSolver:
    """Create a fresh solver instance (wrapped inside :func:`wrapping_solvers`).

    Parameters
    ----------
    backend : str
        ``"osqp"``, ``"daqp"`` or ``"qpsolvers:<name>"``.
    eps : float
        Tolerance for iterative backends (OSQP).

    Raises
    ------
    SolverError
        Unknown, empty or unavailable backend (the message names it).
    """
    solver = _make(backend, eps)
    for wrap in reversed(_WRAPPERS.get()):  # the innermost block wraps first
        solver = wrap(solver)
    return solver


def _make(backend: str, eps: float) -> QPSolver:
    if not isinstance(backend, str) or not backend:
        raise SolverError(f"missing QP backend name: {backend!r}; choose one of {BACKENDS}")
    if backend == "osqp":
        return OsqpSolver(eps=eps)
    if backend == "daqp":
        return DaqpSolver()
    if backend.startswith("qpsolvers:"):
        name = backend.split(":", 1)[1]
        if not name:
            raise SolverError(f"backend {backend!r} names no qpsolvers backend")
        return QpsolversSolver(name)
    raise SolverError(f"unknown QP backend {backend!r}; choose one of {BACKENDS}")
