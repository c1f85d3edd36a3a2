"""The value every constraint type produces: a block of rows ``lb <= A v <= ub``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safefly.errors import InputError
from safefly.jit import is_kernel_output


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


def check_row_outputs(A: np.ndarray, ub: np.ndarray, row: int, m: int, kind: str) -> None:
    """Check that ``A`` and ``ub`` can take ``m`` rows from ``row``: C-contiguous,
    writeable float64 arrays of shapes (≥ row + m, ≥ 3) and (≥ row + m,) (the compiled
    row writers do not check bounds).

    Raises
    ------
    InputError
        Outputs that cannot take the rows, naming the ``kind`` of rows.
    """
    if not (
        is_kernel_output(A, A.shape)
        and is_kernel_output(ub, ub.shape)
        and A.ndim == 2
        and A.shape[1] >= 3
        and ub.ndim == 1
        and 0 <= row
        and row + m <= min(A.shape[0], ub.shape[0])
    ):
        raise InputError(
            f"{kind} rows need C-contiguous float64 outputs with {row + m} rows, "
            f"got A {np.shape(A)}, ub {np.shape(ub)}"
        )
