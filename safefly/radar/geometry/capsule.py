"""Capsules (segments with a radius): support test, edge-ray entry, in-plane Newton solve."""

from __future__ import annotations

import math

import numpy as np

from safefly.radar.geometry.cones import Pyramids
from safefly.radar.geometry.pairs import (
    CONE_TOL,
    EPS,
    Point,
    faces,
    newton_min,
    no_hits,
    solve_pairs,
)


def segment_ranges(
    a0: np.ndarray,
    b0: np.ndarray,
    radius: np.ndarray,
    cones: Pyramids,
    max_range: float,
    *,
    with_points: bool = True,
    bound: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Range to capsules (segments ``a0``–``b0`` (m, 3) with ``radius`` (m,), apex-centred).

    ``max_range`` [m]: pairs that cannot see the capsule within it get ``inf``.
    ``with_points``, ``bound`` and the returns as in
    :func:`~safefly.radar.geometry.cylinder.cylinder_ranges`.
    """
    a = cones.normals
    dv = b0 - a0
    dd = (dv * dv).sum(axis=1)
    ad = (a0 * dv).sum(axis=1)
    aa = (a0 * a0).sum(axis=1)
    tau = np.minimum(np.maximum(-ad / dd, 0.0), 1.0)
    ax = a0 + tau[:, None] * dv
    axn = np.sqrt((ax * ax).sum(axis=1))
    shrink = np.where(axn > radius, 1.0 - radius / np.where(axn > 0, axn, 1.0), 0.0)
    a_pt = ax * shrink[:, None]
    a_norm = np.sqrt((a_pt * a_pt).sum(axis=1))
    side = faces(a_pt, a)
    # Support test on the capsule whose axis is cut to |axis point| <= max_range + r.
    reach = max_range + radius
    disc = ad * ad - dd * (aa - reach * reach)
    sq = np.sqrt(np.maximum(disc, 0.0))
    t_lo = np.maximum((-ad - sq) / dd, 0.0)
    t_hi = np.minimum((-ad + sq) / dd, 1.0)
    c0 = a0 + t_lo[:, None] * dv
    c1 = a0 + t_hi[:, None] * dv
    af = a.reshape(-1, 3)
    low_sup = (np.minimum(c0 @ af.T, c1 @ af.T) - radius[:, None]).reshape(side.shape)
    relevant = (low_sup.max(axis=2) <= CONE_TOL * (1.0 + max_range)) & (
        (disc >= 0.0) & (t_lo <= t_hi) & (axn - radius <= max_range)
    )[:, None]
    if not relevant.any():
        return no_hits(relevant.shape, with_points)

    length = np.sqrt(dd)
    dh = dv / length[:, None]
    a0_dh = (a0 * dh).sum(axis=1)
    a_perp = a0 - a0_dh[:, None] * dh
    r2 = radius * radius
    rows = np.column_stack(
        [
            a0,
            dv,
            radius,
            dh,
            a_perp,
            a0_dh,
            length,
            (a_perp * a_perp).sum(axis=1) - r2,
            aa - r2,
            (b0 * b0).sum(axis=1) - r2,
            b0,
        ]
    ).tolist()

    def ray(i: int, e: list[float]) -> float:
        return _ray(rows[i], e[0], e[1], e[2])

    def in_plane(i: int, pa: list[float]) -> tuple[float, Point]:
        x0, y0, z0, dx, dy, dz, r = rows[i][:7]
        return _in_plane(pa[0], pa[1], pa[2], x0, y0, z0, dx, dy, dz, r)

    return solve_pairs(relevant, a_pt, a_norm, side, cones, ray, in_plane, bound, with_points)


def _ray(row: list[float], ex: float, ey: float, ez: float) -> float:
    """Entry distance of the unit ray ``(ex, ey, ez)`` into one capsule (``inf``: miss).

    ``row`` is the capsule's row of precomputed values in :func:`segment_ranges`.
    The first of the lateral surface and the two end spheres.
    """
    (x0, y0, z0, _, _, _, _, hx, hy, hz, px, py, pz, a0_dh, length, qc, qa0, qb0, x1, y1, z1) = row
    t = math.inf
    ed = ex * hx + ey * hy + ez * hz
    ux, uy, uz = ex - ed * hx, ey - ed * hy, ez - ed * hz
    qa = ux * ux + uy * uy + uz * uz
    qb = ux * px + uy * py + uz * pz
    disc = qb * qb - qa * qc
    if qa > EPS and disc >= 0.0:
        tl = (qb - math.sqrt(disc)) / qa
        u = tl * ed - a0_dh
        if tl >= 0.0 and 0.0 <= u <= length:
            t = tl
    for ec, c in ((ex * x0 + ey * y0 + ez * z0, qa0), (ex * x1 + ey * y1 + ez * z1, qb0)):
        dsc = ec * ec - c
        if dsc >= 0.0:
            ts = ec - math.sqrt(dsc)
            if 0.0 <= ts < t:
                t = ts
    return t


def _derivs(
    h_a: float,
    h_d: float,
    s_aa: float,
    s_ad: float,
    s_dd: float,
    r2: float,
    ddq: float,
    hd2: float,
    t: float,
) -> tuple[float, float]:
    """First and second derivative of the in-plane disc distance at axis parameter ``t``.

    The cross-section at ``t`` is a disc centred at the axis point's projection on
    the plane (squared norm ``q(t)``) with radius ``sqrt(r² - hh²)``, ``hh`` the axis
    point's height above the plane; its distance is ``sqrt(q) - sqrt(r² - hh²)``.
    """
    hh = h_a + t * h_d
    q = s_aa + 2.0 * t * s_ad + t * t * s_dd - hh * hh
    sq = math.sqrt(q if q > 1e-30 else 1e-30)
    dq = 2.0 * (s_ad + t * s_dd - hh * h_d)
    rad2 = r2 - hh * hh
    rad2 = rad2 if rad2 > 1e-30 else 1e-30
    rad = math.sqrt(rad2)
    f1 = dq / (2.0 * sq) + hh * h_d / rad
    f2 = ddq / (2.0 * sq) - dq * dq / (4.0 * sq**3) + hd2 / rad * (1.0 + hh * hh / rad2)
    return f1, f2


def _in_plane(
    pax: float,
    pay: float,
    paz: float,
    x0: float,
    y0: float,
    z0: float,
    dx: float,
    dy: float,
    dz: float,
    r: float,
) -> tuple[float, Point]:
    """Nearest point of ``capsule ∩ {x : pa·x = 0}`` to the origin.

    ``(pax, pay, paz)`` unit plane normal, ``(x0, y0, z0) + t·(dx, dy, dz)``,
    ``t in [0, 1]`` the axis, ``r`` the radius. The cross-section at axis
    parameter ``t`` is a disc; its distance to the origin is convex in ``t`` and
    minimised by :func:`newton_min`. Returns the distance (``inf``: no
    intersection) and the point.
    """
    h_a = pax * x0 + pay * y0 + paz * z0
    h_d = pax * dx + pay * dy + paz * dz
    if abs(h_d) < 1e-12:
        if abs(h_a) > r:
            return math.inf, (0.0, 0.0, 0.0)
        lo, hi = 0.0, 1.0
    else:
        ta, tb = (-r - h_a) / h_d, (r - h_a) / h_d
        lo, hi = max(0.0, min(ta, tb)), min(1.0, max(ta, tb))
        if lo > hi:
            return math.inf, (0.0, 0.0, 0.0)
    s_aa = x0 * x0 + y0 * y0 + z0 * z0
    s_ad = x0 * dx + y0 * dy + z0 * dz
    s_dd = dx * dx + dy * dy + dz * dz
    r2 = r * r
    ddq = 2.0 * (s_dd - h_d * h_d)
    hd2 = h_d * h_d
    t0 = -(s_ad - h_a * h_d) / (0.5 * ddq) if ddq > 0.0 else 0.5 * (lo + hi)
    t = newton_min(lambda u: _derivs(h_a, h_d, s_aa, s_ad, s_dd, r2, ddq, hd2, u), lo, hi, t0)
    hh = h_a + t * h_d
    cx, cy, cz = x0 + t * dx - hh * pax, y0 + t * dy - hh * pay, z0 + t * dz - hh * paz
    cn = math.sqrt(cx * cx + cy * cy + cz * cz)
    rho = math.sqrt(max(r2 - hh * hh, 0.0))
    scale = 1.0 - rho / cn if cn > rho else 0.0
    return max(cn - rho, 0.0), (cx * scale, cy * scale, cz * scale)
