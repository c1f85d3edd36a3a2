"""User constraints: rows a caller adds to :class:`~safefly.SafetyFilter`'s hard block.

A constraint is set up once with a fixed row count ``m`` and asked for its rows every
tick (build separately from solve: the filter assembles and solves). The filter treats
its rows like the radar's braking rows: hard, checked after every QP layer, kept by the
fallbacks. Stopping must stay allowed: every row must admit ``v = 0``
(``lb ≤ 0 ≤ ub``), so the filter widens a bound that excludes it to 0 (a constraint
cannot demand motion); a NaN bound is a programmer error.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from safefly.constraints.rows import RowBlock, check_row_outputs
from safefly.errors import ConfigError, InputError
from safefly.jit import jit, kernel_array
from safefly.radar.scan import RadarScan
from safefly.state import VehicleState


@dataclass(frozen=True)
class FilterTick:
    """What a constraint may look at in one filter tick.

    Attributes
    ----------
    t : float
        Scan time [s].
    scan : RadarScan
        The scan being filtered.
    rotation : ndarray, shape (3, 3)
        Checked body-to-world rotation of the scan.
    state : VehicleState or None
        The vehicle state, when the caller gave one.
    pilot : ndarray, shape (3,)
        The pilot's world velocity command [m/s].
    """

    t: float
    scan: RadarScan
    rotation: np.ndarray
    state: VehicleState | None
    pilot: np.ndarray


class Constraint(ABC):
    """Base class of a user constraint: ``m`` hard rows ``lb ≤ A·v ≤ ub`` on the velocity.

    Subclasses set :attr:`kind` (the name binding rows get in
    :attr:`~safefly.FilterResult.active`) and :attr:`m`, and implement :meth:`rows`.
    """

    kind: str = "user"
    m: int = 1

    @abstractmethod
    def rows(self, tick: FilterTick) -> RowBlock:
        """This tick's rows: ``A`` (m, 3), ``lb``/``ub`` (m,) [m/s]; ``±inf`` = unused."""


def check_constraint(c: object) -> tuple[str, int]:
    """``(kind, m)`` of a user constraint, or :class:`ConfigError` naming what is wrong."""
    kind = getattr(c, "kind", None)
    m = getattr(c, "m", None)
    if not isinstance(kind, str) or not kind:
        raise ConfigError(f"constraint {c!r}: kind must be a non-empty string, got {kind!r}")
    if isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1:
        raise ConfigError(f"constraint {kind!r}: m must be an integer >= 1, got {m!r}")
    if not callable(getattr(c, "rows", None)):
        raise ConfigError(f"constraint {kind!r} has no rows(tick) method")
    return kind, int(m)


def one_sided(
    block: object, kind: str, m: int, A_out: np.ndarray, ub_out: np.ndarray, row: int
) -> None:
    """Write the block as ``2m`` one-sided rows ``G·v ≤ h`` (``G = [A; −A]``,
    ``h = max([ub; −lb], 0) ≥ 0``) into ``A_out[row : row + 2m, :3]`` and
    ``ub_out[row : row + 2m]`` (C-contiguous float64, as the cascade's rows are).

    Raises
    ------
    InputError
        The block is not a :class:`RowBlock` of ``m`` rows, or has a NaN or non-finite
        row direction.
    """
    if not isinstance(block, RowBlock):
        raise InputError(f"constraint {kind!r}: rows() must return a RowBlock, got {block!r}")
    A = kernel_array(block.A)
    lb = kernel_array(block.lb)
    ub = kernel_array(block.ub)
    if A.shape != (m, 3) or lb.shape != (m,) or ub.shape != (m,):
        raise InputError(
            f"constraint {kind!r}: rows() gave A {A.shape}, lb {lb.shape}, ub {ub.shape}; "
            f"expected ({m}, 3), ({m},), ({m},)"
        )
    check_row_outputs(A_out, ub_out, row, 2 * m, f"constraint {kind!r}:")
    if not _write_one_sided(A, lb, ub, A_out, ub_out, row):
        raise InputError(f"constraint {kind!r}: rows() gave a non-finite A or a NaN bound")


@jit
def _write_one_sided(
    A: np.ndarray, lb: np.ndarray, ub: np.ndarray, A_out: np.ndarray, ub_out: np.ndarray, row: int
) -> bool:
    """:func:`one_sided`, compiled; False (nothing written) when ``A`` (m, 3) is not
    finite or a bound is NaN."""
    m = A.shape[0]
    for i in range(m):
        if not (np.isfinite(A[i, 0]) and np.isfinite(A[i, 1]) and np.isfinite(A[i, 2])):
            return False
        if np.isnan(lb[i]) or np.isnan(ub[i]):
            return False
    for i in range(m):
        for c in range(3):
            A_out[row + i, c] = A[i, c]
            A_out[row + m + i, c] = -A[i, c]
        ub_out[row + i] = max(ub[i], 0.0)
        ub_out[row + m + i] = max(-lb[i], 0.0)
    return True
