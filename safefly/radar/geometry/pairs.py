"""What all primitives share: the per-pair driver, the cone test and the safeguarded Newton.

A primitive module's compiled kernel computes, for its ``m`` primitives and the
``S`` sensors, the nearest points ``A`` and which pairs survive the support test;
:func:`solve_pairs` then solves the surviving pairs one by one, asking the module
only for its two scalar sub-queries (edge-ray entry and in-plane nearest point).
Those are handed to it as compiled functions; :func:`solve_pairs` and
:func:`newton_min` take function arguments and are therefore inlined into each
kernel that calls them (numba's ``inline="always"``), which keeps the kernels
cacheable.

The kernels here and in the primitive modules are compiled by :data:`safefly.jit.jit`
(numpy's error model, cached; see :mod:`safefly.jit`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from safefly.jit import jit, jit_inline
from safefly.radar.geometry.cones import Pyramids

EPS = 1e-12
CONE_TOL = 1e-9
MAX_ITERS = 60
NEWTON_TOL = 1e-10


def kernel_ranges(
    kernel: Callable,
    args: tuple[np.ndarray, ...],
    cones: Pyramids,
    max_range: float,
    with_points: bool,
    bound: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Run a primitive type's compiled kernel on ``args`` and the ``cones``.

    Parameters
    ----------
    kernel : compiled function
        ``kernel(*args, normals, edges, max_range, limit, running)`` returning the
        distances (m, S) and the points (m, S, 3) [m].
    args : tuple of ndarray
        The primitives' apex-centred parameters.
    cones : Pyramids
        The sensor cones.
    max_range : float
        Sensor range [m].
    with_points : bool
        Return the points (else ``None``).
    bound : ndarray, shape (S,) or (k, S), or None
        As in :func:`~safefly.radar.geometry.cylinder.cylinder_ranges` [m]; it
        becomes the ``limit`` of :func:`solve_pairs`: a copy of a running bound
        (shape (S,)), the largest of the k smallest ranges per sensor, or ``inf``.
    """
    if bound is None:
        limit, running = np.full(len(cones.normals), np.inf), False
    elif bound.ndim == 1:
        limit, running = np.array(bound, dtype=float), True
    else:
        limit, running = np.ascontiguousarray(bound.max(axis=0), dtype=float), False
    dist, points = kernel(*args, cones.normals, cones.edges, float(max_range), limit, running)
    return dist, (points if with_points else None)


@jit
def pair_arrays(m: int, s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Empty nearest points ``A`` (m, 3), their norms (m,) and a ``relevant`` mask (m, S)."""
    return np.empty((m, 3)), np.empty(m), np.zeros((m, s), dtype=np.bool_)


@jit_inline
def solve_pairs(
    relevant: np.ndarray,
    a_pt: np.ndarray,
    a_norm: np.ndarray,
    normals: np.ndarray,
    edges: np.ndarray,
    rows: np.ndarray,
    ray: Callable,
    in_plane: Callable,
    limit: np.ndarray,
    running: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Best of the candidates A, B_j and C_k for every relevant (primitive, sensor) pair.

    Parameters
    ----------
    relevant : ndarray of bool, shape (m, S)
        Pairs that survived the support test (and are within range).
    a_pt : ndarray, shape (m, 3)
        Nearest point of each primitive to the apex (candidate A) [m].
    a_norm : ndarray, shape (m,)
        Its norm [m].
    normals, edges : ndarray, shape (S, 4, 3)
        The sensor cones' face normals and edge rays.
    rows : ndarray, shape (m, c)
        One row of precomputed values per primitive, in the layout its type's
        ``ray`` and ``in_plane`` read.
    ray : compiled function
        ``ray(row, ex, ey, ez)``: distance along the unit ray ``e`` to the
        primitive (``inf``: miss) [m].
    in_plane : compiled function
        ``in_plane(row, ax, ay, az)``: nearest point of the primitive in the plane
        ``a·x = 0`` and its norm, as ``(distance, (x, y, z))`` (``inf``: no
        intersection) [m].
    limit : ndarray, shape (S,)
        Per-sensor limit [m] (see :func:`kernel_ranges`). A pair whose ``|A|`` is
        above it is skipped; with ``running`` also one whose ``|A|`` equals it,
        and it is lowered to every range found (pairs in row-major order), so
        the per-sensor minimum stays exact. Modified in place.
    running : bool
        See ``limit``.

    Returns
    -------
    dist : ndarray, shape (m, S)
        ``inf`` for pairs that are not relevant or skipped [m].
    points : ndarray, shape (m, S, 3)
        The minimising points, zeros where ``dist`` is inf [m].
    """
    m, s = relevant.shape
    dist = np.full((m, s), np.inf)
    pts = np.zeros((m, s, 3))
    sd = np.empty(4)
    for i in range(m):
        an = a_norm[i]
        row = rows[i]
        for k in range(s):
            if not relevant[i, k] or (an >= limit[k] if running else an > limit[k]):
                continue
            nk = normals[k]
            ax, ay, az = a_pt[i, 0], a_pt[i, 1], a_pt[i, 2]
            for j in range(4):
                sd[j] = ax * nk[j, 0] + ay * nk[j, 1] + az * nk[j, 2]  # a_j·A
            if max(sd[0], sd[1], sd[2], sd[3]) <= CONE_TOL * (1.0 + an):
                d, px, py, pz = an, ax, ay, az
            else:
                d, px, py, pz = math.inf, 0.0, 0.0, 0.0
                for j in range(4):
                    if sd[j] > 0.0:
                        bd, bp = in_plane(row, nk[j, 0], nk[j, 1], nk[j, 2])
                        if bd < d and in_cone(bp[0], bp[1], bp[2], bd, nk):
                            d, px, py, pz = bd, bp[0], bp[1], bp[2]
                for j in range(4):
                    ex, ey, ez = edges[k, j, 0], edges[k, j, 1], edges[k, j, 2]
                    t = ray(row, ex, ey, ez)
                    if t < d:
                        d, px, py, pz = t, t * ex, t * ey, t * ez
            if d == math.inf:
                continue
            dist[i, k] = d
            pts[i, k, 0], pts[i, k, 1], pts[i, k, 2] = px, py, pz
            if running and d < limit[k]:
                limit[k] = d
    return dist, pts


@jit
def in_cone(x: float, y: float, z: float, norm: float, normals: np.ndarray) -> bool:
    """Whether the point ``(x, y, z)`` [m] with norm ``norm`` is in the cone ``normals`` (4, 3)."""
    tol = CONE_TOL * (1.0 + norm)
    for j in range(4):
        if normals[j, 0] * x + normals[j, 1] * y + normals[j, 2] * z > tol:
            return False
    return True


@jit_inline
def newton_min(
    derivs: Callable, params: tuple[float, ...], lo: float, hi: float, x0: float
) -> float:
    """Minimiser of a convex 1-D function on ``[lo, hi]``: Newton safeguarded by bisection.

    ``derivs(params, x)`` returns the first and second derivatives at ``x``. An
    end point is returned directly when the derivative does not change sign
    there. The bracket keeps ``f'(a) < 0 <= f'(b)``; a Newton step is taken only
    if it stays in the bracket and at least halves the previous step (rtsafe's
    rule), otherwise the bracket is bisected. It stops when the Newton step or
    the bracket is below ``NEWTON_TOL·(1 + |x|)``.
    """
    if derivs(params, lo)[0] >= 0.0:
        return lo
    if derivs(params, hi)[0] <= 0.0:
        return hi
    a, b = lo, hi
    x = x0 if a < x0 < b else 0.5 * (a + b)
    last = b - a
    for _ in range(MAX_ITERS):
        g1, g2 = derivs(params, x)
        if g1 < 0.0:
            a = x
        else:
            b = x
        step_tol = NEWTON_TOL * (1.0 + abs(x))
        dx = g1 / g2 if g2 > 0.0 and math.isfinite(g2) else math.inf
        if abs(dx) <= step_tol:
            return x - dx
        xn = x - dx
        if not (a < xn < b and abs(dx) <= 0.5 * last):
            xn = 0.5 * (a + b)
        last = abs(xn - x)
        x = xn
        if b - a <= step_tol:
            break
    return x
