"""The value every constraint type produces: a block of rows ``lb <= A v <= ub``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RowBlock:
    """Linear rows on the world velocity ``v`` (3,).

    Attributes
    ----------
    kind : str
        Constraint type, e.g. ``"braking"``, ``"target"``, ``"speed"``, ``"reachable"``.
    A : ndarray, shape (m, 3)
        Row directions (unit vectors for braking rows) [-].
    lb, ub : ndarray, shape (m,)
        Bounds [m/s]; ``±inf`` for rows not in use.
    sensor : ndarray of int, shape (m,)
        Index of the sensor a row comes from, -1 if none.
    soft : bool
        Rows that may be violated at a price (slack) rather than hard rows.
    """

    kind: str
    A: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    sensor: np.ndarray
    soft: bool = False

    @property
    def m(self) -> int:
        """Number of rows."""
        return int(self.A.shape[0])

    def violation(self, v: np.ndarray) -> np.ndarray:
        """Per-row violation ``max(Av - ub, lb - Av, 0)`` [m/s], shape (m,)."""
        Av = self.A @ v
        with np.errstate(invalid="ignore"):
            return np.maximum(np.maximum(Av - self.ub, self.lb - Av), 0.0)
