"""What all primitives share: nearest-point sides, culling, the per-pair driver, Newton.

A primitive module computes, vectorised over its ``m`` primitives and the ``S``
sensors, the nearest points ``A`` and which pairs survive the support test; then
:func:`solve_pairs` runs the few surviving pairs one by one in Python floats,
asking the module only for its two scalar sub-queries (edge-ray entry and
in-plane nearest point).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from safefly.radar.geometry.cones import Pyramids

EPS = 1e-12
CONE_TOL = 1e-9
MAX_ITERS = 60

Point = tuple[float, float, float]
RayEntry = Callable[[int, Sequence[float]], float]
"""``ray(i, e)``: distance along the unit ray ``e`` to primitive ``i`` (``inf``: miss)."""
InPlane = Callable[[int, Sequence[float]], tuple[float, Point]]
"""``in_plane(i, a)``: nearest point of primitive ``i`` in the plane ``a·x = 0``, and its norm."""


def clamp0(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``0`` clamped to ``[lo, hi]`` elementwise (``np.clip(0, lo, hi)`` without its overhead)."""
    return np.minimum(np.maximum(lo, 0.0), hi)


def faces(a_pt: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Sides ``a_j·A`` (m, S, 4) of the nearest points ``a_pt`` (m, 3) for cones ``normals``."""
    return (a_pt @ normals.reshape(-1, 3).T).reshape(len(a_pt), *normals.shape[:2])


def k_smallest(values: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` smallest entries of each column of ``values`` (n, S), ``n >= k >= 1``.

    Returns shape (k, S): unordered except that the last row is each column's
    ``k``-th smallest (so it is also the row-wise maximum).
    """
    return np.partition(values, k - 1, axis=0)[:k]


def no_hits(shape: tuple[int, int], with_points: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """The result of a batch with no relevant pair: ``inf`` (m, S) and zero points (m, S, 3)."""
    return np.full(shape, np.inf), (np.zeros((*shape, 3)) if with_points else None)


def solve_pairs(
    relevant: np.ndarray,
    a_pt: np.ndarray,
    a_norm: np.ndarray,
    side: np.ndarray,
    cones: Pyramids,
    ray: RayEntry,
    in_plane: InPlane,
    bound: np.ndarray | None,
    with_points: bool,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Best of the candidates A, B_j and C_k for every relevant (primitive, sensor) pair.

    Parameters
    ----------
    relevant : ndarray of bool, shape (m, S)
        Pairs that survived the support test (and are within range).
    a_pt : ndarray, shape (m, 3)
        Nearest point of each primitive to the apex (candidate A) [m].
    a_norm : ndarray, shape (m,)
        Its norm [m].
    side : ndarray, shape (m, S, 4)
        ``a_j·A`` per face (see :func:`faces`).
    cones : Pyramids
        The sensor cones.
    ray, in_plane : callable
        The primitive type's scalar sub-queries (see :data:`RayEntry`, :data:`InPlane`).
    bound : ndarray, shape (S,) or (k, S), optional
        Shape (S,): per-sensor range already realised elsewhere [m]; a pair whose
        ``|A|`` is not below it, or below the range of an earlier pair of the same
        sensor, is skipped (the per-sensor minimum stays exact). Shape (k, S): the
        k smallest ranges of other primitives, in any order (``inf`` where fewer);
        pairs whose ``|A|`` is above the largest are skipped (the k nearest stay
        exact). ``None``: every relevant pair in full.
    with_points : bool
        Also return the minimising points.

    Returns
    -------
    dist : ndarray, shape (m, S)
        ``inf`` for pairs that are not relevant or skipped.
    points : ndarray, shape (m, S, 3), or None
        Zeros where ``dist`` is inf.
    """
    m, s = relevant.shape
    best: list[float] | None = None
    if bound is not None:
        if bound.ndim == 1:
            relevant = relevant & (a_norm[:, None] < bound)
            best = bound.tolist()
        else:
            relevant = relevant & (a_norm[:, None] <= bound.max(axis=0))
    dist = np.full((m, s), np.inf)
    pts = np.zeros((m, s, 3)) if with_points else None
    mi, si = np.nonzero(relevant)
    if not len(mi):
        return dist, pts
    normals = cones.normals.tolist()
    edges = cones.edges.tolist()
    a_rows = a_pt.tolist()
    a_norms = a_norm.tolist()
    sides = side.tolist()
    for i, k in zip(mi.tolist(), si.tolist(), strict=True):
        an = a_norms[i]
        if best is not None and an >= best[k]:
            continue
        sd = sides[i][k]
        if max(sd) <= CONE_TOL * (1.0 + an):
            d, p = an, a_rows[i]
        else:
            d, p = math.inf, (0.0, 0.0, 0.0)
            nk = normals[k]
            for j in range(4):
                if sd[j] > 0.0:
                    bd, bp = in_plane(i, nk[j])
                    if bd < d and in_cone(bp, bd, nk):
                        d, p = bd, bp
            for e in edges[k]:
                t = ray(i, e)
                if t < d:
                    d, p = t, (t * e[0], t * e[1], t * e[2])
        if d == math.inf:
            continue
        dist[i, k] = d
        if pts is not None:
            pts[i, k] = p
        if best is not None and d < best[k]:
            best[k] = d
    return dist, pts


def in_cone(p: Sequence[float], norm: float, normals: Sequence[Sequence[float]]) -> bool:
    """Whether the point ``p`` with norm ``norm`` lies in the cone of the four ``normals``."""
    x, y, z = p
    tol = CONE_TOL * (1.0 + norm)
    return all(a[0] * x + a[1] * y + a[2] * z <= tol for a in normals)


def newton_min(
    derivs: Callable[[float], tuple[float, float]],
    lo: float,
    hi: float,
    x0: float,
    tol: float = 1e-10,
) -> float:
    """Minimiser of a convex 1-D function on ``[lo, hi]``: Newton safeguarded by bisection.

    ``derivs(x)`` returns the first and second derivatives. An end point is
    returned directly when the derivative does not change sign there. The
    bracket keeps ``f'(a) < 0 <= f'(b)``; a Newton step is taken only if it stays
    in the bracket and at least halves the previous step (rtsafe's rule),
    otherwise the bracket is bisected. It stops when the Newton step or the
    bracket is below ``tol·(1 + |x|)``.
    """
    if derivs(lo)[0] >= 0.0:
        return lo
    if derivs(hi)[0] <= 0.0:
        return hi
    a, b = lo, hi
    x = x0 if a < x0 < b else 0.5 * (a + b)
    last = b - a
    for _ in range(MAX_ITERS):
        g1, g2 = derivs(x)
        if g1 < 0.0:
            a = x
        else:
            b = x
        step_tol = tol * (1.0 + abs(x))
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
