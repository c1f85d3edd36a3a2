"""QP backends behind one protocol: native OSQP and DAQP, and any qpsolvers backend."""

from safefly.solvers.base import QPSolution, QPSolver
from safefly.solvers.daqp_backend import DaqpSolver
from safefly.solvers.osqp_backend import OsqpSolver
from safefly.solvers.qpsolvers_backend import QpsolversSolver
from safefly.solvers.registry import BACKENDS, make_solver

__all__ = [
    "BACKENDS",
    "DaqpSolver",
    "OsqpSolver",
    "QPSolution",
    "QPSolver",
    "QpsolversSolver",
    "make_solver",
]
