"""A small grid re-planner on the known map plus the local radar map.

When the straight segment from the drone to its goal comes closer than ``clearance`` to a
known surface or to a local-map point, :meth:`GridPlanner.plan` searches a 26-connected
voxel grid (shortest path, :func:`scipy.sparse.csgraph.dijkstra`) over a horizontal slab
that spans the drone's and the goal's heights, and returns the farthest vertex of that path
still in straight-line sight of the drone as the intermediate waypoint. The floor is not an
obstacle for the planner (take-off and landing start and end on it); walls, roof, known
obstacles and local points are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from safefly.errors import ConfigError, InputError

_OFFSETS = np.array(
    [
        (i, j, k)
        for i in (-1, 0, 1)
        for j in (-1, 0, 1)
        for k in (-1, 0, 1)
        if (i, j, k) != (0, 0, 0)
    ]
)


@dataclass(frozen=True)
class PlannerConfig:
    """Parameters of :class:`GridPlanner`.

    Attributes
    ----------
    clearance : float
        Body clearance a planned path keeps to every known surface and local point [m]
        (``d_safe`` plus a margin, so the lower layers rarely have to intervene).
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
    """

    clearance: float = 1.5
    radius: float = 0.3
    cell: float = 0.5
    slab: float = 2.0
    step: float = 0.1
    climb_cost: float = 3.0
    horizon: float = 6.0

    def __post_init__(self) -> None:
        for name in ("clearance", "radius", "cell", "slab", "step", "climb_cost", "horizon"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
                raise ConfigError(f"planner.{name} must be a finite number, got {val!r}")
            if val <= 0:
                raise ConfigError(f"planner.{name} must be > 0, got {val!r}")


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
        The grid path from the drone to the goal (empty when not ok) [m].
    length : float
        Path length [m] (``inf`` when not ok).
    """

    ok: bool
    waypoint: np.ndarray
    path: np.ndarray
    length: float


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

    # ------------------------------------------------------------ clearance
    def clearance(self, pts: np.ndarray, points: np.ndarray | None = None) -> np.ndarray:
        """Body clearance [m] of positions ``pts`` (N, 3) to walls, roof, known obstacles
        and the local points ``points`` (k, 3); the floor is ignored. Shape (N,)."""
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
        if self._n_obs:
            d = np.asarray(self.world.obstacle_distances(x), dtype=float)[:, 1:]  # type: ignore[attr-defined]
            c = np.minimum(c, d.min(axis=1))
        if points is not None and len(points):
            tree = cKDTree(np.asarray(points, dtype=float).reshape(-1, 3))
            dq, _ = tree.query(x)
            c = np.minimum(c, dq)
        return c - self.config.radius

    def blocked(self, a: np.ndarray, b: np.ndarray, points: np.ndarray | None = None) -> bool:
        """Whether the segment ``a``–``b`` (3,) comes closer than ``clearance`` to anything.

        When ``a`` itself is inside that margin, the segment is blocked only if it gets
        closer still (leaving the margin is always allowed).
        """
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        n = max(2, math.ceil(float(np.linalg.norm(b - a)) / self.config.step) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        c = self.clearance(a + s * (b - a), points)
        need = min(float(c[0]), self.config.clearance) - 1e-6
        return bool(np.any(c[1:] < need))

    # ------------------------------------------------------------ search
    def plan(self, start: np.ndarray, goal: np.ndarray, points: np.ndarray | None = None) -> Plan:
        """Shortest grid path from ``start`` to ``goal`` (3,) [m] around everything.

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
        h = cfg.cell
        nx, ny = (math.floor(self.size[0] / h), math.floor(self.size[1] / h))
        z_lo = max(0.0, min(p0[2], g[2]) - cfg.slab)
        z_hi = min(self.size[2], max(p0[2], g[2]) + cfg.slab)
        nz = max(1, math.ceil((z_hi - z_lo) / h))
        xs = (np.arange(nx) + 0.5) * h
        ys = (np.arange(ny) + 0.5) * h
        zs = np.clip(z_lo + (np.arange(nz) + 0.5) * h, 0.0, self.size[2])
        grid = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
        free = self.clearance(grid, points) >= cfg.clearance
        shape = (nx, ny, nz)
        idx = np.arange(grid.shape[0]).reshape(shape)
        i_start = self._nearest_free(grid, free, p0)
        i_goal = self._nearest_free(grid, free, g)
        empty = Plan(False, g.copy(), np.zeros((0, 3)), math.inf)
        if i_start < 0 or i_goal < 0:
            return empty
        rows, cols, wts = [], [], []
        for off in _OFFSETS:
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
            wts.append(np.full(int(ok.sum()), step))
        graph = csr_matrix(
            (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))),
            shape=(grid.shape[0], grid.shape[0]),
        )
        dist, pred = dijkstra(graph, indices=i_start, return_predecessors=True)
        if not np.isfinite(dist[i_goal]):
            return empty
        chain = [i_goal]
        while chain[-1] != i_start:
            chain.append(int(pred[chain[-1]]))
        path = np.vstack([p0, grid[chain[::-1]], g])
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        return Plan(True, self.lookahead(p0, path, points), path, length)

    def _nearest_free(self, grid: np.ndarray, free: np.ndarray, p: np.ndarray) -> int:
        cand = np.flatnonzero(free)
        if cand.size == 0:
            return -1
        d = np.sum((grid[cand] - p) ** 2, axis=1)
        j = int(np.argmin(d))
        return int(cand[j]) if d[j] <= (3.0 * self.config.clearance) ** 2 else -1

    def lookahead(
        self, position: np.ndarray, path: np.ndarray, points: np.ndarray | None = None
    ) -> np.ndarray:
        """Farthest vertex of ``path`` (k, 3) in clear straight-line sight of ``position``.

        Only vertices after the one nearest ``position`` and within ``horizon`` of it are
        tried (far to near); the nearest later vertex when none is clear.
        """
        p0 = np.asarray(position, dtype=float)
        path = np.asarray(path, dtype=float).reshape(-1, 3)
        d2 = np.sum((path - p0) ** 2, axis=1)
        i0 = int(np.argmin(d2))
        later = np.arange(i0 + 1, path.shape[0])
        if later.size == 0:
            return path[-1].copy()
        near = later[d2[later] <= self.config.horizon**2]
        for j in near[::-1]:
            if not self.blocked(p0, path[j], points):
                return path[j].copy()
        return path[later[0]].copy()
