"""Target rows (``targets`` mode): a small cone around each detection's bearing."""

from __future__ import annotations

import numpy as np

from safefly.braking_law import BrakingLaw
from safefly.constraints.cone import MAX_HALF_ANGLE
from safefly.constraints.rows import RowBlock
from safefly.radar.scan import RadarScan

_SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (k, 3) arrays (``np.cross``'s arithmetic, without its
    per-call overhead, which is most of the cost for a few rows)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


def point_rows(
    d: np.ndarray,
    t: np.ndarray,
    angle: np.ndarray,
    radius: float,
    d_safe: float,
    a_brake: float,
    t_delay: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``u·v ≤ v_stop(d)`` over a cone around each point's direction.

    Parameters
    ----------
    d : ndarray, shape (k,)
        Distances to the points [m].
    t : ndarray, shape (k, 3)
        Unit directions to them (world frame).
    angle : ndarray, shape (k,)
        Angular uncertainty of each direction [rad]; the cone's half-angle is
        ``angle + asin(radius / d)`` (capped at :data:`MAX_HALF_ANGLE`).
    radius, d_safe, a_brake, t_delay : float
        Body radius [m], clearance [m], deceleration [m/s²], delay [s].

    Returns
    -------
    A : ndarray, shape (4k, 3)
        The cone's four corner directions per point (a square pyramid).
    ub : ndarray, shape (4k,)
        ``v_stop(d)`` with the margin of :mod:`safefly.constraints.cone` (one cell, so
        ``h = 1``: the corner rows are divided by ``|w|``) [m/s].
    """
    helper = np.where(np.abs(t[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    e1 = _cross(helper, t)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = _cross(t, e1)
    alpha = angle + np.arcsin(np.clip(radius / np.maximum(d, 1e-12), 0, 1))
    ta = np.tan(np.minimum(alpha, MAX_HALF_ANGLE))
    corners = t[:, None, :] + ta[:, None, None] * (
        _SIGNS[None, :, 0:1] * e1[:, None, :] + _SIGNS[None, :, 1:2] * e2[:, None, :]
    )
    corners /= np.linalg.norm(corners, axis=2, keepdims=True)
    factor = 1.0 / np.sqrt(1.0 + 2.0 * ta**2)
    stop = BrakingLaw.shared(d_safe, radius, a_brake, t_delay).speed(d)
    return corners.reshape(-1, 3), np.repeat(stop * factor, 4)


class TargetCones:
    """For each detection at range ``d`` and bearing ``t``: ``u·v ≤ v_stop(d)`` over a cone.

    The cone around ``t`` has half-angle ``angle_noise + asin(radius/d)`` and is sampled by
    its four corners (a square pyramid, one cell containing the bearing, so ``h = 1``), with
    the margin of :mod:`safefly.constraints.cone`: rows ``u_k·v ≤ v_stop / |w_k|``.

    Parameters
    ----------
    n_sensors : int
        Number of sensors.
    max_targets : int
        Target slots per sensor (the closest ones are used).
    angle_noise : float
        Angular uncertainty of a bearing [rad].
    radius, d_safe, a_brake, t_delay : float
        Body radius [m], clearance [m], deceleration [m/s²], delay [s].
    """

    kind = "target"

    def __init__(
        self,
        n_sensors: int,
        max_targets: int,
        angle_noise: float,
        radius: float,
        d_safe: float,
        a_brake: float,
        t_delay: float,
    ) -> None:
        self.n = int(n_sensors)
        self.slots = int(max_targets)
        self.angle_noise = float(angle_noise)
        self.radius, self.d_safe = float(radius), float(d_safe)
        self.a_brake, self.t_delay = float(a_brake), float(t_delay)
        self.sensor_index = np.repeat(np.arange(self.n), 4 * self.slots)

    @property
    def m(self) -> int:
        """Number of rows (constant): ``4·n·max_targets``."""
        return 4 * self.n * self.slots

    def rows(self, scan: RadarScan, use: np.ndarray) -> RowBlock:
        """Rows in the world frame for sensors with ``use[i]`` True (others ``+inf``)."""
        A = np.zeros((self.m, 3))
        A[:, 0] = 1.0
        ub = np.full(self.m, np.inf)
        picked: list[np.ndarray] = []
        slots: list[int] = []
        for i in np.flatnonzero(use):
            tg = np.asarray(scan.targets[i], dtype=float)
            tg = tg[np.argsort(tg[:, 0])[: self.slots]]
            picked.append(tg)
            slots.extend(range(i * self.slots, i * self.slots + len(tg)))
        if picked:
            tg = np.concatenate(picked)
            t = tg[:, 1:] / np.linalg.norm(tg[:, 1:], axis=1, keepdims=True)
            t = t @ np.asarray(scan.rotation, dtype=float).T
            idx = (4 * np.asarray(slots)[:, None] + np.arange(4)[None, :]).ravel()
            A[idx], ub[idx] = point_rows(
                tg[:, 0],
                t,
                np.full(len(tg), self.angle_noise),
                self.radius,
                self.d_safe,
                self.a_brake,
                self.t_delay,
            )
        return RowBlock(self.kind, A, np.full(self.m, -np.inf), ub, self.sensor_index)
