"""Tank walls: range to half-spaces seen from inside, in closed form (one compiled kernel)."""

from __future__ import annotations

import math

import numpy as np

from safefly.jit import jit
from safefly.radar.geometry.cones import Pyramids
from safefly.radar.geometry.pairs import CONE_TOL, EPS


def halfspace_ranges(
    n: np.ndarray, h: np.ndarray, cones: Pyramids, *, with_points: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Range to half-spaces ``{x : n·x >= h}`` (walls seen from inside), in closed form.

    The range is ``h / max(n·u)`` over unit directions ``u`` in the cone, and that
    maximum (``‖Π_C(n)‖``) is attained at ``u = n`` if ``n`` is in the cone, at the
    normalised projection of ``n`` onto a face plane if that lies in the cone, or
    on an edge ray: every candidate is checked at once for all planes and sensors.

    Parameters
    ----------
    n : ndarray, shape (m, 3)
        Unit normals pointing into the obstacle.
    h : ndarray, shape (m,)
        Distance from the apex to each plane [m] (``<= 0``: apex inside, range 0).
    cones : Pyramids
        Sensor cones in the same frame.
    with_points : bool
        Also return the minimising points (else ``None``).

    Returns
    -------
    dist : ndarray, shape (m, S)
    points : ndarray, shape (m, S, 3), or None
    """
    dist, points = halfspace_kernel(n, h, cones.normals, cones.edges, cones.gram)
    return dist, (points if with_points else None)


@jit
def halfspace_kernel(
    n: np.ndarray, h: np.ndarray, normals: np.ndarray, edges: np.ndarray, gram: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`halfspace_ranges` on arrays: ``normals``, ``edges`` (S, 4, 3), ``gram`` (S, 4, 4).

    Per (half-space, sensor) pair the nine candidate values ``n·u`` (``u = n``,
    the four face projections, the four edge rays; ``-inf`` where a candidate is
    not in the cone) and the first largest wins. Returns the distances (m, S) and
    the points (m, S, 3) [m].
    """
    m, s = len(n), len(normals)
    dist = np.empty((m, s))
    pts = np.zeros((m, s, 3))
    na = np.empty(4)  # n·a_j
    npp = np.empty(4)  # |n - (n·a_j) a_j|²
    for i in range(m):
        nx, ny, nz = n[i, 0], n[i, 1], n[i, 2]
        hp = max(h[i], 0.0)
        for k in range(s):
            for j in range(4):
                na[j] = nx * normals[k, j, 0] + ny * normals[k, j, 1] + nz * normals[k, j, 2]
                npp[j] = 1.0 - na[j] * na[j]
            best = 1.0 if max(na[0], na[1], na[2], na[3]) <= CONE_TOL else -math.inf
            win = 0
            # Face j candidate u = (n - (n·a_j) a_j) / |...|: in the cone iff
            # n·a_i - (n·a_j)(a_j·a_i) <= 0 for every i.
            for j in range(4):
                side = -math.inf
                for c in range(4):
                    side = max(side, na[c] - na[j] * gram[k, j, c])
                if side <= CONE_TOL and npp[j] > EPS:
                    v = math.sqrt(max(npp[j], 0.0))
                    if v > best:
                        best, win = v, 1 + j
            for j in range(4):
                v = nx * edges[k, j, 0] + ny * edges[k, j, 1] + nz * edges[k, j, 2]
                if v > best:
                    best, win = v, 5 + j
            if best > EPS:
                d = hp / max(best, EPS)
            else:
                d = math.inf if hp > 0.0 else 0.0
            dist[i, k] = d
            if not math.isfinite(d):
                continue
            # The minimising point: d times the unit direction of the winning candidate.
            if win == 0:
                ux, uy, uz = nx, ny, nz
            elif win < 5:
                j = win - 1
                scale = math.sqrt(max(npp[j], EPS))
                ux = (nx - na[j] * normals[k, j, 0]) / scale
                uy = (ny - na[j] * normals[k, j, 1]) / scale
                uz = (nz - na[j] * normals[k, j, 2]) / scale
            else:
                ux, uy, uz = edges[k, win - 5, 0], edges[k, win - 5, 1], edges[k, win - 5, 2]
            pts[i, k, 0], pts[i, k, 1], pts[i, k, 2] = d * ux, d * uy, d * uz
    return dist, pts
