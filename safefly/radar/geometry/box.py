"""Axis-aligned boxes: support test, slab test along the edge rays, in-plane nearest point.

:func:`box_ranges` checks nothing and hands its arrays to one compiled kernel
(:func:`box_kernel`), which loops over the (box, sensor) pairs: nearest point,
support test, then :func:`~safefly.radar.geometry.pairs.solve_pairs` with this
module's scalar kernels :func:`_ray` and :func:`_in_plane`.
"""

from __future__ import annotations

import math

import numpy as np

from safefly.jit import jit
from safefly.radar.geometry.cones import Pyramids
from safefly.radar.geometry.pairs import CONE_TOL, kernel_ranges, pair_arrays, solve_pairs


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
    return kernel_ranges(box_kernel, (lo, hi), cones, max_range, with_points, bound)


@jit
def box_kernel(
    lo: np.ndarray,
    hi: np.ndarray,
    normals: np.ndarray,
    edges: np.ndarray,
    max_range: float,
    limit: np.ndarray,
    running: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`box_ranges`'s kernel (arguments as in :func:`~.pairs.kernel_ranges`)."""
    m, s = len(lo), len(normals)
    a_pt, a_norm, relevant = pair_arrays(m, s)
    rows = np.empty((m, 6))  # lo, hi: the layout _ray and _in_plane read
    lo_c, hi_c = np.empty(3), np.empty(3)
    tol = CONE_TOL * (1.0 + max_range)
    for i in range(m):
        inside = True
        for c in range(3):
            a_pt[i, c] = min(max(lo[i, c], 0.0), hi[i, c])
            rows[i, c], rows[i, c + 3] = lo[i, c], hi[i, c]
            # Support test on the box cut to the cube |x_c| <= max_range.
            lo_c[c], hi_c[c] = max(lo[i, c], -max_range), min(hi[i, c], max_range)
            inside = inside and lo_c[c] <= hi_c[c]
        a_norm[i] = math.sqrt(a_pt[i, 0] ** 2 + a_pt[i, 1] ** 2 + a_pt[i, 2] ** 2)
        if not (inside and a_norm[i] <= max_range):
            continue
        for k in range(s):
            low = -math.inf
            for j in range(4):
                sup = 0.0
                for c in range(3):
                    sup += min(lo_c[c] * normals[k, j, c], hi_c[c] * normals[k, j, c])
                low = max(low, sup)
            if low <= tol:
                relevant[i, k] = True
    return solve_pairs(
        relevant, a_pt, a_norm, normals, edges, rows, _ray, _in_plane, limit, running
    )


@jit
def _ray(bounds: np.ndarray, ex: float, ey: float, ez: float) -> float:
    """Entry distance of the unit ray ``e`` into the box ``bounds = lo + hi`` (``inf``: miss) [m].

    The slab test: the ray is inside slab ``c`` for ``t`` between ``lo_c/e_c`` and
    ``hi_c/e_c`` (everywhere or nowhere when ``e_c = 0``).
    """
    e = (ex, ey, ez)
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


@jit
def _in_plane(
    bounds: np.ndarray, pax: float, pay: float, paz: float
) -> tuple[float, tuple[float, float, float]]:
    """Nearest point of ``box ∩ {x : pa·x = 0}`` to the origin, ``bounds = lo + hi``.

    It is the nearest over the six faces of the segments ``face ∩ plane``: the
    line where a face's plane meets ``pa·x = 0`` has foot point ``x0`` (nearest
    to the origin) and unit direction ``d``; the box's other two slabs cut it to
    ``[lam_lo, lam_hi]`` and the nearest point takes ``lam`` = 0 clamped to it.
    Returns the distance (``inf``: no intersection) [m] and the point.
    """
    pa = (pax, pay, paz)
    best, point = math.inf, (0.0, 0.0, 0.0)
    for f in range(6):
        axis = f % 3
        ak = pa[axis]
        denom = 1.0 - ak * ak
        if not denom > 1e-12:
            continue
        value = bounds[f]
        x0 = (
            value * ((1.0 if axis == 0 else 0.0) - ak * pax) / denom,
            value * ((1.0 if axis == 1 else 0.0) - ak * pay) / denom,
            value * ((1.0 if axis == 2 else 0.0) - ak * paz) / denom,
        )
        if x0[0] * x0[0] + x0[1] * x0[1] + x0[2] * x0[2] >= best * best:
            continue  # the whole line is no nearer than the best face so far
        sq = math.sqrt(denom)
        if axis == 0:
            d = (0.0, -paz / sq, pay / sq)
        elif axis == 1:
            d = (paz / sq, 0.0, -pax / sq)
        else:
            d = (-pay / sq, pax / sq, 0.0)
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
