"""A small grid re-planner on the known map plus the local radar map.

When the straight segment from the drone to its goal comes closer than ``clearance`` to a
known surface or to a local-map point, :meth:`GridPlanner.plan` searches a 26-connected
voxel grid (:func:`scipy.sparse.csgraph.dijkstra`) over a horizontal slab that spans the
drone's and the goal's heights. The floor is not an obstacle for the planner (take-off and
landing start and end on it); walls, roof, known obstacles and local points are.

The search is clearance-aware rather than a hard cut at a generous margin:

* a voxel is usable when its body clearance is at least ``clearance − node_slack`` (the
  hard minimum; the small slack lets the grid find gaps just ``clearance`` wide);
* a step costs its length times ``1 + weight·(deficit/prefer)²``, where ``deficit`` is how
  far the voxel's clearance falls short of ``clearance + prefer`` (capped at ``prefer``), so
  the path keeps to the middle of wide gaps and takes a narrow one only when going around
  costs more;
* the grid path is then smoothed by clearance-preserving shortcuts (a straight segment
  replaces a run of vertices only if it keeps at least the clearance that run had, or the
  preferred clearance) and resampled at the voxel spacing;
* :meth:`GridPlanner.lookahead` returns the farthest path vertex within ``horizon`` that the
  drone can fly to in a straight line under the same rule.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from safefly.defaults import RADIUS
from safefly.errors import InputError
from safefly.jit import jit
from safefly.validation import check_numbers

_OFFSETS = np.array(
    [
        (i, j, k)
        for i in (-1, 0, 1)
        for j in (-1, 0, 1)
        for k in (-1, 0, 1)
        if (i, j, k) != (0, 0, 0)
    ]
)
_EPS = 1e-6


@dataclass(frozen=True)
class PlannerConfig:
    """Parameters of :class:`GridPlanner`.

    Attributes
    ----------
    clearance : float
        Smallest body clearance a planned path keeps to every known surface and local
        point [m] (``d_safe`` plus a margin, so the lower layers rarely have to intervene).
    radius : float
        Body radius [m].
    cell : float
        Voxel edge [m].
    slab : float
        The grid spans the drone's and the goal's heights plus this much above and below [m].
    step : float
        Sample spacing of straight-segment checks [m].
    climb_cost : float
        Cost factor of vertical grid moves (> 1: go around at the same height rather than
        over or under, as an inspection at a set level should).
    horizon : float
        Farthest path vertex tried as the lookahead waypoint [m].
    prefer : float
        Clearance beyond ``clearance`` the path cost still rewards [m]: a voxel with
        clearance ``≥ clearance + prefer`` costs its plain length.
    weight : float
        Cost factor of a voxel right at ``clearance``, on top of its length [-]: a step
        costs ``length·(1 + weight·(deficit/prefer)²)``.
    tolerance : float
        Clearance a smoothing shortcut or the lookahead segment may give up against the
        path vertices it replaces [m] (never below ``clearance``).
    node_slack : float
        A grid node is usable down to ``clearance − node_slack`` [m]: at the grid's spacing
        a gap just wide enough for ``clearance`` has no node exactly on its centre line.
    entry : float
        With a velocity, a path may leave the drone through any free node this close [m].
    turn_accel : float
        Deceleration that prices turning back: a path leaving against a velocity ``v``
        costs ``|v|²/turn_accel`` [m] more, one at right angles half that [m/s²].
    level_band : float
        A leg whose start and goal heights differ by at most this is searched first in
        the goal's horizontal layer alone, and in the slab only if that fails [m]
        (obstacles that span the height are gone around, not over).
    """

    clearance: float = 1.5
    radius: float = RADIUS
    cell: float = 0.5
    slab: float = 2.0
    step: float = 0.1
    climb_cost: float = 3.0
    horizon: float = 6.0
    prefer: float = 0.4
    weight: float = 3.0
    tolerance: float = 0.05
    node_slack: float = 0.05
    entry: float = 1.0
    turn_accel: float = 1.5
    level_band: float = 0.5

    def __post_init__(self) -> None:
        positive = ("clearance", "radius", "cell", "slab", "step", "climb_cost", "horizon")
        positive += ("entry", "turn_accel")
        nonneg = ("prefer", "weight", "tolerance", "level_band", "node_slack")
        check_numbers(self, "planner", positive, nonneg=nonneg)

    @property
    def node_clearance(self) -> float:
        """Smallest body clearance of a usable grid node [m]."""
        return self.clearance - self.node_slack

    @property
    def preferred(self) -> float:
        """Clearance above which a voxel costs its plain length [m]."""
        return self.clearance + self.prefer

    def cost_factor(self, clearance: np.ndarray) -> np.ndarray:
        """Per-length cost factor ``1 + weight·(deficit/prefer)²`` of body clearances [m].

        Parameters
        ----------
        clearance : ndarray, shape (N,)
            Body clearances [m].

        Returns
        -------
        ndarray, shape (N,)
            Factors ``≥ 1`` [-]; ``1 + weight`` at (and below) ``clearance``.
        """
        c = np.asarray(clearance, dtype=float)
        if self.prefer <= 0.0:
            return np.ones_like(c)
        deficit = np.clip(self.preferred - c, 0.0, self.prefer) / self.prefer
        return 1.0 + self.weight * deficit**2


@dataclass(frozen=True)
class Plan:
    """Result of :meth:`GridPlanner.plan`.

    Attributes
    ----------
    ok : bool
        A path was found.
    waypoint : ndarray, shape (3,)
        Intermediate waypoint to fly to now (the goal when ``ok`` is False) [m].
    path : ndarray, shape (k, 3)
        The smoothed path from the drone to the goal, vertices at most ``cell`` apart
        (empty when not ok) [m].
    length : float
        Path length [m] (``inf`` when not ok).
    cost : float
        Clearance-weighted cost of the grid path [m] (``inf`` when not ok).
    """

    ok: bool
    waypoint: np.ndarray
    path: np.ndarray
    length: float
    cost: float = math.inf


class GridPlanner:
    """Grid re-planner over a known world and a set of local obstacle points.

    Parameters
    ----------
    world : safefly.world.World
        The known map (``world.known_only()``).
    config : PlannerConfig, optional
        Parameters.
    """

    def __init__(self, world: object, config: PlannerConfig | None = None) -> None:
        self.world = world
        self.config = config or PlannerConfig()
        self.size = np.asarray(getattr(world, "tank").size, dtype=float)  # noqa: B009
        self._n_obs = len(getattr(world, "obstacles"))  # noqa: B009
        cfg = self.config
        # no decision of the planner changes with a body clearance beyond
        # preferred + tolerance: local points farther than this need not be found
        self._decisive = cfg.preferred + cfg.tolerance + cfg.radius + 0.1

    # ------------------------------------------------------------ clearance
    @staticmethod
    def index(points: np.ndarray | None) -> np.ndarray | None:
        """The local points ``points`` (k, 3) [m] sorted by x, as the clearance queries
        search them (None when there are none), to pass as ``index`` to several calls on
        the same points."""
        if points is None or len(points) == 0:
            return None
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        return np.ascontiguousarray(pts[np.argsort(pts[:, 0], kind="stable")])

    def _clearance(
        self, pts: np.ndarray, index: np.ndarray | None, reach: float = math.inf
    ) -> np.ndarray:
        """Body clearances [m] of ``pts`` (N, 3), shape (N,); local points farther than
        ``reach`` [m] from a position are not looked for."""
        x = np.asarray(pts, dtype=float).reshape(-1, 3)
        c = np.minimum.reduce(
            [
                x[:, 0],
                x[:, 1],
                self.size[0] - x[:, 0],
                self.size[1] - x[:, 1],
                self.size[2] - x[:, 2],
            ]
        )
        if self._n_obs and x.shape[0]:
            d = np.asarray(self.world.obstacle_distances(x), dtype=float)[:, 1:]  # type: ignore[attr-defined]
            c = np.minimum(c, d.min(axis=1))
        if index is not None and x.shape[0]:
            dq = np.empty(x.shape[0])
            _nearest_distances(np.ascontiguousarray(x), index, float(reach), dq)
            c = np.minimum(c, dq)
        return c - self.config.radius

    def clearance(
        self,
        pts: np.ndarray,
        points: np.ndarray | None = None,
        *,
        index: np.ndarray | None = None,
    ) -> np.ndarray:
        """Body clearance [m] of positions ``pts`` (N, 3) to walls, roof, known obstacles
        and the local points ``points`` (k, 3) (or their :meth:`index`); the floor
        is ignored. Shape (N,)."""
        return self._clearance(pts, self.index(points) if index is None else index)

    def _segments_ok(
        self, a: np.ndarray, ends: np.ndarray, needs: np.ndarray, index: np.ndarray | None
    ) -> np.ndarray:
        """Whether each segment ``a``–``ends[k]`` keeps ``needs[k]`` [m]; shape (m,).

        Clearances are sampled every ``step`` along each segment (both ends included),
        all segments in one clearance query. From a start inside ``needs[k]`` a segment
        may only not get closer than it starts.
        """
        d = ends - a
        steps = np.ceil(np.sqrt(np.einsum("ij,ij->i", d, d)) / self.config.step)
        n = np.maximum(2, steps.astype(np.int64) + 1)
        ends_at = np.cumsum(n)
        first = ends_at - n
        # each segment's np.linspace(0, 1, n_k), all in one pass
        s = (np.arange(ends_at[-1]) - np.repeat(first, n)) * np.repeat(1.0 / (n - 1), n)
        s[ends_at - 1] = 1.0
        c = self._clearance(a + s[:, None] * np.repeat(d, n, axis=0), index, self._decisive)
        floor = np.repeat(np.minimum(c[first], needs) - _EPS, n)
        short = c < floor
        short[first] = False
        return np.add.reduceat(short, first) == 0

    def _farthest_ok(
        self, a: np.ndarray, ends: np.ndarray, needs: np.ndarray, index: np.ndarray | None
    ) -> int:
        """Index of the first segment ``a``–``ends[k]`` that keeps ``needs[k]`` (see
        :meth:`_segments_ok`), trying them in order in growing batches; -1 if none."""
        k, size = 0, 4
        while k < ends.shape[0]:
            ok = self._segments_ok(a, ends[k : k + size], needs[k : k + size], index)
            if ok.any():
                return k + int(np.argmax(ok))
            k += size
            size *= 2
        return -1

    def blocked(
        self,
        a: np.ndarray,
        b: np.ndarray,
        points: np.ndarray | None = None,
        *,
        index: np.ndarray | None = None,
    ) -> bool:
        """Whether the segment ``a``–``b`` (3,) comes closer than ``clearance`` to anything
        (the local points ``points``, or their :meth:`index`).

        When ``a`` itself is inside that margin, the segment is blocked only if it gets
        closer still (leaving the margin is always allowed).
        """
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        need = np.array([self.config.clearance])
        index = self.index(points) if index is None else index
        return not self._segments_ok(a, b[None, :], need, index)[0]

    def _need(self, kept: np.ndarray) -> np.ndarray:
        """Clearances [m] shortcuts must keep when the vertices they replace kept ``kept``
        (m,)."""
        cfg = self.config
        return np.maximum(cfg.clearance, np.minimum(kept - cfg.tolerance, cfg.preferred))

    # ------------------------------------------------------------ search
    def plan(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        points: np.ndarray | None = None,
        velocity: np.ndarray | None = None,
        *,
        index: np.ndarray | None = None,
    ) -> Plan:
        """Clearance-weighted shortest path from ``start`` to ``goal`` (3,) [m].

        Parameters
        ----------
        start, goal : ndarray, shape (3,)
            Drone position and goal [m].
        points : ndarray, shape (k, 3), optional
            Local obstacle points [m].
        velocity : ndarray, shape (3,), optional
            Drone velocity [m/s]. A path that leaves against it costs up to
            ``|v|²/turn_accel`` [m] more (braking to a stop and coming back), so a drone
            that has committed to one way around does not turn back for a marginally
            shorter other way; the path may leave through any free node within ``entry``.
        index : ndarray, optional
            :meth:`index` of ``points``, when the caller already has it.

        Returns
        -------
        Plan
            The smoothed, resampled path and the lookahead waypoint on it.

        Raises
        ------
        InputError
            Non-finite start or goal.
        """
        p0 = np.asarray(start, dtype=float).reshape(-1)
        g = np.asarray(goal, dtype=float).reshape(-1)
        if (
            p0.shape != (3,)
            or g.shape != (3,)
            or not (np.all(np.isfinite(p0)) and np.all(np.isfinite(g)))
        ):
            raise InputError(
                "GridPlanner.plan: start and goal must be 3 finite numbers, "
                f"got {start!r}, {goal!r}"
            )
        cfg = self.config
        if index is None:
            index = self.index(points)
        if abs(float(g[2] - p0[2])) <= cfg.level_band:
            # a level leg: search the goal's height alone first (no vertical detour)
            plan = self._search(p0, g, points, index, np.array([float(g[2])]), velocity)
            if plan.ok:
                return plan
        h = cfg.cell
        z_lo = max(0.0, min(p0[2], g[2]) - cfg.slab)
        z_hi = min(self.size[2], max(p0[2], g[2]) + cfg.slab)
        nz = max(1, math.ceil((z_hi - z_lo) / h))
        zs = np.clip(z_lo + (np.arange(nz) + 0.5) * h, 0.0, self.size[2])
        return self._search(p0, g, points, index, zs, velocity)

    def _search(
        self,
        p0: np.ndarray,
        g: np.ndarray,
        points: np.ndarray | None,
        index: np.ndarray | None,
        zs: np.ndarray,
        velocity: np.ndarray | None = None,
    ) -> Plan:
        """Dijkstra on the grid of layers ``zs`` (nz,) [m]; see :meth:`plan`."""
        cfg = self.config
        h = cfg.cell
        nx, ny = (math.floor(self.size[0] / h), math.floor(self.size[1] / h))
        nz = zs.shape[0]
        xs = (np.arange(nx) + 0.5) * h
        ys = (np.arange(ny) + 0.5) * h
        grid = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
        c_grid = self._clearance(grid, index, self._decisive)
        free = c_grid >= cfg.node_clearance
        factor = cfg.cost_factor(c_grid)
        shape = (nx, ny, nz)
        idx = np.arange(grid.shape[0]).reshape(shape)
        i_start = self._nearest_free(grid, free, p0)
        i_goal = self._nearest_free(grid, free, g)
        empty = Plan(False, g.copy(), np.zeros((0, 3)), math.inf)
        if i_start < 0 or i_goal < 0:
            return empty
        rows, cols, wts = [], [], []
        for off in _OFFSETS if nz > 1 else _OFFSETS[_OFFSETS[:, 2] == 0]:
            src = idx[
                max(0, -off[0]) : nx - max(0, off[0]),
                max(0, -off[1]) : ny - max(0, off[1]),
                max(0, -off[2]) : nz - max(0, off[2]),
            ].ravel()
            dst = src + (off[0] * ny * nz + off[1] * nz + off[2])
            ok = free[src] & free[dst]
            rows.append(src[ok])
            cols.append(dst[ok])
            step = h * float(np.linalg.norm(off * np.array([1.0, 1.0, cfg.climb_cost])))
            wts.append(step * 0.5 * (factor[src[ok]] + factor[dst[ok]]))
        # a virtual source (index n) enters the grid at the nodes the drone may leave through
        n = grid.shape[0]
        entry, w_entry = self._entries(grid, free, factor, p0, i_start, velocity)
        rows.append(np.full(entry.shape[0], n))
        cols.append(entry)
        wts.append(w_entry)
        graph = csr_matrix(
            (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))),
            shape=(n + 1, n + 1),
        )
        dist, pred = dijkstra(graph, indices=n, return_predecessors=True)
        if not np.isfinite(dist[i_goal]):
            return empty
        chain = [i_goal]
        while pred[chain[-1]] != n:
            chain.append(int(pred[chain[-1]]))
        raw = np.vstack([p0, grid[chain[::-1]], g])
        path = self.smooth(raw, points, index=index)
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        return Plan(
            True, self.lookahead(p0, path, points, index=index), path, length, float(dist[i_goal])
        )

    def _entries(
        self,
        grid: np.ndarray,
        free: np.ndarray,
        factor: np.ndarray,
        p0: np.ndarray,
        i_start: int,
        velocity: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Grid nodes a path may start at and their entry costs [m] (see :meth:`plan`)."""
        cfg = self.config
        v = None if velocity is None else np.asarray(velocity, dtype=float).reshape(3)
        speed = 0.0 if v is None or not np.all(np.isfinite(v)) else float(np.linalg.norm(v))
        if speed < 1e-3:
            return np.array([i_start]), np.zeros(1)
        cand = np.flatnonzero(free & (np.sum((grid - p0) ** 2, axis=1) <= cfg.entry**2))
        cand = np.union1d(cand, [i_start])
        d = grid[cand] - p0
        dist = np.linalg.norm(d, axis=1)
        cos = np.where(dist > 1e-9, (d @ v) / np.maximum(dist, 1e-9) / speed, 1.0)
        turn = speed**2 / cfg.turn_accel * 0.5 * (1.0 - cos)
        return cand, dist * factor[cand] + turn

    def _nearest_free(self, grid: np.ndarray, free: np.ndarray, p: np.ndarray) -> int:
        cand = np.flatnonzero(free)
        if cand.size == 0:
            return -1
        d = np.sum((grid[cand] - p) ** 2, axis=1)
        j = int(np.argmin(d))
        return int(cand[j]) if d[j] <= (3.0 * self.config.clearance) ** 2 else -1

    # ------------------------------------------------------------ smoothing
    def smooth(
        self,
        path: np.ndarray,
        points: np.ndarray | None = None,
        *,
        index: np.ndarray | None = None,
    ) -> np.ndarray:
        """Clearance-preserving shortcuts of ``path`` (k, 3) [m], resampled at ``cell``.

        From each kept vertex the farthest later vertex is taken whose straight segment
        keeps ``max(clearance, min(c_run − tolerance, clearance + prefer))``, ``c_run``
        being the smallest clearance of the vertices it replaces; so zig-zags of the grid
        straighten out but a path through the middle of a gap is not pulled to its edge.
        First and last vertices are kept.

        Returns
        -------
        ndarray, shape (m, 3)
            Vertices at most ``cell`` apart, from ``path[0]`` to ``path[-1]`` [m].
        """
        path = np.asarray(path, dtype=float).reshape(-1, 3)
        if path.shape[0] <= 2:
            return self._resample(path)
        if index is None:
            index = self.index(points)
        c = self._clearance(path, index, self._decisive)
        keep = [0]
        i = 0
        last = path.shape[0] - 1
        while i < last - 1:
            # shortcuts i → j for j = last … i + 2, each keeping what c[i+1 : j] kept
            kept = np.minimum.accumulate(c[i + 1 : last])[::-1]
            k = self._farthest_ok(path[i], path[last : i + 1 : -1], self._need(kept), index)
            i = i + 1 if k < 0 else last - k
            keep.append(i)
        if i < last:
            keep.append(last)
        return self._resample(path[keep])

    def _resample(self, path: np.ndarray) -> np.ndarray:
        out = [path[:1]]
        for a, b in itertools.pairwise(path):
            n = max(1, math.ceil(float(np.linalg.norm(b - a)) / self.config.cell - 1e-9))
            s = (np.arange(1, n + 1) / n)[:, None]
            out.append(a + s * (b - a))
        return np.vstack(out)

    # ------------------------------------------------------------ lookahead
    def lookahead(
        self,
        position: np.ndarray,
        path: np.ndarray,
        points: np.ndarray | None = None,
        *,
        index: np.ndarray | None = None,
    ) -> np.ndarray:
        """Farthest vertex of ``path`` (k, 3) the drone can fly straight to [m].

        Vertices after the path segment nearest ``position`` and within ``horizon`` of it
        are tried far to near; vertex ``j`` is taken when the straight segment to it keeps
        the clearance rule of :meth:`smooth` against the path vertices up to ``j`` (never
        less than ``clearance``; from a start inside that, it may only not get closer).
        The first later vertex when none is clear.

        Returns
        -------
        ndarray, shape (3,)
            The waypoint [m].
        """
        p0 = np.asarray(position, dtype=float).reshape(3)
        path = np.asarray(path, dtype=float).reshape(-1, 3)
        if path.shape[0] == 0:
            raise InputError("GridPlanner.lookahead: empty path")
        if path.shape[0] == 1:
            return path[0].copy()
        if index is None:
            index = self.index(points)
        a, b = path[:-1], path[1:]
        ab = b - a
        t = np.clip(np.sum((p0 - a) * ab, axis=1) / np.maximum(np.sum(ab**2, axis=1), 1e-12), 0, 1)
        seg = int(np.argmin(np.sum((a + t[:, None] * ab - p0) ** 2, axis=1)))
        later = np.arange(seg + 1, path.shape[0])
        d2 = np.sum((path[later] - p0) ** 2, axis=1)
        near = later[d2 <= self.config.horizon**2]
        if near.size == 0:
            return path[later[0]].copy()
        c = self._clearance(path[seg + 1 : near[-1] + 1], index, self._decisive)
        run = np.minimum.accumulate(c)
        far = near[::-1]
        k = self._farthest_ok(p0, path[far], self._need(run[far - seg - 1]), index)
        if k >= 0:
            return path[far[k]].copy()
        return path[later[0]].copy()


@jit
def _nearest_distances(x: np.ndarray, pts: np.ndarray, reach: float, out: np.ndarray) -> None:
    """Distance [m] from each position ``x`` (N, 3) to the nearest of the points ``pts``
    (k, 3) [m], sorted by their x coordinate (:meth:`GridPlanner.index`), into ``out``
    (N,): ``inf`` where none is nearer than ``reach`` [m]. Compiled; the points are
    searched in the window ``x ± reach`` of the sorted x coordinates."""
    k = pts.shape[0]
    reach2 = reach * reach
    for i in range(x.shape[0]):
        a0, a1, a2 = x[i, 0], x[i, 1], x[i, 2]
        lo, hi = 0, k  # the first point with an x coordinate >= a0 - reach
        while lo < hi:
            mid = (lo + hi) // 2
            if pts[mid, 0] < a0 - reach:
                lo = mid + 1
            else:
                hi = mid
        best = np.inf
        j = lo
        while j < k and pts[j, 0] <= a0 + reach:
            d0, d1, d2 = a0 - pts[j, 0], a1 - pts[j, 1], a2 - pts[j, 2]
            best = min(best, (d0 * d0 + d1 * d1) + d2 * d2)
            j += 1
        out[i] = math.sqrt(best) if best < reach2 else np.inf
