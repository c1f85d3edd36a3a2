"""Sampling of a sensor's pyramid into row directions with a provable margin.

A sensor's field of view is the pyramid ``K = {x·w : x ≥ 0, w = (1, y, z)}`` in the sensor
frame (x = boresight) with ``|y| ≤ tan a``, ``|z| ≤ tan b``. The exact braking constraint
is "``u·v ≤ s`` for every unit ``u ∈ K``". It is sampled on a grid of corners ``w_j`` in
the ``x = 1`` plane, cut into rectangular cells.

Margin (why the sampled polytope lies inside the exact set): take any unit ``u ∈ K``;
``u = w/|w|`` with ``w`` in some cell ``C``, so ``w = Σ μ_j w_j`` (``μ ≥ 0``, ``Σ μ = 1``)
over the cell's corners. Let ``h_C = min_{w∈C} |w|`` (≥ 1; the distance from the apex to
the cell). If every corner row holds as ``w_j·v ≤ s·h_C``, then
``u·v = Σ μ_j (w_j·v)/|w| ≤ s·h_C/|w| ≤ s``. A corner belongs to up to four cells, so its
row, written with the unit direction ``u_j = w_j/|w_j|``, is
``u_j·v ≤ s · min_{C∋j} h_C / |w_j|``: the factor is 1 at the boresight (a wall straight
ahead allows exactly ``v_stop``) and shrinks towards the pyramid's edges.

Redundant corners (why fewer rows give the same set): in unnormalised form corner ``j``'s
row is ``w_j·v ≤ s·H_j`` with ``H_j = min_{C∋j} h_C = sqrt(1 + (tan a·Δy_j)² +
(tan b·Δz_j)²)``, where ``Δy_j``, ``Δz_j`` are the per-axis distances of :func:`unit_grid`.
If along one axis corner ``j`` lies between its two neighbours and both neighbours have a
distance ``Δ`` no larger than its own, then ``w_j`` is a convex combination of the
neighbours' ``w`` and ``H_j`` is at least the same combination of their ``H``, so the row is
implied by theirs for every ``s ≥ 0``, every widening and every rotation. Such corners are
dropped (:attr:`PyramidGrid.essential`); no two neighbours along an axis are dropped, so
every dropped row is implied by kept ones. For the default ``5 × 3`` grid this removes the
boresight column and the middle elevation row: 8 of 15 rows remain, same polytope.
"""

from __future__ import annotations

import numpy as np

#: Widened half-angles are capped here [rad] (only reached when the body already
#: touches the obstacle, where the stopping speed is 0 and the margin is irrelevant).
MAX_HALF_ANGLE = np.deg2rad(85.0)


def sensor_frame(boresight: np.ndarray) -> np.ndarray:
    """Body-frame axes of a sensor as columns ``[x_s, y_s, z_s]``, shape (3, 3).

    ``x_s`` is the boresight; for a horizontal-ish boresight ``y_s`` is horizontal
    (``ẑ × x_s``); for a vertical boresight ``y_s`` is the body y axis.
    """
    b = np.asarray(boresight, dtype=float)
    b = b / np.linalg.norm(b)
    if abs(b[2]) < 0.9:
        y = np.cross(np.array([0.0, 0.0, 1.0]), b)
    else:
        y = np.array([0.0, 1.0, 0.0]) - b * b[1]
    y = y / np.linalg.norm(y)
    z = np.cross(b, y)
    return np.column_stack([b, y, z])


def unit_grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Corner coordinates ``g`` (n,) in ``[-1, 1]`` and ``gmin`` (n,): for each corner the
    smallest distance to 0 of its adjacent grid intervals."""
    g = np.linspace(-1.0, 1.0, n)
    lo, hi = g[:-1], g[1:]
    dist = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(np.abs(lo), np.abs(hi)))
    left = np.concatenate([[np.inf], dist])
    right = np.concatenate([dist, [np.inf]])
    return g, np.minimum(left, right)


def redundant_1d(g: np.ndarray, gmin: np.ndarray) -> np.ndarray:
    """Corners of a 1-D grid whose rows are implied by their two neighbours, shape (n,) bool.

    Interior corner ``i`` is redundant when ``gmin[i±1] <= gmin[i]`` and its left neighbour
    was not already dropped (so both neighbours of a dropped corner are kept).
    """
    n = len(g)
    red = np.zeros(n, dtype=bool)
    for i in range(1, n - 1):
        if gmin[i - 1] <= gmin[i] and gmin[i + 1] <= gmin[i] and not red[i - 1]:
            red[i] = True
    return red


class PyramidGrid:
    """Corner grid of an ``n_az × n_el`` sampling (az-major ravel), see module notes.

    Parameters
    ----------
    n_az, n_el : int
        Corners along the sensor's y (azimuth) and z (elevation) axes, ≥ 2.

    Attributes
    ----------
    k : int
        Number of corners ``n_az·n_el``.
    gy, gz : ndarray, shape (k,)
        Corner coordinates in ``[-1, 1]`` (scaled by the half-angle tangents).
    ay, az : ndarray, shape (k,)
        Per-axis distance of the nearest adjacent cell to the boresight (``Δ`` above).
    essential : ndarray of bool, shape (k,)
        Corners whose rows are not implied by the others'.
    """

    def __init__(self, n_az: int, n_el: int) -> None:
        gy, ay = unit_grid(n_az)
        gz, az = unit_grid(n_el)
        self.k = n_az * n_el
        self.gy = np.repeat(gy, n_el)
        self.gz = np.tile(gz, n_az)
        self.ay = np.repeat(ay, n_el)
        self.az = np.tile(az, n_az)
        red = np.repeat(redundant_1d(gy, ay), n_el) | np.tile(redundant_1d(gz, az), n_az)
        #: Corners whose rows are not implied by others (see module notes), shape (k,) bool.
        self.essential = ~red

    def directions(
        self, frames: np.ndarray, tan_a: np.ndarray, tan_b: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Unit corner directions and their bound factors.

        Parameters
        ----------
        frames : ndarray, shape (n, 3, 3)
            Sensor axes (columns) in the frame the directions are wanted in (body axes
            from :func:`sensor_frame`, or ``R @ F`` for world directions).
        tan_a, tan_b : ndarray, shape (n,)
            Tangents of the (widened) half-angles about the sensor's z and y axes.

        Returns
        -------
        dirs : ndarray, shape (n, k, 3)
            Unit corner directions ``u_j`` in the frame of ``frames``.
        factor : ndarray, shape (n, k)
            ``min_{C∋j} h_C / |w_j|`` in (0, 1]: row ``j`` is ``u_j·v ≤ s·factor_j``.
        """
        y = tan_a[:, None] * self.gy
        z = tan_b[:, None] * self.gz
        inv = 1.0 / np.sqrt(1.0 + y * y + z * z)
        ha = tan_a[:, None] * self.ay
        hb = tan_b[:, None] * self.az
        h = np.sqrt(1.0 + ha * ha + hb * hb)
        w = np.stack([inv, y * inv, z * inv], axis=2)
        dirs = w @ frames.transpose(0, 2, 1)
        return dirs, h * inv
