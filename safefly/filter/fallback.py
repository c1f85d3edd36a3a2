"""Fallback layer 2: minimise the largest violation of the braking rows (ORCA-3D style LP)."""

from __future__ import annotations

import numpy as np

from safefly.solvers.base import QPSolution, QPSolver

_REG = 1e-3


class MinViolation:
    """``min t + ε‖v − v_pilot‖²`` s.t. ``a_i·v − t ≤ ub_i``, ``|v| ≤ v_max``, ``t ≥ 0``.

    Parameters
    ----------
    solver : QPSolver
        Backend instance (set up here, once).
    m_brake : int
        Number of braking/target rows.
    v_max : float
        Speed box [m/s].
    """

    def __init__(self, solver: QPSolver, m_brake: int, v_max: float) -> None:
        self.solver = solver
        self.m_brake = int(m_brake)
        m = self.m_brake + 4
        self.A = np.zeros((m, 4))
        self.A[: self.m_brake, 0] = 1.0
        self.A[: self.m_brake, 3] = -1.0
        self.A[self.m_brake : self.m_brake + 3, 0:3] = np.eye(3)
        self.A[-1, 3] = 1.0
        self.l = np.full(m, -np.inf)
        self.u = np.full(m, np.inf)
        self.l[self.m_brake : self.m_brake + 3] = -v_max
        self.u[self.m_brake : self.m_brake + 3] = v_max
        self.l[-1] = 0.0
        self.P = np.diag([2 * _REG, 2 * _REG, 2 * _REG, 2 * _REG])
        self.q = np.zeros(4)
        self.q[3] = 1.0
        A_pattern = np.zeros((m, 4), dtype=bool)
        A_pattern[: self.m_brake, :] = True
        A_pattern[self.m_brake :, :] = self.A[self.m_brake :] != 0
        solver.setup(self.P, self.q, self.A, self.l, self.u, self.P != 0, A_pattern)
        self._note = getattr(solver, "note_level", None)

    def solve(self, A_brake: np.ndarray, ub_brake: np.ndarray, v_pilot: np.ndarray) -> QPSolution:
        """Solve for the current braking rows ``A_brake`` (m_brake, 3), ``ub_brake`` (m_brake,)."""
        self.A[: self.m_brake, 0:3] = A_brake
        self.u[: self.m_brake] = ub_brake
        self.q[0:3] = -2 * _REG * v_pilot
        if self._note is not None:
            self._note("min_violation")
        return self.solver.solve(self.P, self.q, self.A, self.l, self.u)
