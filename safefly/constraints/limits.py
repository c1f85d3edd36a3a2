"""Box limits on the velocity: the speed box (hard) and reachable velocities (soft)."""

from __future__ import annotations

import numpy as np

from safefly.constraints.rows import RowBlock

_NO_SENSOR = np.full(3, -1)


class SpeedBox:
    """``|v_i| ≤ v_max`` for each world axis (hard).

    Parameters
    ----------
    v_max : float
        Speed limit per axis [m/s] (thesis: 3 m/s).
    """

    kind = "speed"
    m = 3

    def __init__(self, v_max: float) -> None:
        self.v_max = float(v_max)

    def rows(self) -> RowBlock:
        """Three identity rows with bounds ``±v_max``."""
        return RowBlock(
            self.kind, np.eye(3), np.full(3, -self.v_max), np.full(3, self.v_max), _NO_SENSOR
        )


class ReachableVelocity:
    """``|v − v_now| ≤ a_max·Δt`` per axis (thesis eq. 4.27), soft (paid for with slack).

    Parameters
    ----------
    a_max : float
        Acceleration the vehicle can reach in one tick [m/s²].
    dt : float
        Control period Δt [s].
    """

    kind = "reachable"
    m = 3

    def __init__(self, a_max: float, dt: float) -> None:
        self.reach = float(a_max) * float(dt)

    def rows(self, v_now: np.ndarray | None) -> RowBlock:
        """Identity rows around ``v_now`` (3,) [m/s]; bounds ``±inf`` when ``v_now`` is None."""
        if v_now is None:
            lb, ub = np.full(3, -np.inf), np.full(3, np.inf)
        else:
            lb, ub = v_now - self.reach, v_now + self.reach
        return RowBlock(self.kind, np.eye(3), lb, ub, _NO_SENSOR, soft=True)
