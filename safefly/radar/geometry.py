"""Exact range from a sensor apex to convex obstacles inside a pyramid field of view.

Method
------
Every sensor's field of view is a convex polyhedral cone ``C = {x : a_j·x <= 0,
j = 1..4}`` (apex at the drone's centre, the origin of all coordinates here),
clipped at ``max_range``. For a convex obstacle ``K`` the range is
``min ‖x‖ over x in K ∩ C``; the minimiser ``x*`` is unique and is one of

* **A** the nearest point of ``K`` to the apex, if it lies in ``C``;
* **B_j** the nearest point of ``K ∩ P_j`` (``P_j`` the plane of face ``j``), if
  it lies in ``C`` (then it lies in the face's wedge);
* **C_k** the first point of ``K`` on the edge ray ``k``.

(If ``x*`` is interior to ``C`` it is the unconstrained nearest point of ``K``; if
it is in the relative interior of a face it is a local, hence global, minimiser
over the convex set ``K ∩ P_j``; otherwise it is on an edge ray.) Every
candidate is a point of ``K ∩ C``, so the smallest valid candidate is exact.

Per primitive type we therefore need only three exact sub-queries: nearest
point, nearest point in a plane through the apex, and ray entry. All are closed
form except the in-plane query for cylinders and capsules, which is a convex
one-dimensional problem (over the cylinder's height / the capsule's axis
parameter) solved by bisection on the sign of its analytic derivative.

All functions are vectorised over ``m`` primitives of one type and ``S``
sensors; they return distances ``(m, S)`` [m] (``inf`` where ``K ∩ C`` is
empty) and the minimising points ``(m, S, 3)`` in the apex-centred world frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from safefly.radar.scan import SensorSpec

_EPS = 1e-12
_CONE_TOL = 1e-9
_MAX_ITERS = 60


@dataclass(frozen=True)
class Pyramids:
    """Field-of-view cones of all sensors in one frame.

    Attributes
    ----------
    normals : ndarray, shape (S, 4, 3)
        Outward unit normals ``a_j`` of the four bounding planes (``a_j·x <= 0``
        inside).
    edges : ndarray, shape (S, 4, 3)
        Unit direction vectors of the four edge rays.
    """

    normals: np.ndarray
    edges: np.ndarray

    def rotated(self, rotation: np.ndarray) -> Pyramids:
        """The same pyramids expressed in another frame, ``x' = rotation @ x``."""
        return Pyramids(self.normals @ rotation.T, self.edges @ rotation.T)


def sensor_axes(boresight: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Width and height axes ``(l, w)`` of a sensor, each unit and ⟂ to the boresight.

    For a horizontal boresight ``l`` is horizontal (to the left of the
    boresight) and ``w`` is body ``z``; for a vertical boresight ``l`` is body
    ``y`` and ``w = b × l``.
    """
    b = np.asarray(boresight, dtype=float)
    b = b / np.linalg.norm(b)
    z = np.array([0.0, 0.0, 1.0])
    if np.linalg.norm(np.cross(b, z)) < 1e-9:
        ell = np.array([0.0, 1.0, 0.0])
    else:
        ell = np.cross(z, b)
        ell /= np.linalg.norm(ell)
    w = np.cross(b, ell)
    return ell, w


def build_pyramids(specs: tuple[SensorSpec, ...]) -> Pyramids:
    """Body-frame planes and edge rays of every sensor's pyramid.

    The pyramid of a sensor with boresight ``b`` and axes ``(l, w)`` (see
    :func:`sensor_axes`) is ``|x·l| <= tan(half_width) x·b`` and
    ``|x·w| <= tan(half_height) x·b``.
    """
    normals = np.empty((len(specs), 4, 3))
    edges = np.empty((len(specs), 4, 3))
    for i, spec in enumerate(specs):
        b = np.asarray(spec.boresight, dtype=float)
        b = b / np.linalg.norm(b)
        ell, w = sensor_axes(b)
        tw, th = np.tan(spec.half_width), np.tan(spec.half_height)
        planes = [ell - tw * b, w - th * b, -ell - tw * b, -w - th * b]
        normals[i] = [p / np.linalg.norm(p) for p in planes]
        corners = [
            b + tw * ell + th * w,
            b - tw * ell + th * w,
            b - tw * ell - th * w,
            b + tw * ell - th * w,
        ]
        edges[i] = [c / np.linalg.norm(c) for c in corners]
    normals.setflags(write=False)
    edges.setflags(write=False)
    return Pyramids(normals, edges)


# ----------------------------------------------------------------------------- helpers


def in_cone(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Whether ``points`` (m, S, k, 3) lie in the cones ``normals`` (S, 4, 3); shape (m, S, k)."""
    side = np.einsum("mskc,sjc->mskj", points, normals)
    scale = 1.0 + np.linalg.norm(points, axis=-1)
    return np.all(side <= _CONE_TOL * scale[..., None], axis=-1)


def _best(dist: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reduce candidates (m, S, k) / (m, S, k, 3) to the best (m, S) / (m, S, 3)."""
    k = np.argmin(dist, axis=2)
    d = np.take_along_axis(dist, k[..., None], axis=2)[..., 0]
    p = np.take_along_axis(points, k[..., None, None], axis=2)[:, :, 0, :]
    return d, p


def _combine(
    a_pt: np.ndarray,
    normals: np.ndarray,
    b_d: np.ndarray,
    b_pt: np.ndarray,
    c_t: np.ndarray,
    edges: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Check candidates A (m, 3), B (m, S, 4[, 3]), C (m, S, 4) and keep the best."""
    m, s = b_d.shape[:2]
    a_b = np.broadcast_to(a_pt[:, None, None, :], (m, s, 1, 3))
    a_d = np.where(in_cone(a_b, normals), np.linalg.norm(a_b, axis=-1), np.inf)
    b_d = np.where(np.isfinite(b_d) & in_cone(b_pt, normals), b_d, np.inf)
    c_pt = np.where(np.isfinite(c_t)[..., None], c_t[..., None], 0.0) * edges[None]
    dist = np.concatenate([a_d, b_d, c_t], axis=2)
    pts = np.concatenate([a_b, b_pt, c_pt], axis=2)
    return _best(dist, pts)


def _newton_min(
    derivs: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    lo: np.ndarray,
    hi: np.ndarray,
    x0: np.ndarray,
    tol: float = 1e-10,
) -> np.ndarray:
    """Minimiser of convex 1-D functions on ``[lo, hi]``: Newton safeguarded by bisection.

    ``derivs(x)`` returns the first and second derivatives. The bracket keeps
    ``f'(lo) < 0 <= f'(hi)``; a Newton step leaving it is replaced by the midpoint.
    An end point is returned directly when the derivative does not change sign there.
    """
    end_lo = derivs(lo)[0] >= 0.0
    end_hi = derivs(hi)[0] <= 0.0
    fixed = np.where(end_lo, lo, hi)
    ends = end_lo | end_hi
    a = np.where(ends, fixed, lo)
    b = np.where(ends, fixed, hi)
    x = np.where((x0 > a) & (x0 < b), x0, 0.5 * (a + b))
    last = b - a
    for _ in range(_MAX_ITERS):
        g1, g2 = derivs(x)
        down = g1 < 0.0
        a = np.where(down, x, a)
        b = np.where(down, b, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            dx = g1 / g2
        xn = x - dx
        # Newton only if it stays in the bracket and at least halves the previous step
        # (rtsafe's rule); otherwise bisect. This also rescues slow steps near end points.
        small = np.abs(dx) <= tol * (1.0 + np.abs(x))
        ok = small | ((xn > a) & (xn < b) & (np.abs(dx) <= 0.5 * last))
        xn = np.where(ok, xn, 0.5 * (a + b))
        last = np.abs(xn - x)
        x = xn
        if small.all():
            break
    return np.where(end_lo, lo, np.where(end_hi, hi, x))


# ----------------------------------------------------------------------------- half-spaces


def halfspace_ranges(
    n: np.ndarray, h: np.ndarray, cones: Pyramids
) -> tuple[np.ndarray, np.ndarray]:
    """Range to half-spaces ``{x : n·x >= h}`` (walls seen from inside).

    Parameters
    ----------
    n : ndarray, shape (m, 3)
        Unit normals pointing into the obstacle.
    h : ndarray, shape (m,)
        Distance from the apex to each plane [m] (``<= 0``: apex inside).
    cones : Pyramids
        Sensor cones in the same frame.

    Returns
    -------
    dist : ndarray, shape (m, S)
    points : ndarray, shape (m, S, 3)
    """
    a, e = cones.normals, cones.edges
    hp = np.maximum(h, 0.0)
    a_pt = hp[:, None] * n
    na = np.einsum("mc,sjc->msj", n, a)
    n_p = n[:, None, None, :] - na[..., None] * a[None]
    npp = np.einsum("msjc,msjc->msj", n_p, n_p)
    ok = npp > _EPS
    b_pt = hp[:, None, None, None] * n_p / np.where(ok, npp, 1.0)[..., None]
    b_d = np.where(ok, hp[:, None, None] / np.sqrt(np.where(ok, npp, 1.0)), np.inf)
    ne = np.einsum("mc,skc->msk", n, e)
    c_t = np.where(ne > _EPS, hp[:, None, None] / np.where(ne > _EPS, ne, 1.0), np.inf)
    return _combine(a_pt, a, b_d, b_pt, c_t, e)


# ----------------------------------------------------------------------------- boxes


def box_ranges(lo: np.ndarray, hi: np.ndarray, cones: Pyramids) -> tuple[np.ndarray, np.ndarray]:
    """Range to axis-aligned boxes ``[lo, hi]`` (apex-centred coordinates, shapes (m, 3))."""
    a, e = cones.normals, cones.edges
    m = len(lo)
    a_pt = np.clip(0.0, lo, hi)

    # B: nearest point of box ∩ P_j = nearest over the 6 faces of (face ∩ P_j) segments.
    axes = np.array([0, 1, 2, 0, 1, 2])
    unit = np.eye(3)[axes]  # (6, 3)
    value = np.concatenate([lo, hi], axis=1)  # (m, 6)
    ak = np.moveaxis(a[:, :, axes], 2, 0)  # (6, S, 4)
    denom = 1.0 - ak**2
    ok_dir = denom > 1e-12
    sden = np.where(ok_dir, denom, 1.0)
    foot = (unit[:, None, None, :] - ak[..., None] * a[None]) / sden[..., None]  # (6, S, 4, 3)
    x0 = value[:, :, None, None, None] * foot[None]  # (m, 6, S, 4, 3)
    d = np.cross(unit[:, None, None, :], a[None]) / np.sqrt(sden)[..., None]  # (6, S, 4, 3)
    lo_b = lo[:, None, None, None, :] - x0
    hi_b = hi[:, None, None, None, :] - x0
    small = np.abs(d) < 1e-12
    sd = np.where(small, 1.0, d)[None]
    t1, t2 = lo_b / sd, hi_b / sd
    tol = 1e-9 * (1.0 + np.abs(x0))
    inside_slab = (lo_b <= tol) & (hi_b >= -tol)
    lam_lo = np.where(small, np.where(inside_slab, -np.inf, np.inf), np.minimum(t1, t2)).max(-1)
    lam_hi = np.where(small, np.where(inside_slab, np.inf, -np.inf), np.maximum(t1, t2)).min(-1)
    feasible = ok_dir[None] & (lam_lo <= lam_hi)
    lam = np.clip(0.0, lam_lo, lam_hi)
    lam = np.where(feasible, lam, 0.0)
    seg_pt = x0 + lam[..., None] * d[None]
    seg_d = np.where(feasible, np.linalg.norm(seg_pt, axis=-1), np.inf)  # (m, 6, S, 4)
    f = np.argmin(seg_d, axis=1)
    b_d = np.take_along_axis(seg_d, f[:, None], axis=1)[:, 0]
    b_pt = np.take_along_axis(seg_pt, f[:, None, ..., None], axis=1)[:, 0]

    # C: slab test along each edge ray.
    small_e = np.abs(e) < 1e-12
    se = np.where(small_e, 1.0, e)[None]
    s1 = lo[:, None, None, :] / se
    s2 = hi[:, None, None, :] / se
    inside0 = (lo <= 0.0) & (hi >= 0.0)  # (m, 3)
    inf_lo = np.where(inside0[:, None, None, :], -np.inf, np.inf)
    t_in = np.where(small_e[None], inf_lo, np.minimum(s1, s2)).max(-1)
    t_out = np.where(small_e[None], -inf_lo, np.maximum(s1, s2)).min(-1)
    hit = (t_in <= t_out) & (t_out >= 0.0)
    c_t = np.where(hit, np.maximum(t_in, 0.0), np.inf)
    del m
    return _combine(a_pt, a, b_d, b_pt, c_t, e)


# ----------------------------------------------------------------------------- cylinders


def cylinder_ranges(
    center: np.ndarray, radius: np.ndarray, z: np.ndarray, cones: Pyramids, max_range: float
) -> tuple[np.ndarray, np.ndarray]:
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
        Pairs whose nearest point is beyond this are skipped (their range is inf).
    """
    a, e = cones.normals, cones.edges
    m, s = len(center), len(a)
    z0, z1 = z[:, 0], z[:, 1]
    rho = np.linalg.norm(center, axis=1)
    shrink = np.where(rho > radius, 1.0 - radius / np.where(rho > 0, rho, 1.0), 0.0)
    a_pt = np.concatenate([center * shrink[:, None], np.clip(0.0, z0, z1)[:, None]], axis=1)

    # C: rays.
    exy = e[..., :2]
    qa = np.einsum("skc,skc->sk", exy, exy)[None]
    qb = np.einsum("skc,mc->msk", exy, center)
    qc = (rho**2 - radius**2)[:, None, None]
    disc = qb**2 - qa * qc
    lat_ok = (qa > _EPS) & (disc >= 0.0)
    t_lat = (qb - np.sqrt(np.maximum(disc, 0.0))) / np.where(qa > _EPS, qa, 1.0)
    zt = t_lat * e[None, ..., 2]
    lat_ok &= (t_lat >= 0.0) & (zt >= z0[:, None, None]) & (zt <= z1[:, None, None])
    t_best = np.where(lat_ok, t_lat, np.inf)
    ez = e[..., 2]
    ez_ok = np.abs(ez) > _EPS
    for zc in (z0, z1):
        t_cap = zc[:, None, None] / np.where(ez_ok, ez, 1.0)[None]
        off = t_cap[..., None] * exy[None] - center[:, None, None, :]
        cap_ok = (
            ez_ok[None]
            & (t_cap >= 0.0)
            & (np.einsum("mskc,mskc->msk", off, off) <= (radius**2)[:, None, None])
        )
        t_best = np.where(cap_ok, np.minimum(t_best, t_cap), t_best)

    # B: in-plane nearest points, only where needed.
    b_d = np.full((m, s, 4), np.inf)
    b_pt = np.zeros((m, s, 4, 3))
    a_in = in_cone(np.broadcast_to(a_pt[:, None, None, :], (m, s, 1, 3)), a)[..., 0]
    need = (~a_in) & (np.linalg.norm(a_pt, axis=1) <= max_range)[:, None]
    mi, si = np.nonzero(need)
    if len(mi):
        pa = a[si]  # (K, 4, 3)
        c = center[mi][:, None, :]  # (K, 1, 2)
        r = radius[mi][:, None]
        lo_z, hi_z = z0[mi][:, None], z1[mi][:, None]
        axy = np.linalg.norm(pa[..., :2], axis=-1)  # (K, 4)
        tilted = axy > 1e-9
        saxy = np.where(tilted, axy, 1.0)
        nh = pa[..., :2] / saxy[..., None]
        th = np.stack([-nh[..., 1], nh[..., 0]], axis=-1)
        k = -pa[..., 2] / saxy
        cn = np.einsum("kjc,kjc->kj", nh, np.broadcast_to(c, nh.shape))
        ct = np.einsum("kjc,kjc->kj", th, np.broadcast_to(c, th.shape))
        flat_k = np.abs(k) < 1e-12
        sk = np.where(flat_k, 1.0, k)
        za, zb = (cn - r) / sk, (cn + r) / sk
        lo = np.where(
            flat_k, np.where(np.abs(cn) <= r, lo_z, np.inf), np.maximum(lo_z, np.minimum(za, zb))
        )
        hi = np.where(
            flat_k, np.where(np.abs(cn) <= r, hi_z, -np.inf), np.minimum(hi_z, np.maximum(za, zb))
        )
        feasible = tilted & (lo <= hi)
        lo = np.where(feasible, lo, 0.0)
        hi = np.where(feasible, hi, 0.0)

        def chord(zeta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
            u = k * zeta - cn
            w = np.sqrt(np.maximum(r**2 - u**2, 0.0))
            lam = np.clip(0.0, ct - w, ct + w)
            return u, w, lam, k * zeta

        kk = k * k + 1.0

        def derivs(zeta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            u, w, lam, _ = chord(zeta)
            sw = np.maximum(w, 1e-15)
            low, up = ct - w > 0.0, ct + w < 0.0
            sgn = np.where(low, 1.0, np.where(up, -1.0, 0.0))
            d1 = sgn * u * k / sw
            d2 = sgn * k * k * r * r / sw**3
            return kk * zeta + lam * d1, kk + d1 * d1 + lam * d2

        zeta = _newton_min(derivs, lo, hi, np.clip(0.0, lo, hi))
        _, _, lam, sig = chord(zeta)
        xy = sig[..., None] * nh + lam[..., None] * th
        pts = np.concatenate([xy, zeta[..., None]], axis=-1)
        dist = np.where(feasible, np.linalg.norm(pts, axis=-1), np.inf)
        # Horizontal face plane (z = 0 through the apex): nearest point of the disc at z = 0.
        flat = (~tilted) & (lo_z <= 0.0) & (hi_z >= 0.0)
        flat_pt = np.concatenate([a_pt[mi, :2], np.zeros((len(mi), 1))], axis=1)[:, None, :]
        pts = np.where(flat[..., None], flat_pt, pts)
        dist = np.where(flat, np.linalg.norm(flat_pt, axis=-1), dist)
        b_d[mi, si] = dist
        b_pt[mi, si] = pts
    return _combine(a_pt, a, b_d, b_pt, t_best, e)


# ----------------------------------------------------------------------------- capsules


def segment_ranges(
    a0: np.ndarray, b0: np.ndarray, radius: np.ndarray, cones: Pyramids, max_range: float
) -> tuple[np.ndarray, np.ndarray]:
    """Range to capsules (segments ``a0``–``b0`` (m, 3) with ``radius`` (m,), apex-centred)."""
    a, e = cones.normals, cones.edges
    m, s = len(a0), len(a)
    dv = b0 - a0
    dd = np.einsum("mc,mc->m", dv, dv)
    ad = np.einsum("mc,mc->m", a0, dv)
    tau = np.clip(-ad / dd, 0.0, 1.0)
    ax = a0 + tau[:, None] * dv
    axn = np.linalg.norm(ax, axis=1)
    shrink = np.where(axn > radius, 1.0 - radius / np.where(axn > 0, axn, 1.0), 0.0)
    a_pt = ax * shrink[:, None]

    # C: rays against the lateral surface and the two end spheres.
    length = np.sqrt(dd)
    dh = dv / length[:, None]
    ed = np.einsum("skc,mc->msk", e, dh)
    e_perp = e[None] - ed[..., None] * dh[:, None, None, :]
    a_perp = a0 - np.einsum("mc,mc->m", a0, dh)[:, None] * dh
    qa = np.einsum("mskc,mskc->msk", e_perp, e_perp)
    qb = np.einsum("mskc,mc->msk", e_perp, a_perp)
    qc = (np.einsum("mc,mc->m", a_perp, a_perp) - radius**2)[:, None, None]
    disc = qb**2 - qa * qc
    ok = (qa > _EPS) & (disc >= 0.0)
    t_lat = (qb - np.sqrt(np.maximum(disc, 0.0))) / np.where(qa > _EPS, qa, 1.0)
    u = t_lat * ed - np.einsum("mc,mc->m", a0, dh)[:, None, None]
    ok &= (t_lat >= 0.0) & (u >= 0.0) & (u <= length[:, None, None])
    t_best = np.where(ok, t_lat, np.inf)
    for cen in (a0, b0):
        ec = np.einsum("skc,mc->msk", e, cen)
        dsc = ec**2 - (np.einsum("mc,mc->m", cen, cen) - radius**2)[:, None, None]
        t_sph = ec - np.sqrt(np.maximum(dsc, 0.0))
        sph_ok = (dsc >= 0.0) & (t_sph >= 0.0)
        t_best = np.where(sph_ok, np.minimum(t_best, t_sph), t_best)

    # B: in-plane nearest points (convex in the axis parameter), only where needed.
    b_d = np.full((m, s, 4), np.inf)
    b_pt = np.zeros((m, s, 4, 3))
    a_in = in_cone(np.broadcast_to(a_pt[:, None, None, :], (m, s, 1, 3)), a)[..., 0]
    need = (~a_in) & (np.linalg.norm(a_pt, axis=1) <= max_range)[:, None]
    mi, si = np.nonzero(need)
    if len(mi):
        pa = a[si]  # (K, 4, 3)
        p0, pd = a0[mi][:, None, :], dv[mi][:, None, :]
        r = radius[mi][:, None]
        h_a = np.einsum("kjc,kjc->kj", pa, np.broadcast_to(p0, pa.shape))
        h_d = np.einsum("kjc,kjc->kj", pa, np.broadcast_to(pd, pa.shape))
        s_aa = np.einsum("kc,kc->k", a0[mi], a0[mi])[:, None]
        s_ad = ad[mi][:, None]
        s_dd = dd[mi][:, None]
        flat = np.abs(h_d) < 1e-12
        shd = np.where(flat, 1.0, h_d)
        ta, tb = (-r - h_a) / shd, (r - h_a) / shd
        lo = np.where(
            flat, np.where(np.abs(h_a) <= r, 0.0, np.inf), np.maximum(0.0, np.minimum(ta, tb))
        )
        hi = np.where(
            flat, np.where(np.abs(h_a) <= r, 1.0, -np.inf), np.minimum(1.0, np.maximum(ta, tb))
        )
        feasible = lo <= hi
        lo = np.where(feasible, lo, 0.0)
        hi = np.where(feasible, hi, 0.0)

        ddq = 2.0 * (s_dd - h_d * h_d)

        def derivs(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            hh = h_a + t * h_d
            sq = np.sqrt(np.maximum(s_aa + 2.0 * t * s_ad + t * t * s_dd - hh * hh, 1e-30))
            dq = 2.0 * (s_ad + t * s_dd) - 2.0 * hh * h_d
            rad = np.sqrt(np.maximum(r * r - hh * hh, 1e-30))
            f1 = dq / (2.0 * sq) + hh * h_d / rad
            f2 = (
                ddq / (2.0 * sq)
                - dq * dq / (4.0 * sq**3)
                + h_d * h_d / rad * (1.0 + (hh / rad) ** 2)
            )
            return f1, f2

        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = -(s_ad - h_a * h_d) / np.where(ddq > 0.0, ddq / 2.0, 1.0)
        t = _newton_min(derivs, lo, hi, np.where(np.isfinite(t0), t0, 0.5 * (lo + hi)))
        hh = h_a + t * h_d
        sp = p0 + t[..., None] * pd
        cproj = sp - hh[..., None] * pa
        cn = np.linalg.norm(cproj, axis=-1)
        rho = np.sqrt(np.maximum(r * r - hh * hh, 0.0))
        scale = np.where(cn > rho, 1.0 - rho / np.where(cn > 0, cn, 1.0), 0.0)
        pts = cproj * scale[..., None]
        b_d[mi, si] = np.where(feasible, np.linalg.norm(pts, axis=-1), np.inf)
        b_pt[mi, si] = pts
    return _combine(a_pt, a, b_d, b_pt, t_best, e)
