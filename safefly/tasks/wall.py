"""Keep a set clearance to the wall on one side (range mode)."""

from __future__ import annotations

import numpy as np

from safefly.errors import ConfigError
from safefly.model.state import VehicleState
from safefly.radar.scan import RadarScan
from safefly.tasks.base import TaskRow

_SIDES = {"left": np.array([0.0, 1.0, 0.0]), "right": np.array([0.0, -1.0, 0.0])}


class WallDistance:
    """Wall-distance task ``n·v = k·(d − d*)``.

    ``n`` is the horizontal world direction of the requested side of the heading (body
    ``+y`` = left, ``−y`` = right) and ``d`` the smallest range reported by the horizontal
    sensors whose azimuth interval contains that side. The rate is saturated at
    ``±v_max``. Inactive (None) when no such sensor reports a finite range.

    Parameters
    ----------
    side : {"left", "right"}
        Side of the heading to follow.
    distance : float
        Clearance ``d*`` to keep, measured like the radar range minus the body radius [m].
    gain : float
        Proportional gain ``k`` [1/s].
    v_max : float
        Saturation of the commanded rate [m/s].
    radius : float
        Body radius [m] (the radar measures from the centre).
    """

    def __init__(
        self, side: str, distance: float, gain: float = 0.8, v_max: float = 1.0, radius: float = 0.3
    ) -> None:
        if side not in _SIDES:
            raise ConfigError(f"wall side must be 'left' or 'right', got {side!r}")
        if not np.isfinite(distance) or distance <= 0:
            raise ConfigError(f"wall distance must be a positive number [m], got {distance!r}")
        if gain <= 0 or v_max <= 0:
            raise ConfigError(f"wall task gain and v_max must be > 0, got {gain}, {v_max}")
        self.side, self.distance = side, float(distance)
        self.gain, self.v_max, self.radius = float(gain), float(v_max), float(radius)
        self.name = f"wall_{side}"
        self._side_body = _SIDES[side]

    def _sensors_on_side(self, scan: RadarScan) -> np.ndarray:
        side_az = np.arctan2(self._side_body[1], self._side_body[0])
        idx = []
        for i, s in enumerate(scan.sensors):
            b = np.asarray(s.boresight, dtype=float)
            if abs(b[2]) >= 0.9:
                continue
            err = np.angle(np.exp(1j * (np.arctan2(b[1], b[0]) - side_az)))
            if abs(err) <= s.half_width + 1e-6:
                idx.append(i)
        return np.asarray(idx, dtype=int)

    def row(self, scan: RadarScan | None, state: VehicleState | None) -> TaskRow | None:
        """Row from the scan; None without a usable range on that side."""
        if scan is None or scan.mode == "boolean":
            return None
        idx = self._sensors_on_side(scan)
        if idx.size == 0:
            return None
        ok = np.asarray(scan.healthy, dtype=bool)[idx]
        r = np.asarray(scan.ranges, dtype=float)[idx][ok]
        r = r[np.isfinite(r)]
        if r.size == 0:
            return None
        d = float(r.min()) - self.radius
        n = np.asarray(scan.rotation, dtype=float) @ self._side_body
        n[2] = 0.0
        norm = float(np.linalg.norm(n))
        if norm < 1e-6:
            return None
        rate = float(np.clip(self.gain * (d - self.distance), -self.v_max, self.v_max))
        return TaskRow(self.name, n / norm, rate)
