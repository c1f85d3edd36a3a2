"""Axis-aligned boxes: support test, slab test along the edge rays, in-plane nearest point."""

from __future__ import annotations

import math

import numpy as np

from safefly.radar.geometry.cones import Pyramids
from safefly.radar.geometry.pairs import CONE_TOL, Point, clamp0, faces, no_hits, solve_pairs


def box_ranges(
    lo: np.ndarray,
    hi: np.ndarray,
    cones: Pyramids,
    max_range: float = np.inf,
    *,
    with_points: bool = True,
    bound: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Range to axis-aligned boxes ``[lo, hi]`` (apex-centred coordinates, shapes (m, 3)).

    ``max_range`` [m] only prunes: pairs that cannot see the box within it get
    ``inf``. ``with_points``, ``bound`` and the returns as in
    :func:`~safefly.radar.geometry.cylinder.cylinder_ranges`.
    """
    a = cones.normals
    a_pt = clamp0(lo, hi)
    a_norm = np.sqrt((a_pt * a_pt).sum(axis=1))
    side = faces(a_pt, a)
    # Support test on the box cut to the cube |x_i| <= max_range.
    lo_c, hi_c = np.maximum(lo, -max_range), np.minimum(hi, max_range)
    af = a.reshape(-1, 3)
    low_sup = np.minimum(lo_c[:, None, :] * af[None], hi_c[:, None, :] * af[None]).sum(axis=2)
    relevant = (low_sup.reshape(side.shape).max(axis=2) <= CONE_TOL * (1.0 + max_range)) & (
        np.all(lo_c <= hi_c, axis=1) & (a_norm <= max_range)
    )[:, None]
    if not relevant.any():
        return no_hits(relevant.shape, with_points)

    rows = np.concatenate([lo, hi], axis=1).tolist()

    def ray(i: int, e: list[float]) -> float:
        return _ray(rows[i], e)

    def in_plane(i: int, pa: list[float]) -> tuple[float, Point]:
        return _in_plane(pa, rows[i])

    return solve_pairs(relevant, a_pt, a_norm, side, cones, ray, in_plane, bound, with_points)


def _ray(bounds: list[float], e: list[float]) -> float:
    """Entry distance of the unit ray ``e`` into the box ``bounds = lo + hi`` (``inf``: miss).

    The slab test: the ray is inside slab ``c`` for ``t`` between ``lo_c/e_c`` and
    ``hi_c/e_c`` (everywhere or nowhere when ``e_c = 0``).
    """
    t_in, t_out = -math.inf, math.inf
    for c in range(3):
        lo, hi, ec = bounds[c], bounds[c + 3], e[c]
        if abs(ec) < 1e-12:
            if not (lo <= 0.0 <= hi):
                return math.inf
            continue
        s1, s2 = lo / ec, hi / ec
        if s1 > s2:
            s1, s2 = s2, s1
        t_in = max(t_in, s1)
        t_out = min(t_out, s2)
    if t_in <= t_out and t_out >= 0.0:
        return max(t_in, 0.0)
    return math.inf


def _in_plane(pa: list[float], bounds: list[float]) -> tuple[float, Point]:
    """Nearest point of ``box ∩ {x : pa·x = 0}`` to the origin, ``bounds = lo + hi``.

    It is the nearest over the six faces of the segments ``face ∩ plane``: the
    line where a face's plane meets ``pa·x = 0`` has foot point ``x0`` (nearest
    to the origin) and unit direction ``d``; the box's other two slabs cut it to
    ``[lam_lo, lam_hi]`` and the nearest point takes ``lam`` = 0 clamped to it.
    Returns the distance (``inf``: no intersection) and the point.
    """
    best, point = math.inf, (0.0, 0.0, 0.0)
    for f in range(6):
        axis = f % 3
        ak = pa[axis]
        denom = 1.0 - ak * ak
        if not denom > 1e-12:
            continue
        value = bounds[f]
        x0 = [value * ((1.0 if c == axis else 0.0) - ak * pa[c]) / denom for c in range(3)]
        if x0[0] * x0[0] + x0[1] * x0[1] + x0[2] * x0[2] >= best * best:
            continue  # the whole line is no nearer than the best face so far
        sq = math.sqrt(denom)
        if axis == 0:
            d = (0.0, -pa[2] / sq, pa[1] / sq)
        elif axis == 1:
            d = (pa[2] / sq, 0.0, -pa[0] / sq)
        else:
            d = (-pa[1] / sq, pa[0] / sq, 0.0)
        lam_lo, lam_hi = -math.inf, math.inf
        for c in range(3):
            lo_b, hi_b = bounds[c] - x0[c], bounds[c + 3] - x0[c]
            if abs(d[c]) < 1e-12:
                tol = 1e-9 * (1.0 + abs(x0[c]))
                if not (lo_b <= tol and hi_b >= -tol):
                    lam_lo = math.inf
                continue
            t1, t2 = lo_b / d[c], hi_b / d[c]
            lam_lo = max(lam_lo, min(t1, t2))
            lam_hi = min(lam_hi, max(t1, t2))
        if not lam_lo <= lam_hi:
            continue
        lam = min(max(lam_lo, 0.0), lam_hi)
        p = (x0[0] + lam * d[0], x0[1] + lam * d[1], x0[2] + lam * d[2])
        dist = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
        if dist < best:
            best, point = dist, p
    return best, point
