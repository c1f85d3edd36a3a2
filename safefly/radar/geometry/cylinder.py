"""Vertical cylinders: support test, edge-ray entry and the in-plane Newton solve."""

from __future__ import annotations

import math

import numpy as np

from safefly.radar.geometry.cones import Pyramids
from safefly.radar.geometry.pairs import (
    CONE_TOL,
    EPS,
    Point,
    clamp0,
    faces,
    newton_min,
    no_hits,
    solve_pairs,
)


def cylinder_ranges(
    center: np.ndarray,
    radius: np.ndarray,
    z: np.ndarray,
    cones: Pyramids,
    max_range: float,
    *,
    with_points: bool = True,
    bound: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Range to vertical cylinders (apex-centred coordinates; z is the world vertical).

    Parameters
    ----------
    center : ndarray, shape (m, 2)
        Axis ``(x, y)`` relative to the apex [m].
    radius : ndarray, shape (m,)
    z : ndarray, shape (m, 2)
        ``(z0, z1)`` relative to the apex [m].
    cones : Pyramids
        Sensor cones (world orientation, apex at the origin).
    max_range : float
        Pairs that cannot see the cylinder within this range [m] are skipped
        (their range is inf).
    with_points : bool
        Also return the minimising points (else ``None``).
    bound : ndarray, shape (S,) or (k, S), optional
        Shape (S,): per-sensor range already found elsewhere [m]; pairs whose
        nearest point is not closer are skipped (inf). The per-sensor minimum
        over this and the other results stays exact; the per-primitive values
        do not. Shape (k, S): the k smallest per-primitive ranges found
        elsewhere (``inf`` where fewer) [m]; pairs that cannot be among a
        sensor's k nearest are skipped (inf). The k nearest of this and the
        other results, with their points and their order under a stable sort,
        stay exact.

    Returns
    -------
    dist : ndarray, shape (m, S)
    points : ndarray, shape (m, S, 3), or None
    """
    a = cones.normals
    z0, z1 = z[:, 0], z[:, 1]
    rho = np.hypot(center[:, 0], center[:, 1])
    shrink = np.where(rho > radius, 1.0 - radius / np.where(rho > 0, rho, 1.0), 0.0)
    a_xy = center * shrink[:, None]
    a_pt = np.concatenate([a_xy, clamp0(z0, z1)[:, None]], axis=1)
    a_norm = np.sqrt((a_pt * a_pt).sum(axis=1))
    side = faces(a_pt, a)
    # Support test on the cylinder cut to |z| <= max_range.
    zl, zh = np.maximum(z0, -max_range), np.minimum(z1, max_range)
    af = a.reshape(-1, 3)
    low_sup = (
        center @ af[:, :2].T
        - radius[:, None] * np.hypot(af[:, 0], af[:, 1])[None]
        + np.minimum(zl[:, None] * af[None, :, 2], zh[:, None] * af[None, :, 2])
    ).reshape(side.shape)
    relevant = (low_sup.max(axis=2) <= CONE_TOL * (1.0 + max_range)) & (
        (zl <= zh) & (a_norm <= max_range)
    )[:, None]
    if not relevant.any():
        return no_hits(relevant.shape, with_points)

    rows = np.column_stack([center, radius, z0, z1, rho * rho - radius * radius, a_xy]).tolist()

    def ray(i: int, e: list[float]) -> float:
        cx, cy, r, lo, hi, qc, _, _ = rows[i]
        return _ray(cx, cy, r, lo, hi, qc, e[0], e[1], e[2])

    def in_plane(i: int, pa: list[float]) -> tuple[float, Point]:
        cx, cy, r, lo, hi, _, nx, ny = rows[i]
        return _in_plane(pa[0], pa[1], pa[2], cx, cy, r, lo, hi, nx, ny)

    return solve_pairs(relevant, a_pt, a_norm, side, cones, ray, in_plane, bound, with_points)


def _ray(
    cx: float,
    cy: float,
    r: float,
    z0: float,
    z1: float,
    qc: float,
    ex: float,
    ey: float,
    ez: float,
) -> float:
    """Entry distance of the unit ray ``(ex, ey, ez)`` into the cylinder (``inf``: miss).

    ``(cx, cy)`` axis, ``r`` radius, ``(z0, z1)`` heights, ``qc = |c|² - r²``.
    The first of the lateral surface and the two caps.
    """
    t = math.inf
    qa = ex * ex + ey * ey
    qb = ex * cx + ey * cy
    disc = qb * qb - qa * qc
    if qa > EPS and disc >= 0.0:
        tl = (qb - math.sqrt(disc)) / qa
        if tl >= 0.0 and z0 <= tl * ez <= z1:
            t = tl
    if abs(ez) > EPS:
        r2 = r * r
        for zc in (z0, z1):
            tc = zc / ez
            if 0.0 <= tc < t:
                ox, oy = tc * ex - cx, tc * ey - cy
                if ox * ox + oy * oy <= r2:
                    t = tc
    return t


def _derivs(
    k: float, cn: float, ct: float, r2: float, kk: float, k2r2: float, z: float
) -> tuple[float, float]:
    """First and second derivative of the squared in-plane distance at height ``z``.

    In the plane, a point at height ``z`` is ``k·z·nh + lam·th + z·ez`` (see
    :func:`_in_plane`); the cross-section's chord at that height is centred at
    ``ct`` along ``th`` with half-length ``w = sqrt(r² - (k·z - cn)²)``, and
    ``lam`` is 0 clamped to the chord.
    """
    u = k * z - cn
    w2 = r2 - u * u
    w = math.sqrt(w2) if w2 > 0.0 else 0.0
    if ct - w > 0.0:
        lam, sgn = ct - w, 1.0
    elif ct + w < 0.0:
        lam, sgn = ct + w, -1.0
    else:
        return kk * z, kk
    sw = w if w > 1e-15 else 1e-15
    d1 = sgn * u * k / sw
    return kk * z + lam * d1, kk + d1 * d1 + lam * sgn * k2r2 / (sw * sw * sw)


def _in_plane(
    pax: float,
    pay: float,
    paz: float,
    cx: float,
    cy: float,
    r: float,
    lo_z: float,
    hi_z: float,
    nx: float,
    ny: float,
) -> tuple[float, Point]:
    """Nearest point of ``cylinder ∩ {x : pa·x = 0}`` to the origin.

    ``(pax, pay, paz)`` unit plane normal, ``(cx, cy)`` axis, ``r`` radius,
    ``(lo_z, hi_z)`` heights, ``(nx, ny)`` nearest point of the cross-section
    disc (for the horizontal plane). A tilted plane cuts the cylinder in a
    region whose points are ``sig(z)·nh + lam·th + z·ez`` with ``nh`` the plane
    normal's horizontal direction, ``th ⟂ nh`` and ``sig = k·z``; the squared
    distance is convex in ``z`` and minimised by :func:`newton_min`. Returns the
    distance (``inf``: no intersection) and the point.
    """
    axy = math.hypot(pax, pay)
    if axy <= 1e-9:  # horizontal plane z = 0: the disc at z = 0, if the cylinder spans it
        if lo_z <= 0.0 <= hi_z:
            return math.hypot(nx, ny), (nx, ny, 0.0)
        return math.inf, (0.0, 0.0, 0.0)
    nhx, nhy = pax / axy, pay / axy
    k = -paz / axy
    cn = nhx * cx + nhy * cy
    ct = -nhy * cx + nhx * cy
    if abs(k) < 1e-12:
        if abs(cn) > r:
            return math.inf, (0.0, 0.0, 0.0)
        lo, hi = lo_z, hi_z
    else:
        za, zb = (cn - r) / k, (cn + r) / k
        lo, hi = max(lo_z, min(za, zb)), min(hi_z, max(za, zb))
        if lo > hi:
            return math.inf, (0.0, 0.0, 0.0)
    r2 = r * r
    kk, k2r2 = k * k + 1.0, k * k * r2
    zeta = newton_min(lambda z: _derivs(k, cn, ct, r2, kk, k2r2, z), lo, hi, min(max(lo, 0.0), hi))
    u = k * zeta - cn
    w = math.sqrt(max(r2 - u * u, 0.0))
    lam = min(max(ct - w, 0.0), ct + w)
    sig = k * zeta
    pt = (sig * nhx - lam * nhy, sig * nhy + lam * nhx, zeta)
    return math.sqrt(pt[0] ** 2 + pt[1] ** 2 + zeta * zeta), pt
