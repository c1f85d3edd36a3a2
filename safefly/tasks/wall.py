"""Keep a set clearance to the wall on one side (range mode)."""

from __future__ import annotations

import numpy as np

from safefly.defaults import RADIUS
from safefly.errors import ConfigError
from safefly.radar.scan import RadarScan
from safefly.state import VehicleState
from safefly.tasks.base import TaskRow

SIDE_CONE = np.radians(45.0)
"""Targets within this angle of the side direction count for the wall distance [rad]."""
_SIDES = {"left": np.array([0.0, 1.0, 0.0]), "right": np.array([0.0, -1.0, 0.0])}
for _n in _SIDES.values():
    _n.flags.writeable = False  # shared constants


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
        self,
        side: str,
        distance: float,
        gain: float = 0.8,
        v_max: float = 1.0,
        radius: float = RADIUS,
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
        self._on_side: tuple[object, np.ndarray] = ((), np.zeros(0, dtype=int))

    def _sensors_on_side(self, scan: RadarScan) -> np.ndarray:
        """Horizontal sensors whose width holds the side direction (kept per sensor set:
        a tuple of SensorSpecs cannot change in place)."""
        known, idx = self._on_side
        if known is scan.sensors and type(known) is tuple:
            return idx
        side_az = np.arctan2(self._side_body[1], self._side_body[0])
        found = []
        for i, s in enumerate(scan.sensors):
            b = np.asarray(s.boresight, dtype=float)
            if abs(b[2]) >= 0.9:
                continue
            err = np.angle(np.exp(1j * (np.arctan2(b[1], b[0]) - side_az)))
            if abs(err) <= s.half_width + 1e-6:
                found.append(i)
        idx = np.asarray(found, dtype=int)
        self._on_side = (scan.sensors, idx)
        return idx

    def _target_distance(self, scan: RadarScan) -> float | None:
        """Smallest distance [m] (centre to surface) measured *along the side direction*.

        ``targets`` mode: each detection ``[r, u]`` of a horizontal, healthy sensor whose
        bearing is within :data:`SIDE_CONE` of the side contributes ``r·(u·side)``. Unlike
        a sector's range this ignores the wall behind or ahead (a sector that contains
        the side direction also sees those at its other edge). None without such a target.
        """
        if not scan.targets:
            return None
        best = np.inf
        cos_max = float(np.cos(SIDE_CONE))
        for s, tg, ok in zip(scan.sensors, scan.targets, scan.healthy, strict=False):
            if not ok or abs(float(s.boresight[2])) >= 0.9 or len(tg) == 0:
                continue
            tg = np.asarray(tg, dtype=float)
            c = tg[:, 1:4] @ self._side_body
            sel = c >= cos_max
            if np.any(sel):
                best = min(best, float(np.min(tg[sel, 0] * c[sel])))
        return best if np.isfinite(best) else None

    def clearance(self, scan: RadarScan | None) -> float | None:
        """Measured clearance ``d`` to the followed wall [m] (range minus body radius).

        None without a usable reading on that side (or in ``boolean`` mode).
        """
        if scan is None or scan.mode == "boolean":
            return None
        d_side = self._target_distance(scan) if scan.mode == "targets" else None
        if d_side is not None:
            return d_side - self.radius
        idx = self._sensors_on_side(scan)
        if idx.size == 0:
            return None
        ok = np.asarray(scan.healthy, dtype=bool)[idx]
        r = np.asarray(scan.ranges, dtype=float)[idx][ok]
        r = r[np.isfinite(r)]
        if r.size == 0:
            return None
        return float(r.min()) - self.radius

    def normal(self, scan: RadarScan) -> np.ndarray | None:
        """Unit horizontal world direction towards the followed side, shape (3,) [-].

        None when the body's side axis is (nearly) vertical.
        """
        n = np.asarray(scan.rotation, dtype=float) @ self._side_body
        n[2] = 0.0
        norm = float(np.linalg.norm(n))
        if norm < 1e-6:
            return None
        return n / norm

    def rate(self, d: float, distance: float | None = None) -> float:
        """``sat(k·(d − d*))`` [m/s] for a clearance ``d`` [m] (``d*`` overridable)."""
        ref = self.distance if distance is None else distance
        return max(-self.v_max, min(self.v_max, self.gain * (float(d) - ref)))

    def row(self, scan: RadarScan | None, state: VehicleState | None) -> TaskRow | None:
        """Row ``n·v = sat(k·(d − d*))`` from the scan; None without a usable range."""
        d = self.clearance(scan)
        if d is None or scan is None:
            return None
        n = self.normal(scan)
        if n is None:
            return None
        return TaskRow(self.name, n, self.rate(d))
