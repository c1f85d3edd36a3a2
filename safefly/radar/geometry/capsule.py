"""Capsules (segments with a radius): support test, edge-ray entry, in-plane Newton solve.

:func:`segment_ranges` checks nothing and hands its arrays to one compiled kernel
(:func:`segment_kernel`), which loops over the (capsule, sensor) pairs: nearest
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
    return kernel_ranges(segment_kernel, (a0, b0, radius), cones, max_range, with_points, bound)


@jit
def segment_kernel(
    a0: np.ndarray,
    b0: np.ndarray,
    radius: np.ndarray,
    normals: np.ndarray,
    edges: np.ndarray,
    max_range: float,
    limit: np.ndarray,
    running: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`segment_ranges`'s kernel (arguments as in :func:`~.pairs.kernel_ranges`)."""
    m, s = len(radius), len(normals)
    a_pt, a_norm, relevant = pair_arrays(m, s)
    # Row layout read by _ray and _in_plane: a0 (3), d = b0 - a0 (3), r, the unit
    # axis dh (3), a_perp = a0 - (a0·dh) dh (3), a0·dh, |d|, |a_perp|² - r²,
    # |a0|² - r², |b0|² - r², b0 (3).
    rows = np.empty((m, 21))
    tol = CONE_TOL * (1.0 + max_range)
    for i in range(m):
        x0, y0, z0 = a0[i, 0], a0[i, 1], a0[i, 2]
        x1, y1, z1 = b0[i, 0], b0[i, 1], b0[i, 2]
        r = radius[i]
        dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
        dd = dx * dx + dy * dy + dz * dz
        ad = x0 * dx + y0 * dy + z0 * dz
        aa = x0 * x0 + y0 * y0 + z0 * z0
        tau = min(max(-ad / dd, 0.0), 1.0)
        ax, ay, az = x0 + tau * dx, y0 + tau * dy, z0 + tau * dz
        axn = math.sqrt(ax * ax + ay * ay + az * az)
        shrink = 1.0 - r / (axn if axn > 0 else 1.0) if axn > r else 0.0
        qx, qy, qz = ax * shrink, ay * shrink, az * shrink
        a_pt[i, 0], a_pt[i, 1], a_pt[i, 2] = qx, qy, qz
        a_norm[i] = math.sqrt(qx * qx + qy * qy + qz * qz)
        length = math.sqrt(dd)
        hx, hy, hz = dx / length, dy / length, dz / length
        a0_dh = x0 * hx + y0 * hy + z0 * hz
        px, py, pz = x0 - a0_dh * hx, y0 - a0_dh * hy, z0 - a0_dh * hz
        r2 = r * r
        rows[i] = (
            *(x0, y0, z0, dx, dy, dz, r, hx, hy, hz, px, py, pz, a0_dh, length),
            *(px * px + py * py + pz * pz - r2, aa - r2, x1 * x1 + y1 * y1 + z1 * z1 - r2),
            *(x1, y1, z1),
        )
        # Support test on the capsule whose axis is cut to |axis point| <= max_range + r.
        reach = max_range + r
        disc = ad * ad - dd * (aa - reach * reach)
        sq = math.sqrt(max(disc, 0.0))
        t_lo = max((-ad - sq) / dd, 0.0)
        t_hi = min((-ad + sq) / dd, 1.0)
        if not (disc >= 0.0 and t_lo <= t_hi and axn - r <= max_range):
            continue
        c0x, c0y, c0z = x0 + t_lo * dx, y0 + t_lo * dy, z0 + t_lo * dz
        c1x, c1y, c1z = x0 + t_hi * dx, y0 + t_hi * dy, z0 + t_hi * dz
        for k in range(s):
            low = -math.inf
            for j in range(4):
                nx, ny, nz = normals[k, j, 0], normals[k, j, 1], normals[k, j, 2]
                s0 = c0x * nx + c0y * ny + c0z * nz
                s1 = c1x * nx + c1y * ny + c1z * nz
                low = max(low, min(s0, s1) - r)
            if low <= tol:
                relevant[i, k] = True
    return solve_pairs(
        relevant, a_pt, a_norm, normals, edges, rows, _ray, _in_plane, limit, running
    )


@jit
def _ray(row: np.ndarray, ex: float, ey: float, ez: float) -> float:
    """Entry distance of the unit ray ``(ex, ey, ez)`` into one capsule (``inf``: miss) [m].

    ``row`` is the capsule's row in :func:`segment_kernel`. The first of the
    lateral surface and the two end spheres.
    """
    x0, y0, z0, hx, hy, hz = row[0], row[1], row[2], row[7], row[8], row[9]
    px, py, pz, a0_dh, length, qc = row[10], row[11], row[12], row[13], row[14], row[15]
    qa0, qb0, x1, y1, z1 = row[16], row[17], row[18], row[19], row[20]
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


@jit
def _derivs(params: tuple[float, ...], t: float) -> tuple[float, float]:
    """First and second derivative of the in-plane disc distance at axis parameter ``t``.

    ``params = (h_a, h_d, s_aa, s_ad, s_dd, r², ddq, h_d²)`` (see
    :func:`_in_plane`). The cross-section at ``t`` is a disc centred at the axis
    point's projection on the plane (squared norm ``q(t)``) with radius
    ``sqrt(r² - hh²)``, ``hh`` the axis point's height above the plane; its
    distance is ``sqrt(q) - sqrt(r² - hh²)``.
    """
    h_a, h_d, s_aa, s_ad, s_dd, r2, ddq, hd2 = params
    hh = h_a + t * h_d
    q = s_aa + 2.0 * t * s_ad + t * t * s_dd - hh * hh
    sq = math.sqrt(q if q > 1e-30 else 1e-30)
    dq = 2.0 * (s_ad + t * s_dd - hh * h_d)
    rad2 = r2 - hh * hh
    rad2 = rad2 if rad2 > 1e-30 else 1e-30
    rad = math.sqrt(rad2)
    f1 = dq / (2.0 * sq) + hh * h_d / rad
    f2 = ddq / (2.0 * sq) - dq * dq / (4.0 * sq**3.0) + hd2 / rad * (1.0 + hh * hh / rad2)
    return f1, f2


@jit
def _in_plane(
    row: np.ndarray, pax: float, pay: float, paz: float
) -> tuple[float, tuple[float, float, float]]:
    """Nearest point of ``capsule ∩ {x : pa·x = 0}`` to the origin.

    ``(pax, pay, paz)`` unit plane normal; ``row`` the capsule's row in
    :func:`segment_kernel`, whose first seven values are the axis
    ``(x0, y0, z0) + t·(dx, dy, dz)``, ``t in [0, 1]``, and the radius ``r``. The
    cross-section at axis parameter ``t`` is a disc; its distance to the origin is
    convex in ``t`` and minimised by :func:`~safefly.radar.geometry.pairs.newton_min`.
    Returns the distance (``inf``: no intersection) [m] and the point.
    """
    x0, y0, z0, dx, dy, dz, r = row[0], row[1], row[2], row[3], row[4], row[5], row[6]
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
    t = newton_min(_derivs, (h_a, h_d, s_aa, s_ad, s_dd, r2, ddq, hd2), lo, hi, t0)
    hh = h_a + t * h_d
    cx, cy, cz = x0 + t * dx - hh * pax, y0 + t * dy - hh * pay, z0 + t * dz - hh * paz
    cn = math.sqrt(cx * cx + cy * cy + cz * cz)
    rho = math.sqrt(max(r2 - hh * hh, 0.0))
    scale = 1.0 - rho / cn if cn > rho else 0.0
    return max(cn - rho, 0.0), (cx * scale, cy * scale, cz * scale)
