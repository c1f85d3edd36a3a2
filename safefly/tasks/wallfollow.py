"""Wall-following as a stack of prioritised rows that can pass an object in its lane.

Rows (levels below safety, solved in this order, the pilot objective last):

0. **band**: ``k(d − d_hi) ≤ n·v ≤ k(d − d_lo)`` keeps the wall clearance ``d`` inside
   ``[d_lo, d_hi]``. Normally ``[d* − b, d* + b]``; an object in the lane ahead (seen by
   bearing, ``targets`` radar) lifts ``d_lo`` to the clearance needed to pass it on the
   open side with ``d_safe`` plus a margin, as long as that detour is at most
   ``max_detour`` (a larger one means a wall across the lane: stop there instead).
1. **progress**: ``t·v = t·v_pilot`` along the pilot's horizontal direction ``t``
   (made orthogonal to ``n``).
2. **distance**: ``n·v = k(d − d*)``, the exact set distance, now *below* progress.

Where nothing is near, ``t ⟂ n`` so rows 1 and 2 are both met exactly (same wall
distance as a single wall task); near an object the band and the braking rows decide
and the set distance yields, so the drone never pins itself in front of the object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.defaults import D_SAFE, RADIUS
from safefly.errors import InputError
from safefly.radar.scan import RadarScan
from safefly.state import VehicleState
from safefly.tasks.base import TaskRow
from safefly.tasks.wall import WallDistance
from safefly.validation import check_numbers

WALL_CONE = np.radians(10.0)
"""Detections within this angle of the side direction may be the followed wall [rad]."""


@dataclass(frozen=True)
class LaneConfig:
    """Parameters of the lane check of :class:`WallFollow`.

    Attributes
    ----------
    d_safe : float
        Clearance the filter keeps [m].
    band : float
        Half-width ``b`` of the wall-distance band where nothing is in the lane [m].
    margin : float
        Extra clearance planned beyond ``d_safe`` when passing an object [m].
    max_detour : float
        Largest lift of the band's lower edge above ``d*`` [m]; an object needing more
        is treated as a wall across the lane.
    lookahead : float
        Detections up to this far ahead (along the track) count [m].
    behind : float
        ... and down to this far behind (so the detour holds while alongside) [m].
    """

    d_safe: float = D_SAFE
    band: float = 0.5
    margin: float = 0.1
    max_detour: float = 1.9
    lookahead: float = 4.0
    behind: float = 0.3

    def __post_init__(self) -> None:
        names = ("d_safe", "band", "margin", "max_detour", "lookahead", "behind")
        check_numbers(self, "LaneConfig", nonneg=names)


class WallFollow:
    """Wall-follow task: band (level 0), progress (level 1), exact distance (level 2).

    Parameters
    ----------
    side : {"left", "right"}
        Side of the heading to follow.
    distance : float
        Set clearance ``d*`` [m].
    gain : float
        Gain ``k`` of the distance and band rows [1/s].
    v_max : float
        Saturation of the lateral rates [m/s].
    radius : float
        Body radius [m].
    lane : LaneConfig, optional
        Lane check parameters.

    Raises
    ------
    ConfigError
        Bad side, distance, gain or lane parameters.
    """

    def __init__(
        self,
        side: str,
        distance: float,
        gain: float = 0.8,
        v_max: float = 1.0,
        radius: float = RADIUS,
        lane: LaneConfig | None = None,
    ) -> None:
        self.wall = WallDistance(side, distance, gain, v_max, radius)
        self.lane = lane if lane is not None else LaneConfig()
        self.side, self.distance, self.radius = side, float(distance), float(radius)
        self.name = f"wall_follow_{side}"
        self.velocity = np.zeros(3)

    def command(self, v_pilot: np.ndarray) -> WallFollow:
        """Set this tick's pilot velocity (world, shape (3,) [m/s]); returns self.

        Raises
        ------
        InputError
            Not a finite (3,) vector.
        """
        v = np.asarray(v_pilot, dtype=float)
        if v.shape != (3,) or not np.isfinite(v).all():
            raise InputError(f"wall-follow pilot velocity must be finite, shape (3,), got {v}")
        self.velocity = v.copy()
        return self

    def lane_lower(
        self, scan: RadarScan, d: float, n: np.ndarray, t: np.ndarray, table: np.ndarray
    ) -> float:
        """Lower edge ``d_lo`` of the band [m] for clearance ``d`` and directions ``n``, ``t``.

        ``table`` is :func:`horizontal_targets` of ``scan``. Each detection
        ``p = r·R·u`` (relative, world) has along-track position ``h = t·p`` and lateral
        position from the wall ``a = d + radius − n·p`` (body centre at ``d + radius``).
        If a detection with ``h`` in ``[−behind, lookahead]`` lies in the lane
        (``0.3 < a < d* + 2·radius + d_safe``: it would be closer than ``d_safe`` when
        passed at ``d*``), the drone must pass the outermost such window point:
        ``d_lo = max(a) + d_safe + margin``. Returns ``d* − band`` when the lane is clear
        or that detour exceeds ``max_detour``.
        """
        lc = self.lane
        base = self.distance - lc.band
        if not len(table):
            return base
        R = np.asarray(scan.rotation, dtype=float)
        p = (table[:, 1:4] * table[:, :1]) @ R.T
        h = p @ t
        a = d + self.radius - p @ n
        win = (h >= -lc.behind) & (h <= lc.lookahead) & (a > 0.3)
        if not win.any():
            return base
        lane_edge = self.distance + 2.0 * self.radius + lc.d_safe
        if not (a[win] < lane_edge).any():
            return base
        need = float(a[win].max()) + lc.d_safe + lc.margin
        if need - self.distance > lc.max_detour:
            return base
        return max(base, need)

    def wall_clearance(
        self, scan: RadarScan | None, table: np.ndarray | None = None
    ) -> float | None:
        """Clearance to the followed wall itself [m].

        ``targets`` mode: the *farthest* detection within :data:`WALL_CONE` of the side
        direction, ``r·(u·side) − radius`` (an object between the drone and the wall,
        e.g. a beam or a passed valve, is nearer along the same bearing and is handled
        by the lane check instead); ``table`` is :func:`horizontal_targets` of ``scan``
        when the caller has it. Otherwise (or without such a detection) the
        :class:`~safefly.tasks.wall.WallDistance` reading.
        """
        if scan is not None and scan.mode == "targets":
            if table is None:
                table = horizontal_targets(scan)
            c = table[:, 1:4] @ self.wall._side_body
            sel = c >= math.cos(WALL_CONE)
            if sel.any():
                return float((table[sel, 0] * c[sel]).max()) - self.radius
        return self.wall.clearance(scan)

    def rows(self, scan: RadarScan | None, state: VehicleState | None) -> list[TaskRow]:
        """This tick's rows (empty without a usable wall reading)."""
        table = horizontal_targets(scan) if scan is not None else _NO_TARGETS
        d = self.wall_clearance(scan, table)
        if d is None or scan is None:
            return []
        n = self.wall.normal(scan)
        if n is None:
            return []
        t = self.velocity - (self.velocity @ n) * n
        t[2] = 0.0
        speed = float(np.linalg.norm(t))
        out: list[TaskRow] = []
        if speed > 1e-6:
            t = t / speed
            lo = self.lane_lower(scan, d, n, t, table)
        else:
            lo = self.distance - self.lane.band
        # lifted for a detour: a narrow band, so progress cannot drift the drone further out
        hi = self.distance + self.lane.band if lo <= self.distance else lo + self.lane.margin
        r_hi, r_lo = self.wall.rate(d, lo), self.wall.rate(d, hi)  # upper / lower rate
        out.append(TaskRow(f"{self.name}:band", n, r_hi, 0, lower=r_lo, upper=r_hi))
        if speed > 1e-6:
            out.append(TaskRow(f"{self.name}:progress", t, speed, 1))
        out.append(TaskRow(f"{self.name}:distance", n, self.wall.rate(d), 2))
        return out

    def row(self, scan: RadarScan | None, state: VehicleState | None) -> TaskRow | None:
        """The exact-distance row alone (single-row protocol; prefer :meth:`rows`)."""
        return self.wall.row(scan, state)


_NO_TARGETS = np.zeros((0, 4))
_NO_TARGETS.flags.writeable = False


def horizontal_targets(scan: RadarScan) -> np.ndarray:
    """The detections ``[r, ux, uy, uz]`` (body frame) of the scan's healthy horizontal
    sensors (boresight ``|z| < 0.9``), one table, shape (k, 4); empty outside ``targets``
    mode."""
    if scan.mode != "targets" or not scan.targets:
        return _NO_TARGETS
    blocks = [
        tg
        for s, tg, ok in zip(scan.sensors, scan.targets, scan.healthy, strict=False)
        if ok and len(tg) and abs(float(s.boresight[2])) < 0.9
    ]
    if not blocks:
        return _NO_TARGETS
    return np.asarray(np.concatenate(blocks) if len(blocks) > 1 else blocks[0], dtype=float)
