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
parameter) solved by a safeguarded Newton iteration on its analytic derivative.

Pruning (exact, it never changes a result)
------------------------------------------
* **Support test.** ``K ∩ C ∩ B(max_range)`` is empty if, for some face ``j``,
  ``min a_j·x`` over a convex superset of ``K ∩ B(max_range)`` is ``> 0`` (the
  obstacle lies entirely outside that face's half-space). The superset is the
  cylinder cut to ``|z| <= max_range``, the capsule with its axis cut to the
  part within ``max_range + r`` of the apex, the box cut to the cube
  ``[-max_range, max_range]³``; its support function is closed form. Such
  (primitive, sensor) pairs get ``inf`` without further work.
* **Active faces only.** If ``A`` is not in ``C`` and ``x*`` lies in the relative
  interior of face ``j``, then ``a_j·A > 0``: otherwise moving from ``x*``
  towards ``A`` stays in ``K`` (convexity) and in ``C`` (no other face is
  active) and shortens ``‖x‖``. So ``B_j`` is computed only for faces with
  ``a_j·A > 0``, as one flat batch of (primitive, sensor, face) entries.
* **Running bound (``bound=``).** Every candidate is at least ``|A|`` away, so
  in range/boolean scans a pair whose ``|A|`` is not below the range already
  realised for that sensor (by walls, earlier primitive types or this batch's
  A/C candidates) cannot lower the sensor's minimum and is skipped. The
  per-sensor minimum stays exact; per-primitive values are then not complete.
  Targets scans keep the k smallest ranges per sensor instead: a pair whose
  ``|A|`` is above the k-th smallest realised upper bound of other primitives
  has k primitives strictly nearer and is skipped; the k nearest (values,
  points, and their order under a stable sort, ties included) stay exact.

Cost: numpy call overhead, not arithmetic, dominates at these sizes (a few
primitives, 6–8 sensors). Walls are therefore one closed-form batch, and a
handful of in-plane problems is solved one by one in Python floats
(``_*_in_plane_one``); larger batches use the vectorised twins
(``_*_in_plane``). Both run the same safeguarded Newton iteration.

All functions are vectorised over ``m`` primitives of one type and ``S``
sensors; they return distances ``(m, S)`` [m] (``inf`` where ``K ∩ C`` is
empty or, for the pruned pairs, beyond ``max_range``) and the minimising points
``(m, S, 3)`` in the apex-centred world frame (zeros where the distance is inf).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from safefly.radar.scan import SensorSpec

_EPS = 1e-12
_CONE_TOL = 1e-9
_MAX_ITERS = 60
# Up to this many 1-D problems per call are solved one by one in Python floats.
_SCALAR_MAX = 24
_BOX_AXES = np.array([0, 1, 2, 0, 1, 2])
_BOX_UNIT = np.eye(3)[_BOX_AXES]  # (6, 3): normal axis of each box face
_BOX_AXES.setflags(write=False)
_BOX_UNIT.setflags(write=False)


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
    gram : ndarray, shape (S, 4, 4)
        ``gram[s, j, i] = a_j·a_i`` (rotation invariant; computed when not given).
    both : ndarray, shape (2, S, 4, 3)
        ``normals`` and ``edges`` stacked (computed when not given), so that a
        rotation or a dot product with all of them is one matrix product.
    """

    normals: np.ndarray
    edges: np.ndarray
    gram: np.ndarray = field(default=None, repr=False, compare=False)  # type: ignore[assignment]
    both: np.ndarray = field(default=None, repr=False, compare=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.gram is None:
            g = np.einsum("sjc,sic->sji", self.normals, self.normals)
            g.setflags(write=False)
            object.__setattr__(self, "gram", g)
        if self.both is None:
            object.__setattr__(self, "both", np.stack([self.normals, self.edges]))

    def rotated(self, rotation: np.ndarray) -> Pyramids:
        """The same pyramids expressed in another frame, ``x' = rotation @ x``."""
        both = self.both @ rotation.T
        return Pyramids(both[0], both[1], self.gram, both)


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


def _clamp0(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``0`` clamped to ``[lo, hi]`` elementwise (``np.clip(0, lo, hi)`` without its overhead)."""
    return np.minimum(np.maximum(lo, 0.0), hi)


def in_cone(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Whether ``points`` (m, S, k, 3) lie in the cones ``normals`` (S, 4, 3); shape (m, S, k)."""
    side = np.einsum("mskc,sjc->mskj", points, normals)
    scale = 1.0 + np.linalg.norm(points, axis=-1)
    return np.all(side <= _CONE_TOL * scale[..., None], axis=-1)


def _faces(a_pt: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sides ``a_j·A`` (m, S, 4) of the nearest points ``a_pt`` (m, 3), and ``A in C`` (m, S)."""
    side = (a_pt @ normals.reshape(-1, 3).T).reshape(len(a_pt), *normals.shape[:2])
    scale = 1.0 + np.sqrt(np.einsum("mc,mc->m", a_pt, a_pt))
    return side, side.max(axis=2) <= _CONE_TOL * scale[:, None]


def _entries(
    relevant: np.ndarray, a_in: np.ndarray, side: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(primitive, sensor, face) indices that need the in-plane query ``B_j``."""
    need = (relevant & ~a_in)[..., None] & (side > 0.0)
    return np.nonzero(need)


def _need_faces(
    relevant: np.ndarray,
    a_in: np.ndarray,
    a_pt: np.ndarray,
    c_t: np.ndarray,
    bound: np.ndarray | None,
) -> np.ndarray:
    """Pairs (m, S) whose in-plane candidates may still matter for a sensor.

    Without ``bound`` every relevant pair. Every candidate of a pair is at least
    its nearest point ``|A|`` away, and every valid A or C candidate of this
    batch is an upper bound of its pair's range. With ``bound`` of shape (S,)
    (running minimum, range scans) a pair is skipped when ``|A|`` is not below
    the best range realised for its sensor: ``bound`` or any A or C candidate of
    this batch. With ``bound`` of shape (k, S) (the k smallest ranges realised
    so far, targets scans) a pair is skipped when ``|A|`` is above the k-th
    smallest of those and of this batch's per-pair upper bounds: at least k
    other primitives are then strictly nearer, so it cannot be among the k
    nearest (ties are kept, so a stable sort gives the same k nearest).
    """
    if bound is None:
        return relevant
    a_norm = np.sqrt(np.einsum("mc,mc->m", a_pt, a_pt))[:, None]
    if bound.ndim == 1:
        tight = np.minimum(bound, np.where(relevant[..., None], c_t, np.inf).min(axis=(0, 2)))
        tight = np.minimum(tight, np.where(relevant & a_in, a_norm, np.inf).min(axis=0))
        return relevant & (a_norm < tight)
    upper = np.minimum(
        np.where(relevant[..., None], c_t, np.inf).min(axis=2),
        np.where(relevant & a_in, a_norm, np.inf),
    )
    k = len(bound)
    return relevant & (a_norm <= k_smallest(np.concatenate([bound, upper]), k)[k - 1])


def k_smallest(values: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` smallest entries of each column of ``values`` (n, S), ``n >= k >= 1``.

    Returns shape (k, S): unordered except that the last row is each column's
    ``k``-th smallest (so it is also the row-wise maximum).
    """
    return np.partition(values, k - 1, axis=0)[:k]


def _entries_in_cone(pts: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Whether in-plane points ``pts`` (E, 3) lie in their cones ``normals`` (E, 4, 3)."""
    side = np.einsum("ec,ejc->ej", pts, normals)
    scale = 1.0 + np.sqrt(np.einsum("ec,ec->e", pts, pts))
    return side.max(axis=1) <= _CONE_TOL * scale


def _combine(
    relevant: np.ndarray,
    a_pt: np.ndarray,
    a_in: np.ndarray,
    entries: tuple[np.ndarray, np.ndarray, np.ndarray],
    b_d: np.ndarray,
    b_pt: np.ndarray,
    c_t: np.ndarray,
    edges: np.ndarray,
    with_points: bool,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Best of the candidates A (m, 3), B (E,) / (E, 3) at ``entries``, C (m, S, 4).

    Pairs that are not ``relevant`` (m, S) get ``inf`` and a zero point.
    """
    m, s = relevant.shape
    dist = np.empty((m, s, 9))
    ok_a = relevant & a_in
    dist[:, :, 0] = np.where(ok_a, np.sqrt(np.einsum("mc,mc->m", a_pt, a_pt))[:, None], np.inf)
    dist[:, :, 1:5] = np.inf
    mi, si, ji = entries
    if len(mi):
        dist[mi, si, 1 + ji] = b_d
    dist[:, :, 5:] = np.where(relevant[..., None], c_t, np.inf)
    if not with_points:
        return dist.min(axis=2), None
    pts = np.zeros((m, s, 9, 3))
    pts[:, :, 0] = a_pt[:, None, :]
    if len(mi):
        pts[mi, si, 1 + ji] = b_pt
    pts[:, :, 5:] = np.where(np.isfinite(c_t), c_t, 0.0)[..., None] * edges[None]
    k = np.argmin(dist, axis=2)
    ii, jj = np.indices((m, s), sparse=True)
    d = dist[ii, jj, k]
    p = np.where(np.isfinite(d)[..., None], pts[ii, jj, k], 0.0)
    return d, p


def _in_plane_batch(
    one: Callable[..., tuple[float, tuple[float, float, float]]], columns: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Run a scalar in-plane solver over the rows of ``columns`` (each (E,) or (E, k))."""
    rows = np.column_stack(columns).tolist()
    out = [one(*row) for row in rows]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out]).reshape(len(out), 3)


def _screen(relevant: np.ndarray, a_pt: np.ndarray, bound: np.ndarray | None) -> np.ndarray:
    """``relevant`` (m, S) without the pairs that ``bound`` rules out by ``|a_pt|`` (m, 3).

    Every candidate of a primitive is at least ``|A|`` away. ``bound`` (S,) is
    the per-sensor range already realised elsewhere [m]: pairs with ``|A|`` not
    below it cannot lower the sensor's minimum. ``bound`` (k, S) holds the k
    smallest ranges realised elsewhere, in any order (``inf`` where fewer):
    pairs with ``|A|`` above the largest of them cannot be among the k nearest.
    ``None``: no pruning.
    """
    if bound is None:
        return relevant
    a_norm = np.sqrt(np.einsum("mc,mc->m", a_pt, a_pt))[:, None]
    if bound.ndim == 1:
        return relevant & (a_norm < bound)
    return relevant & (a_norm <= bound.max(axis=0))


def _no_hits(shape: tuple[int, int], with_points: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """The result of a batch with no relevant pair: ``inf`` (m, S) and zero points (m, S, 3)."""
    return np.full(shape, np.inf), (np.zeros((*shape, 3)) if with_points else None)


def _finish(
    relevant: np.ndarray,
    a_pt: np.ndarray,
    a_in: np.ndarray,
    side: np.ndarray,
    c_t: np.ndarray,
    cones: Pyramids,
    columns: tuple[np.ndarray, ...],
    batch: Callable[..., tuple[np.ndarray, np.ndarray]],
    one: Callable[..., tuple[float, tuple[float, float, float]]] | None,
    bound: np.ndarray | None,
    with_points: bool,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Candidates B (in-plane nearest points of the active faces), then the best of A, B, C.

    Parameters
    ----------
    relevant : ndarray of bool, shape (m, S)
        Pairs that survived culling.
    a_pt : ndarray, shape (m, 3)
        Nearest point of each primitive to the apex (candidate A) [m].
    a_in : ndarray of bool, shape (m, S)
        Whether ``a_pt`` lies in each cone.
    side : ndarray, shape (m, S, 4)
        ``a_j·A`` per face (see :func:`_faces`).
    c_t : ndarray, shape (m, S, 4)
        Edge-ray entry distances (candidates C) [m], ``inf`` for a miss.
    cones : Pyramids
        The sensor cones.
    columns : tuple of ndarray
        Per-primitive arrays (leading axis m) that the in-plane solvers take
        after the plane normal; they are indexed by the entries' primitive.
    batch : callable
        Vectorised in-plane solver ``batch(normals (E, 3), *columns[mi])`` returning
        distances (E,) and points (E, 3).
    one : callable or None
        Its scalar twin in Python floats, used for at most ``_SCALAR_MAX``
        entries (``None``: always ``batch``).
    bound : ndarray, shape (S,) or (k, S), optional
        Running per-sensor minimum or k smallest ranges (see :func:`_need_faces`).
    with_points : bool
        Also return the minimising points.

    Returns
    -------
    dist : ndarray, shape (m, S)
    points : ndarray, shape (m, S, 3), or None
    """
    a = cones.normals
    entries = _entries(_need_faces(relevant, a_in, a_pt, c_t, bound), a_in, side)
    mi, si, ji = entries
    if len(mi):
        cols = [a[si, ji]] + [c[mi] for c in columns]
        if one is not None and len(mi) <= _SCALAR_MAX:
            b_d, b_pt = _in_plane_batch(one, cols)
        else:
            b_d, b_pt = batch(*cols)
        b_d = np.where(_entries_in_cone(b_pt, a[si]), b_d, np.inf)
    else:
        b_d, b_pt = np.zeros(0), np.zeros((0, 3))
    return _combine(relevant, a_pt, a_in, entries, b_d, b_pt, c_t, cones.edges, with_points)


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
        step_tol = tol * (1.0 + np.abs(x))
        small = np.abs(dx) <= step_tol
        ok = small | ((xn > a) & (xn < b) & (np.abs(dx) <= 0.5 * last))
        xn = np.where(ok, xn, 0.5 * (a + b))
        last = np.abs(xn - x)
        x = xn
        # Done when the Newton step or the bracket is below the tolerance.
        if (small | (b - a <= step_tol)).all():
            break
    return np.where(end_lo, lo, np.where(end_hi, hi, x))


def _newton_min_scalar(
    derivs: Callable[[float], tuple[float, float]],
    lo: float,
    hi: float,
    x0: float,
    tol: float = 1e-10,
) -> float:
    """:func:`_newton_min` for one scalar problem, in plain Python floats.

    Same bracket, rtsafe rule and stopping tests, but each problem stops on its
    own; for a handful of problems this is much cheaper than numpy calls.
    """
    if derivs(lo)[0] >= 0.0:
        return lo
    if derivs(hi)[0] <= 0.0:
        return hi
    a, b = lo, hi
    x = x0 if a < x0 < b else 0.5 * (a + b)
    last = b - a
    for _ in range(_MAX_ITERS):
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


# ----------------------------------------------------------------------------- half-spaces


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
    vals[:, :, 0] = np.where(na.max(axis=2) <= _CONE_TOL, 1.0, -np.inf)
    b_ok = (side.max(axis=3) <= _CONE_TOL) & (npp > _EPS)
    vals[:, :, 1:5] = np.where(b_ok, np.sqrt(np.maximum(npp, 0.0)), -np.inf)
    vals[:, :, 5:] = ne
    if with_points:
        k = np.argmax(vals, axis=2)
        ii, jj = np.indices((m, s), sparse=True)
        best = vals[ii, jj, k]
    else:
        best = vals.max(axis=2)
    hp = np.maximum(h, 0.0)[:, None]
    dist = np.where(best > _EPS, hp / np.maximum(best, _EPS), np.where(hp > 0.0, np.inf, 0.0))
    if not with_points:
        return dist, None
    # The minimising point: dist times the unit direction of the winning candidate.
    u = np.empty((m, s, 9, 3))
    u[:, :, 0] = n[:, None, :]
    u_face = n[:, None, None, :] - na[..., None] * cones.normals
    u[:, :, 1:5] = u_face / np.sqrt(np.maximum(npp, _EPS))[..., None]
    u[:, :, 5:] = cones.edges
    pts = np.where(np.isfinite(dist)[..., None], dist[..., None] * u[ii, jj, k], 0.0)
    return dist, pts


# ----------------------------------------------------------------------------- boxes


def _box_in_plane(pa: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point of ``box ∩ {x : pa·x = 0}`` to the origin, per entry.

    ``pa``, ``lo``, ``hi``: shapes (E, 3). It is the nearest over the six faces of
    the segments ``face ∩ plane``. Returns distances (E,) (``inf``: no
    intersection) and points (E, 3).
    """
    ak = pa[:, _BOX_AXES]  # (E, 6): plane normal's component along each face normal
    denom = 1.0 - ak**2
    ok_dir = denom > 1e-12
    sden = np.where(ok_dir, denom, 1.0)
    # Line face-plane ∩ sensor plane: foot point x0 (nearest to the origin) and direction d.
    foot = (_BOX_UNIT[None] - ak[..., None] * pa[:, None, :]) / sden[..., None]  # (E, 6, 3)
    value = np.concatenate([lo, hi], axis=1)  # (E, 6)
    x0 = value[..., None] * foot
    d = np.cross(_BOX_UNIT[None], pa[:, None, :]) / np.sqrt(sden)[..., None]
    lo_b = lo[:, None, :] - x0
    hi_b = hi[:, None, :] - x0
    small = np.abs(d) < 1e-12
    sd = np.where(small, 1.0, d)
    t1, t2 = lo_b / sd, hi_b / sd
    tol = 1e-9 * (1.0 + np.abs(x0))
    inside_slab = (lo_b <= tol) & (hi_b >= -tol)
    lam_lo = np.where(small, np.where(inside_slab, -np.inf, np.inf), np.minimum(t1, t2)).max(-1)
    lam_hi = np.where(small, np.where(inside_slab, np.inf, -np.inf), np.maximum(t1, t2)).min(-1)
    feasible = ok_dir & (lam_lo <= lam_hi)
    lam = np.where(feasible, _clamp0(lam_lo, lam_hi), 0.0)
    seg_pt = x0 + lam[..., None] * d
    seg_d = np.where(feasible, np.sqrt(np.einsum("efc,efc->ef", seg_pt, seg_pt)), np.inf)
    f = np.argmin(seg_d, axis=1)
    rows = np.arange(len(f))
    return seg_d[rows, f], seg_pt[rows, f]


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
    ``inf``. ``with_points`` and ``bound`` as in :func:`cylinder_ranges`.
    """
    a, e = cones.normals, cones.edges
    a_pt = _clamp0(lo, hi)
    side, a_in = _faces(a_pt, a)
    # Support test on the box cut to the cube |x_i| <= max_range.
    lo_c, hi_c = np.maximum(lo, -max_range), np.minimum(hi, max_range)
    af = a.reshape(-1, 3)
    low_sup = np.minimum(lo_c[:, None, :] * af[None], hi_c[:, None, :] * af[None]).sum(axis=2)
    relevant = (low_sup.reshape(side.shape).max(axis=2) <= _CONE_TOL * (1.0 + max_range)) & (
        np.all(lo_c <= hi_c, axis=1) & (np.sqrt(np.einsum("mc,mc->m", a_pt, a_pt)) <= max_range)
    )[:, None]
    relevant = _screen(relevant, a_pt, bound)
    if not relevant.any():
        return _no_hits(relevant.shape, with_points)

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

    return _finish(
        relevant, a_pt, a_in, side, c_t, cones, (lo, hi), _box_in_plane, None, bound, with_points
    )


# ----------------------------------------------------------------------------- cylinders


def _cyl_derivs(
    k: float, cn: float, ct: float, r2: float, kk: float, k2r2: float, z: float
) -> tuple[float, float]:
    """First and second derivative of the squared in-plane distance at height ``z``.

    Scalar twin of ``derivs`` in :func:`_cylinder_in_plane` (same parameters).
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


def _cylinder_in_plane(
    pa: np.ndarray,
    c: np.ndarray,
    r: np.ndarray,
    lo_z: np.ndarray,
    hi_z: np.ndarray,
    a_xy: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point of ``cylinder ∩ {x : pa·x = 0}`` to the origin, per entry.

    Parameters
    ----------
    pa : ndarray, shape (E, 3)
        Unit plane normals.
    c : ndarray, shape (E, 2)
        Cylinder axes relative to the origin [m].
    r, lo_z, hi_z : ndarray, shape (E,)
        Radii and ``(z0, z1)`` relative to the origin [m].
    a_xy : ndarray, shape (E, 2)
        The origin's nearest point of the cylinder's cross-section disc [m]
        (for horizontal planes).

    Returns
    -------
    dist : ndarray, shape (E,)
        ``inf`` where the plane misses the cylinder.
    points : ndarray, shape (E, 3)
    """
    axy = np.hypot(pa[:, 0], pa[:, 1])
    tilted = axy > 1e-9
    saxy = np.where(tilted, axy, 1.0)
    # In-plane coordinates: height zeta and the horizontal offset lam along th;
    # a point is sig(zeta)·nh + lam·th + zeta·ez with sig = k·zeta.
    nh = pa[:, :2] / saxy[:, None]
    th = np.stack([-nh[:, 1], nh[:, 0]], axis=1)
    k = -pa[:, 2] / saxy
    cn = np.einsum("ec,ec->e", nh, c)
    ct = np.einsum("ec,ec->e", th, c)
    flat_k = np.abs(k) < 1e-12
    sk = np.where(flat_k, 1.0, k)
    za, zb = (cn - r) / sk, (cn + r) / sk
    in_band = np.abs(cn) <= r
    lo = np.where(flat_k, np.where(in_band, lo_z, np.inf), np.maximum(lo_z, np.minimum(za, zb)))
    hi = np.where(flat_k, np.where(in_band, hi_z, -np.inf), np.minimum(hi_z, np.maximum(za, zb)))
    feasible = tilted & (lo <= hi)
    lo = np.where(feasible, lo, 0.0)
    hi = np.where(feasible, hi, 0.0)
    r2 = r * r
    kk = k * k + 1.0
    k2r2 = k * k * r2

    def chord(zeta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u = k * zeta - cn
        w = np.sqrt(np.maximum(r2 - u * u, 0.0))
        return u, w, _clamp0(ct - w, ct + w)

    def derivs(zeta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u, w, lam = chord(zeta)
        sw = np.maximum(w, 1e-15)
        sgn = (ct - w > 0.0).astype(float) - (ct + w < 0.0)
        d1 = sgn * u * k / sw
        return kk * zeta + lam * d1, kk + d1 * d1 + lam * sgn * k2r2 / sw**3

    zeta = _newton_min(derivs, lo, hi, _clamp0(lo, hi))
    _, _, lam = chord(zeta)
    xy = (k * zeta)[:, None] * nh + lam[:, None] * th
    pts = np.concatenate([xy, zeta[:, None]], axis=1)
    # Horizontal plane (z = 0 through the apex): nearest point of the disc at z = 0.
    flat = (~tilted) & (lo_z <= 0.0) & (hi_z >= 0.0)
    pts = np.where(flat[:, None], np.concatenate([a_xy, np.zeros((len(a_xy), 1))], axis=1), pts)
    dist = np.where(feasible | flat, np.sqrt(np.einsum("ec,ec->e", pts, pts)), np.inf)
    return dist, pts


def _cylinder_in_plane_one(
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
) -> tuple[float, tuple[float, float, float]]:
    """:func:`_cylinder_in_plane` for one entry, in Python floats.

    ``(pax, pay, paz)`` plane normal, ``(cx, cy)`` axis, ``r`` radius,
    ``(lo_z, hi_z)`` heights, ``(nx, ny)`` nearest point of the cross-section
    disc. Returns the distance (``inf``: no intersection) and the point.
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
    derivs = partial(_cyl_derivs, k, cn, ct, r2, k * k + 1.0, k * k * r2)
    zeta = _newton_min_scalar(derivs, lo, hi, min(max(lo, 0.0), hi))
    u = k * zeta - cn
    w = math.sqrt(max(r2 - u * u, 0.0))
    lam = min(max(ct - w, 0.0), ct + w)
    sig = k * zeta
    pt = (sig * nhx - lam * nhy, sig * nhy + lam * nhx, zeta)
    return math.sqrt(pt[0] ** 2 + pt[1] ** 2 + zeta * zeta), pt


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
        sensor's k nearest are skipped (inf or a value above the k-th nearest).
        The k nearest of this and the other results, with their points and
        their order under a stable sort, stay exact.
    """
    a, e = cones.normals, cones.edges
    z0, z1 = z[:, 0], z[:, 1]
    rho = np.hypot(center[:, 0], center[:, 1])
    shrink = np.where(rho > radius, 1.0 - radius / np.where(rho > 0, rho, 1.0), 0.0)
    a_xy = center * shrink[:, None]
    a_pt = np.concatenate([a_xy, _clamp0(z0, z1)[:, None]], axis=1)
    side, a_in = _faces(a_pt, a)
    # Support test on the cylinder cut to |z| <= max_range.
    zl, zh = np.maximum(z0, -max_range), np.minimum(z1, max_range)
    af = a.reshape(-1, 3)
    low_sup = (
        center @ af[:, :2].T
        - radius[:, None] * np.hypot(af[:, 0], af[:, 1])[None]
        + np.minimum(zl[:, None] * af[None, :, 2], zh[:, None] * af[None, :, 2])
    ).reshape(side.shape)
    relevant = (low_sup.max(axis=2) <= _CONE_TOL * (1.0 + max_range)) & (
        (zl <= zh) & (np.sqrt(np.einsum("mc,mc->m", a_pt, a_pt)) <= max_range)
    )[:, None]
    relevant = _screen(relevant, a_pt, bound)
    if not relevant.any():
        return _no_hits(relevant.shape, with_points)

    # C: rays against the lateral surface and the two caps.
    exy = e[..., :2]
    qa = np.einsum("skc,skc->sk", exy, exy)[None]
    qb = np.einsum("skc,mc->msk", exy, center)
    qc = (rho**2 - radius**2)[:, None, None]
    disc = qb**2 - qa * qc
    lat_ok = (qa > _EPS) & (disc >= 0.0)
    t_lat = (qb - np.sqrt(np.maximum(disc, 0.0))) / np.where(qa > _EPS, qa, 1.0)
    ez = e[..., 2]
    zt = t_lat * ez[None]
    lat_ok &= (t_lat >= 0.0) & (zt >= z0[:, None, None]) & (zt <= z1[:, None, None])
    t_best = np.where(lat_ok, t_lat, np.inf)
    # Both caps at once: axis 0 is (bottom, top).
    ez_ok = np.abs(ez) > _EPS
    t_cap = z.T[:, :, None, None] / np.where(ez_ok, ez, 1.0)  # (2, m, S, 4)
    off = t_cap[..., None] * exy - center[:, None, None, :]
    cap_ok = (
        ez_ok
        & (t_cap >= 0.0)
        & (np.einsum("nmskc,nmskc->nmsk", off, off) <= (radius**2)[:, None, None])
    )
    t_best = np.minimum(t_best, np.where(cap_ok, t_cap, np.inf).min(axis=0))

    columns = (center, radius, z0, z1, a_xy)
    solvers = (_cylinder_in_plane, _cylinder_in_plane_one)
    return _finish(relevant, a_pt, a_in, side, t_best, cones, columns, *solvers, bound, with_points)


# ----------------------------------------------------------------------------- capsules


def _seg_derivs(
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

    Scalar twin of ``derivs`` in :func:`_segment_in_plane` (same parameters).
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


def _segment_in_plane(
    pa: np.ndarray, p0: np.ndarray, pd: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point of ``capsule ∩ {x : pa·x = 0}`` to the origin, per entry.

    ``pa`` unit plane normals (E, 3); the capsule has axis ``p0 + t·pd``,
    ``t in [0, 1]`` (E, 3) and radius ``r`` (E,). The cross-section at axis
    parameter ``t`` is a disc; its distance to the origin is convex in ``t``.
    Returns distances (E,) (``inf``: no intersection) and points (E, 3).
    """
    h_a = np.einsum("ec,ec->e", pa, p0)
    h_d = np.einsum("ec,ec->e", pa, pd)
    s_aa = np.einsum("ec,ec->e", p0, p0)
    s_ad = np.einsum("ec,ec->e", p0, pd)
    s_dd = np.einsum("ec,ec->e", pd, pd)
    flat = np.abs(h_d) < 1e-12
    shd = np.where(flat, 1.0, h_d)
    ta, tb = (-r - h_a) / shd, (r - h_a) / shd
    in_band = np.abs(h_a) <= r
    lo = np.where(flat, np.where(in_band, 0.0, np.inf), np.maximum(0.0, np.minimum(ta, tb)))
    hi = np.where(flat, np.where(in_band, 1.0, -np.inf), np.minimum(1.0, np.maximum(ta, tb)))
    feasible = lo <= hi
    lo = np.where(feasible, lo, 0.0)
    hi = np.where(feasible, hi, 0.0)
    r2 = r * r
    ddq = 2.0 * (s_dd - h_d * h_d)
    hd2 = h_d * h_d

    def derivs(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        hh = h_a + t * h_d
        sq = np.sqrt(np.maximum(s_aa + 2.0 * t * s_ad + t * t * s_dd - hh * hh, 1e-30))
        dq = 2.0 * (s_ad + t * s_dd - hh * h_d)
        rad2 = np.maximum(r2 - hh * hh, 1e-30)
        rad = np.sqrt(rad2)
        f1 = dq / (2.0 * sq) + hh * h_d / rad
        f2 = ddq / (2.0 * sq) - dq * dq / (4.0 * sq**3) + hd2 / rad * (1.0 + hh * hh / rad2)
        return f1, f2

    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = -(s_ad - h_a * h_d) / np.where(ddq > 0.0, ddq / 2.0, 1.0)
    t0 = np.where(np.isfinite(t0), t0, 0.5 * (lo + hi))
    t = _newton_min(derivs, lo, hi, t0)
    hh = h_a + t * h_d
    cproj = p0 + t[:, None] * pd - hh[:, None] * pa
    cn = np.sqrt(np.einsum("ec,ec->e", cproj, cproj))
    rho = np.sqrt(np.maximum(r2 - hh * hh, 0.0))
    scale = np.where(cn > rho, 1.0 - rho / np.where(cn > 0, cn, 1.0), 0.0)
    pts = cproj * scale[:, None]
    return np.where(feasible, np.sqrt(np.einsum("ec,ec->e", pts, pts)), np.inf), pts


def _segment_in_plane_one(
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
) -> tuple[float, tuple[float, float, float]]:
    """:func:`_segment_in_plane` for one entry, in Python floats.

    ``(pax, pay, paz)`` plane normal, ``(x0, y0, z0) + t·(dx, dy, dz)`` the axis,
    ``r`` the radius. Returns the distance (``inf``: no intersection) and the point.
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
    t0 = -(s_ad - h_a * h_d) / (0.5 * ddq) if ddq > 0.0 else 0.5 * (lo + hi)
    derivs = partial(_seg_derivs, h_a, h_d, s_aa, s_ad, s_dd, r2, ddq, h_d * h_d)
    t = _newton_min_scalar(derivs, lo, hi, t0)
    hh = h_a + t * h_d
    cx, cy, cz = x0 + t * dx - hh * pax, y0 + t * dy - hh * pay, z0 + t * dz - hh * paz
    cn = math.sqrt(cx * cx + cy * cy + cz * cz)
    rho = math.sqrt(max(r2 - hh * hh, 0.0))
    scale = 1.0 - rho / cn if cn > rho else 0.0
    return max(cn - rho, 0.0), (cx * scale, cy * scale, cz * scale)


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
    ``with_points`` and ``bound`` as in :func:`cylinder_ranges`.
    """
    a, e = cones.normals, cones.edges
    dv = b0 - a0
    dd = np.einsum("mc,mc->m", dv, dv)
    ad = np.einsum("mc,mc->m", a0, dv)
    aa = np.einsum("mc,mc->m", a0, a0)
    tau = np.minimum(np.maximum(-ad / dd, 0.0), 1.0)
    ax = a0 + tau[:, None] * dv
    axn = np.sqrt(np.einsum("mc,mc->m", ax, ax))
    shrink = np.where(axn > radius, 1.0 - radius / np.where(axn > 0, axn, 1.0), 0.0)
    a_pt = ax * shrink[:, None]
    side, a_in = _faces(a_pt, a)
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
    relevant = (low_sup.max(axis=2) <= _CONE_TOL * (1.0 + max_range)) & (
        (disc >= 0.0) & (t_lo <= t_hi) & (axn - radius <= max_range)
    )[:, None]
    relevant = _screen(relevant, a_pt, bound)
    if not relevant.any():
        return _no_hits(relevant.shape, with_points)

    # C: rays against the lateral surface and the two end spheres.
    length = np.sqrt(dd)
    dh = dv / length[:, None]
    ed = np.einsum("skc,mc->msk", e, dh)
    e_perp = e[None] - ed[..., None] * dh[:, None, None, :]
    a0_dh = np.einsum("mc,mc->m", a0, dh)
    a_perp = a0 - a0_dh[:, None] * dh
    qa = np.einsum("mskc,mskc->msk", e_perp, e_perp)
    qb = np.einsum("mskc,mc->msk", e_perp, a_perp)
    qc = (np.einsum("mc,mc->m", a_perp, a_perp) - radius**2)[:, None, None]
    disc_r = qb**2 - qa * qc
    ok = (qa > _EPS) & (disc_r >= 0.0)
    t_lat = (qb - np.sqrt(np.maximum(disc_r, 0.0))) / np.where(qa > _EPS, qa, 1.0)
    u = t_lat * ed - a0_dh[:, None, None]
    ok &= (t_lat >= 0.0) & (u >= 0.0) & (u <= length[:, None, None])
    t_best = np.where(ok, t_lat, np.inf)
    # Both end spheres at once: axis 0 is (a0, b0).
    ends = np.stack([a0, b0])  # (2, m, 3)
    ec = (ends @ e.reshape(-1, 3).T).reshape(2, len(a0), *e.shape[:2])
    dsc = ec**2 - (np.einsum("nmc,nmc->nm", ends, ends) - radius**2)[..., None, None]
    t_sph = ec - np.sqrt(np.maximum(dsc, 0.0))
    sph_ok = (dsc >= 0.0) & (t_sph >= 0.0)
    t_best = np.minimum(t_best, np.where(sph_ok, t_sph, np.inf).min(axis=0))

    columns = (a0, dv, radius)
    solvers = (_segment_in_plane, _segment_in_plane_one)
    return _finish(relevant, a_pt, a_in, side, t_best, cones, columns, *solvers, bound, with_points)
