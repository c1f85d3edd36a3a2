"""Backend selection by one config value: ``"osqp" | "daqp" | "qpsolvers:<name>"``."""

from __future__ import annotations

from safefly.errors import SolverError
from safefly.solvers.base import QPSolver
from safefly.solvers.daqp_backend import DaqpSolver
from safefly.solvers.osqp_backend import OsqpSolver
from safefly.solvers.qpsolvers_backend import QpsolversSolver

BACKENDS = ("osqp", "daqp", "qpsolvers:<name>")


def make_solver(backend: str, eps: float = 1e-5) -> QPSolver:
    """Create a fresh solver instance.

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
