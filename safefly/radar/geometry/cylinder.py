"""Vertical cylinders: support test, edge-ray entry and the in-plane Newton solve.

:func:`cylinder_ranges` checks nothing and hands its arrays to one compiled kernel
(:func:`cylinder_kernel`), which loops over the (cylinder, sensor) pairs: nearest
point, support test, then :func:`~safefly.radar.geometry.pairs.solve_pairs` with
this module's scalar kernels :func:`_ray` and :func:`_in_plane`.
"""

from __future__ import annotations

import math

import numpy as np

from safefly.jit import jit
from safefly.radar.geometry.cones import Pyramids
from safefly.radar.geometry.pairs import (
    CONE_TOL,
    EPS,
    kernel_ranges,
    newton_min,
    pair_arrays,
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
    return kernel_ranges(cylinder_kernel, (center, radius, z), cones, max_range, with_points, bound)


@jit
def cylinder_kernel(
    center: np.ndarray,
    radius: np.ndarray,
    z: np.ndarray,
    normals: np.ndarray,
    edges: np.ndarray,
    max_range: float,
    limit: np.ndarray,
    running: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`cylinder_ranges`'s kernel (arguments as in :func:`~.pairs.kernel_ranges`)."""
    m, s = len(radius), len(normals)
    a_pt, a_norm, relevant = pair_arrays(m, s)
    # Row layout read by _ray and _in_plane: cx, cy, r, z0, z1, |c|² - r², the
    # nearest point (nx, ny) of the cross-section disc.
    rows = np.empty((m, 8))
    tol = CONE_TOL * (1.0 + max_range)
    for i in range(m):
        cx, cy, r, z0, z1 = center[i, 0], center[i, 1], radius[i], z[i, 0], z[i, 1]
        rho = math.hypot(cx, cy)
        shrink = 1.0 - r / (rho if rho > 0 else 1.0) if rho > r else 0.0
        nx, ny = cx * shrink, cy * shrink
        a_pt[i, 0], a_pt[i, 1], a_pt[i, 2] = nx, ny, min(max(z0, 0.0), z1)
        a_norm[i] = math.sqrt(nx * nx + ny * ny + a_pt[i, 2] * a_pt[i, 2])
        rows[i] = (cx, cy, r, z0, z1, rho * rho - r * r, nx, ny)
        # Support test on the cylinder cut to |z| <= max_range.
        zl, zh = max(z0, -max_range), min(z1, max_range)
        if not (zl <= zh and a_norm[i] <= max_range):
            continue
        for k in range(s):
            low = -math.inf
            for j in range(4):
                ax, ay, az = normals[k, j, 0], normals[k, j, 1], normals[k, j, 2]
                low = max(low, cx * ax + cy * ay - r * math.hypot(ax, ay) + min(zl * az, zh * az))
            if low <= tol:
                relevant[i, k] = True
    return solve_pairs(
        relevant, a_pt, a_norm, normals, edges, rows, _ray, _in_plane, limit, running
    )


@jit
def _ray(row: np.ndarray, ex: float, ey: float, ez: float) -> float:
    """Entry distance of the unit ray ``(ex, ey, ez)`` into the cylinder (``inf``: miss) [m].

    ``row`` is the cylinder's row in :func:`cylinder_kernel`: axis ``(cx, cy)``,
    radius ``r``, heights ``(z0, z1)``, ``qc = |c|² - r²``. The first of the
    lateral surface and the two caps.
    """
    cx, cy, r, z0, z1, qc = row[0], row[1], row[2], row[3], row[4], row[5]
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


@jit
def _derivs(params: tuple[float, ...], z: float) -> tuple[float, float]:
    """First and second derivative of the squared in-plane distance at height ``z``.

    ``params = (k, cn, ct, r², k² + 1, k²·r²)``. In the plane, a point at height
    ``z`` is ``k·z·nh + lam·th + z·ez`` (see :func:`_in_plane`); the
    cross-section's chord at that height is centred at ``ct`` along ``th`` with
    half-length ``w = sqrt(r² - (k·z - cn)²)``, and ``lam`` is 0 clamped to the
    chord.
    """
    k, cn, ct, r2, kk, k2r2 = params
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


@jit
def _in_plane(
    row: np.ndarray, pax: float, pay: float, paz: float
) -> tuple[float, tuple[float, float, float]]:
    """Nearest point of ``cylinder ∩ {x : pa·x = 0}`` to the origin.

    ``(pax, pay, paz)`` unit plane normal; ``row`` the cylinder's row in
    :func:`cylinder_kernel`: axis ``(cx, cy)``, radius ``r``, heights
    ``(lo_z, hi_z)`` and ``(nx, ny)``, the nearest point of the cross-section disc
    (for the horizontal plane). A tilted plane cuts the cylinder in a region whose
    points are ``sig(z)·nh + lam·th + z·ez`` with ``nh`` the plane normal's
    horizontal direction, ``th ⟂ nh`` and ``sig = k·z``; the squared distance is
    convex in ``z`` and minimised by :func:`~safefly.radar.geometry.pairs.newton_min`.
    Returns the distance (``inf``: no intersection) [m] and the point.
    """
    cx, cy, r, lo_z, hi_z, nx, ny = row[0], row[1], row[2], row[3], row[4], row[6], row[7]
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
    params = (k, cn, ct, r2, k * k + 1.0, k * k * r2)
    zeta = newton_min(_derivs, params, lo, hi, min(max(lo, 0.0), hi))
    u = k * zeta - cn
    w = math.sqrt(max(r2 - u * u, 0.0))
    lam = min(max(ct - w, 0.0), ct + w)
    sig = k * zeta
    px, py = sig * nhx - lam * nhy, sig * nhy + lam * nhx
    return math.sqrt(px**2 + py**2 + zeta * zeta), (px, py, zeta)
