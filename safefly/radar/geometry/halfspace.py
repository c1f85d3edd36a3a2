"""Tank walls: range to half-spaces seen from inside, in closed form."""

from __future__ import annotations

import numpy as np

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
    m, s = len(n), len(cones.normals)
    v = (n @ cones.both.reshape(-1, 3).T).reshape(m, 2, s, 4)
    na, ne = v[:, 0], v[:, 1]  # n·a_j, n·e_k
    # Face j candidate u = (n - (n·a_j) a_j) / |...|: in the cone iff
    # n·a_i - (n·a_j)(a_j·a_i) <= 0 for every i.
    side = na[..., None, :] - na[..., :, None] * cones.gram  # (m, S, j, i)
    npp = 1.0 - na * na
    vals = np.empty((m, s, 9))
    vals[:, :, 0] = np.where(na.max(axis=2) <= CONE_TOL, 1.0, -np.inf)
    b_ok = (side.max(axis=3) <= CONE_TOL) & (npp > EPS)
    vals[:, :, 1:5] = np.where(b_ok, np.sqrt(np.maximum(npp, 0.0)), -np.inf)
    vals[:, :, 5:] = ne
    if with_points:
        k = np.argmax(vals, axis=2)
        ii, jj = np.indices((m, s), sparse=True)
        best = vals[ii, jj, k]
    else:
        best = vals.max(axis=2)
    hp = np.maximum(h, 0.0)[:, None]
    dist = np.where(best > EPS, hp / np.maximum(best, EPS), np.where(hp > 0.0, np.inf, 0.0))
    if not with_points:
        return dist, None
    # The minimising point: dist times the unit direction of the winning candidate.
    u = np.empty((m, s, 9, 3))
    u[:, :, 0] = n[:, None, :]
    u_face = n[:, None, None, :] - na[..., None] * cones.normals
    u[:, :, 1:5] = u_face / np.sqrt(np.maximum(npp, EPS))[..., None]
    u[:, :, 5:] = cones.edges
    pts = np.where(np.isfinite(dist)[..., None], dist[..., None] * u[ii, jj, k], 0.0)
    return dist, pts
