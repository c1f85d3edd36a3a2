"""Braking cones: one block of rows per sensor from its range reading."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from safefly.constraints.cone import MAX_HALF_ANGLE, PyramidGrid, sensor_frame
from safefly.constraints.readings import SensorReadings
from safefly.constraints.rows import RowBlock
from safefly.errors import ConfigError
from safefly.radar.scan import SensorSpec


class BrakingCone:
    """``u·v ≤ v_stop(d)`` for every direction ``u`` in each sensor's widened pyramid.

    Parameters
    ----------
    sensors : sequence of SensorSpec
        The array geometry (n sensors).
    radius : float
        Body radius [m]; cones are widened by ``asin(radius / d)``.
    n_az, n_el : int
        Grid corners per sensor along its two half-angles (≥ 2 each); rows per sensor
        ``n_az·n_el``. Vertical (up/down) sensors use ``max(half_width, half_height)``
        on both axes.
    """

    kind = "braking"

    def __init__(self, sensors: Sequence[SensorSpec], radius: float, n_az: int, n_el: int) -> None:
        if n_az < 2 or n_el < 2:
            raise ConfigError(f"cone_samples must be at least (2, 2), got ({n_az}, {n_el})")
        self.n_az, self.n_el = int(n_az), int(n_el)
        self.radius = float(radius)
        self.n = len(sensors)
        self.grid = PyramidGrid(self.n_az, self.n_el)
        self.k = self.grid.k
        self.frames = np.stack([sensor_frame(s.boresight) for s in sensors])
        vertical = np.array([abs(self.frames[i, 2, 0]) >= 0.9 for i in range(self.n)])
        hw = np.array([s.half_width for s in sensors], dtype=float)
        hh = np.array([s.half_height for s in sensors], dtype=float)
        wide = np.maximum(hw, hh)
        self.half_a = np.where(vertical, wide, hw)
        self.half_b = np.where(vertical, wide, hh)
        self.sensor_index = np.repeat(np.arange(self.n), self.k)
        self._lb = np.full(self.m, -np.inf)
        self._lb.flags.writeable = False

    @property
    def m(self) -> int:
        """Number of rows (constant): ``n·n_az·n_el``."""
        return self.n * self.k

    def directions(
        self, widen_range: np.ndarray, rotation: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Corner directions (n, k, 3) and bound factors (n, k) per sensor.

        Parameters
        ----------
        widen_range : ndarray, shape (n,)
            Range used to widen each cone by ``asin(radius / d)`` [m].
        rotation : ndarray, shape (3, 3), optional
            Body-to-world rotation; directions are in the body frame without it.
        """
        ratio = np.minimum(self.radius / np.maximum(widen_range, 1e-12), 1.0)
        delta = np.arcsin(ratio)
        ta = np.tan(np.minimum(self.half_a + delta, MAX_HALF_ANGLE))
        tb = np.tan(np.minimum(self.half_b + delta, MAX_HALF_ANGLE))
        frames = self.frames if rotation is None else rotation @ self.frames
        return self.grid.directions(frames, ta, tb)

    def rows(self, readings: SensorReadings, rotation: np.ndarray) -> RowBlock:
        """Rows in the world frame.

        Parameters
        ----------
        readings : SensorReadings
            Per-sensor stopping speeds and ranges.
        rotation : ndarray, shape (3, 3)
            Body-to-world rotation of the scan.

        Returns
        -------
        RowBlock
            ``m`` rows; ``ub = v_stop·factor`` (``+inf`` for sensors with nothing in range).
        """
        dirs, factor = self.directions(readings.widen_range, rotation)
        ub = (readings.stop[:, None] * factor).reshape(-1)
        return RowBlock(self.kind, dirs.reshape(-1, 3), self._lb, ub, self.sensor_index)
