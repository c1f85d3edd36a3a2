"""Target rows (``targets`` mode): a small cone around each detection's bearing."""

from __future__ import annotations

import numpy as np

from safefly.braking_law import root
from safefly.constraints.cone import MAX_HALF_ANGLE
from safefly.constraints.rows import RowBlock
from safefly.jit import jit, kernel_array
from safefly.radar.scan import RadarScan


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
    return _point_rows(
        kernel_array(d),
        kernel_array(t),
        kernel_array(angle),
        float(radius),
        float(d_safe + radius),
        2.0 * a_brake,
        a_brake * t_delay,
        float(MAX_HALF_ANGLE),
    )


@jit
def _point_rows(
    d: np.ndarray,
    t: np.ndarray,
    angle: np.ndarray,
    radius: float,
    standoff: float,
    two_a: float,
    at: float,
    max_half: float,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`point_rows` compiled: per point the frame ``(e1, e2)`` ⟂ ``t`` (``e1`` from
    the vertical, or from ``x`` for a near-vertical ``t``), the four corners
    ``t + tan(α)·(±e1 ± e2)`` normalised, and ``v_stop(d)/sqrt(1 + 2·tan²α)``."""
    k = len(d)
    A = np.empty((4 * k, 3))
    ub = np.empty(4 * k)
    for i in range(k):
        tx, ty, tz = t[i, 0], t[i, 1], t[i, 2]
        if abs(tz) < 0.9:  # e1 = z × t
            ax, ay, az = -ty, tx, 0.0
        else:  # e1 = x × t
            ax, ay, az = 0.0, -tz, ty
        n = np.sqrt(ax * ax + ay * ay + az * az)
        ax, ay, az = ax / n, ay / n, az / n
        bx, by, bz = ty * az - tz * ay, tz * ax - tx * az, tx * ay - ty * ax  # e2 = t × e1
        ratio = radius / max(d[i], 1e-12)
        alpha = angle[i] + np.arcsin(min(max(ratio, 0.0), 1.0))
        ta = np.tan(min(alpha, max_half))
        room = d[i] - standoff
        stop = max(root(two_a * max(room, 0.0), at), 0.0)
        bound = stop * (1.0 / np.sqrt(1.0 + 2.0 * ta * ta))
        for c in range(4):
            s1 = 1.0 if c < 2 else -1.0
            s2 = 1.0 if c % 2 == 0 else -1.0
            cx = tx + ta * (s1 * ax + s2 * bx)
            cy = ty + ta * (s1 * ay + s2 * by)
            cz = tz + ta * (s1 * az + s2 * bz)
            cn = np.sqrt(cx * cx + cy * cy + cz * cz)
            A[4 * i + c, 0] = cx / cn
            A[4 * i + c, 1] = cy / cn
            A[4 * i + c, 2] = cz / cn
            ub[4 * i + c] = bound
    return A, ub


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
        A, ub = np.empty((self.m, 3)), np.empty(self.m)
        self.fill(scan, use, A, ub)
        return RowBlock(self.kind, A, np.full(self.m, -np.inf), ub, self.sensor_index)

    def fill(self, scan: RadarScan, use: np.ndarray, A_out: np.ndarray, ub_out: np.ndarray) -> None:
        """:meth:`rows` written into preallocated arrays (the per-tick hot path).

        ``A_out`` (m, 3) receives the unit row directions (unused slots ``[1, 0, 0]``),
        ``ub_out`` (m,) their bounds [m/s] (unused slots ``+inf``).
        """
        A_out[:] = (1.0, 0.0, 0.0)
        ub_out[:] = np.inf
        picked: list[np.ndarray] = []
        slots: list[int] = []
        for i in np.flatnonzero(use).tolist():
            tg = np.asarray(scan.targets[i], dtype=float)
            if len(tg) > 1:
                tg = tg[np.argsort(tg[:, 0])[: self.slots]]
            picked.append(tg)
            slots.extend(range(i * self.slots, i * self.slots + len(tg)))
        if picked:
            tg = np.concatenate(picked) if len(picked) > 1 else picked[0]
            t = tg[:, 1:] / np.linalg.norm(tg[:, 1:], axis=1, keepdims=True)
            t = t @ np.asarray(scan.rotation, dtype=float).T
            idx = (4 * np.asarray(slots)[:, None] + np.arange(4)[None, :]).ravel()
            A_out[idx], ub_out[idx] = point_rows(
                tg[:, 0],
                t,
                np.full(len(tg), self.angle_noise),
                self.radius,
                self.d_safe,
                self.a_brake,
                self.t_delay,
            )
