"""The world: a tank and its obstacles, with exact vectorised distance queries."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from safefly.errors import ConfigError, InputError
from safefly.world.primitives import Box, Cylinder, Obstacle, Segment, Tank

_TINY = 1e-12


@dataclass(frozen=True)
class PackedWorld:
    """Obstacle parameters stacked per primitive type, for vectorised queries.

    Attributes
    ----------
    tank_size : ndarray, shape (3,)
        Tank extent [m].
    cyl_center : ndarray, shape (mc, 2)
        Cylinder axes ``(x, y)`` [m].
    cyl_radius : ndarray, shape (mc,)
        Cylinder radii [m].
    cyl_z : ndarray, shape (mc, 2)
        Cylinder ``(z0, z1)`` [m].
    seg_a, seg_b : ndarray, shape (ms, 3)
        Segment end points [m].
    seg_radius : ndarray, shape (ms,)
        Segment radii [m].
    box_min, box_max : ndarray, shape (mb, 3)
        Box corners [m].
    cyl_index, seg_index, box_index : ndarray of int
        Position of each primitive in ``World.obstacles``.
    """

    tank_size: np.ndarray
    cyl_center: np.ndarray
    cyl_radius: np.ndarray
    cyl_z: np.ndarray
    seg_a: np.ndarray
    seg_b: np.ndarray
    seg_radius: np.ndarray
    box_min: np.ndarray
    box_max: np.ndarray
    cyl_index: np.ndarray
    seg_index: np.ndarray
    box_index: np.ndarray


def pack(tank: Tank, obstacles: tuple[Obstacle, ...]) -> PackedWorld:
    """Stack the primitives of ``obstacles`` per type (see :class:`PackedWorld`)."""
    cyls = [(i, o) for i, o in enumerate(obstacles) if isinstance(o, Cylinder)]
    segs = [(i, o) for i, o in enumerate(obstacles) if isinstance(o, Segment)]
    boxes = [(i, o) for i, o in enumerate(obstacles) if isinstance(o, Box)]

    def arr(rows: list, width: int) -> np.ndarray:
        out = np.array(rows, dtype=float).reshape(len(rows), width)
        out.setflags(write=False)
        return out

    def idx(items: list) -> np.ndarray:
        out = np.array([i for i, _ in items], dtype=int)
        out.setflags(write=False)
        return out

    size = np.array(tank.size, dtype=float)
    size.setflags(write=False)
    return PackedWorld(
        tank_size=size,
        cyl_center=arr([o.center for _, o in cyls], 2),
        cyl_radius=arr([o.radius for _, o in cyls], 1)[:, 0],
        cyl_z=arr([o.z for _, o in cyls], 2),
        seg_a=arr([o.a for _, o in segs], 3),
        seg_b=arr([o.b for _, o in segs], 3),
        seg_radius=arr([o.radius for _, o in segs], 1)[:, 0],
        box_min=arr([o.min for _, o in boxes], 3),
        box_max=arr([o.max for _, o in boxes], 3),
        cyl_index=idx(cyls),
        seg_index=idx(segs),
        box_index=idx(boxes),
    )


def _points(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim == 1 and p.shape == (3,):
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points must have shape (N, 3), got {np.shape(points)}")
    if not np.all(np.isfinite(p)):
        raise InputError("points must be finite")
    return p


def _tank_query(
    size: np.ndarray, p: np.ndarray, with_points: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """Signed distance (N,) and, if asked, the closest surface point (N, 3) for the tank."""
    clipped = np.minimum(np.maximum(p, 0.0), size)
    gap = p - clipped
    out_dist = np.sqrt((gap * gap).sum(axis=1))
    # Inside: nearest wall.
    walls = np.concatenate([p, size - p], axis=1)  # (N, 6)
    in_dist = walls.min(axis=1)
    inside = in_dist >= 0.0
    dist = np.where(inside, in_dist, -out_dist)
    if not with_points:
        return dist, None
    k = np.argmin(walls, axis=1)
    proj = p.copy()
    axis = k % 3
    proj[np.arange(len(p)), axis] = np.where(k < 3, 0.0, size[axis])
    return dist, np.where(inside[:, None], proj, clipped)


def _box_query(
    lo: np.ndarray, hi: np.ndarray, p: np.ndarray, with_points: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """Signed distance (N, mb) and, if asked, closest surface points (N, mb, 3) for boxes."""
    q = p[:, None, :]  # (N, 1, 3)
    clipped = np.minimum(np.maximum(q, lo), hi)  # (N, mb, 3)
    gap = q - clipped
    out_dist = np.sqrt((gap * gap).sum(axis=2))
    faces = np.concatenate([q - lo, hi - q], axis=2)  # (N, mb, 6), > 0 inside
    in_depth = faces.min(axis=2)
    inside = in_depth >= 0.0
    dist = np.where(inside, -in_depth, out_dist)
    if not with_points:
        return dist, None
    k = np.argmin(faces, axis=2)
    bounds = np.concatenate([lo, hi], axis=1)  # (mb, 6), face k lies at bounds[k]
    target = np.take_along_axis(np.broadcast_to(bounds, faces.shape), k[..., None], axis=2)
    proj = np.broadcast_to(q, clipped.shape).copy()
    np.put_along_axis(proj, (k % 3)[..., None], target, axis=2)
    return dist, np.where(inside[..., None], proj, clipped)


def _cylinder_query(
    center: np.ndarray, radius: np.ndarray, z: np.ndarray, p: np.ndarray, with_points: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """Signed distance (N, mc) and, if asked, closest surface points (N, mc, 3) for cylinders."""
    rel = p[:, None, :2] - center  # (N, mc, 2)
    rho = np.sqrt((rel * rel).sum(axis=2))
    pz = p[:, None, 2]
    q_r = rho - radius
    zc = 0.5 * (z[:, 0] + z[:, 1])
    hz = 0.5 * (z[:, 1] - z[:, 0])
    q_z = np.abs(pz - zc) - hz
    outside = (q_r > 0.0) | (q_z > 0.0)
    out_dist = np.hypot(np.maximum(q_r, 0.0), np.maximum(q_z, 0.0))
    in_dist = np.maximum(q_r, q_z)  # <= 0 inside
    dist = np.where(outside, out_dist, in_dist)
    if not with_points:
        return dist, None
    safe_rho = np.where(rho > _TINY, rho, 1.0)
    unit = np.where((rho > _TINY)[..., None], rel / safe_rho[..., None], np.array([1.0, 0.0]))
    # Closest point when outside: clamp radially and in z.
    xy_out = center + unit * np.minimum(rho, radius)[..., None]
    z_out = np.clip(pz, z[:, 0], z[:, 1])
    # Inside: lateral surface or nearest cap.
    lateral = q_r >= q_z
    xy_in = np.where(lateral[..., None], center + unit * radius[..., None], p[:, None, :2])
    cap = np.where(pz >= zc, z[:, 1], z[:, 0])
    z_in = np.where(lateral, pz, cap)
    xy = np.where(outside[..., None], xy_out, xy_in)
    zz = np.where(outside, z_out, z_in)
    return dist, np.concatenate([xy, zz[..., None]], axis=2)


def _segment_query(
    a: np.ndarray, b: np.ndarray, radius: np.ndarray, p: np.ndarray, with_points: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """Signed distance (N, ms) and, if asked, closest surface points (N, ms, 3) for capsules."""
    d = b - a  # (ms, 3)
    dd = (d * d).sum(axis=1)
    rel = p[:, None, :] - a  # (N, ms, 3)
    tau = np.minimum(np.maximum((rel * d).sum(axis=2) / dd, 0.0), 1.0)
    axis_pt = a + tau[..., None] * d
    off = p[:, None, :] - axis_pt
    dist_axis = np.sqrt((off * off).sum(axis=2))
    if not with_points:
        return dist_axis - radius, None
    # Fallback direction when the point is on the axis: any unit vector normal to d.
    helper = np.where(
        np.abs(d[:, :1]) < 0.9 * np.sqrt(dd)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]
    )
    normal = np.cross(d, helper)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    safe = np.where(dist_axis > _TINY, dist_axis, 1.0)
    unit = np.where((dist_axis > _TINY)[..., None], off / safe[..., None], normal)
    return dist_axis - radius, axis_pt + radius[..., None] * unit


@dataclass(frozen=True)
class World:
    """A tank and the obstacles inside it.

    Attributes
    ----------
    tank : Tank
        The tank (its walls, floor and roof are obstacles).
    obstacles : tuple of Cylinder, Segment or Box
        The obstacles, in order (this order is the column order of
        :meth:`obstacle_distances`, after the tank).
    """

    tank: Tank = field(default_factory=Tank)
    obstacles: tuple[Obstacle, ...] = ()
    packed: PackedWorld = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.tank, Tank):
            raise ConfigError(f"World.tank must be a Tank, got {type(self.tank).__name__}")
        try:
            obstacles = tuple(self.obstacles)
        except TypeError as exc:
            raise ConfigError("World.obstacles must be a sequence of primitives") from exc
        for i, o in enumerate(obstacles):
            if not isinstance(o, Cylinder | Segment | Box):
                raise ConfigError(
                    f"World.obstacles[{i}] must be a Cylinder, Segment or Box, "
                    f"got {type(o).__name__}"
                )
        object.__setattr__(self, "obstacles", obstacles)
        object.__setattr__(self, "packed", pack(self.tank, obstacles))

    def known_only(self) -> World:
        """The world global planners may see: the tank and the ``known=True`` obstacles."""
        return World(self.tank, tuple(o for o in self.obstacles if o.known))

    def _query(
        self, points: np.ndarray, with_points: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Per-primitive signed distances (N, n+1) and closest points (N, n+1, 3) or None."""
        p = _points(points)
        pk = self.packed
        n_obs = len(self.obstacles)
        dist = np.empty((len(p), n_obs + 1))
        closest = np.empty((len(p), n_obs + 1, 3)) if with_points else None
        parts = [(np.zeros(1, dtype=int), _tank_query(pk.tank_size, p, with_points))]
        if len(pk.cyl_index):
            q = _cylinder_query(pk.cyl_center, pk.cyl_radius, pk.cyl_z, p, with_points)
            parts.append((1 + pk.cyl_index, q))
        if len(pk.seg_index):
            q = _segment_query(pk.seg_a, pk.seg_b, pk.seg_radius, p, with_points)
            parts.append((1 + pk.seg_index, q))
        if len(pk.box_index):
            parts.append((1 + pk.box_index, _box_query(pk.box_min, pk.box_max, p, with_points)))
        for cols, (d, c) in parts:
            dist[:, cols] = d.reshape(len(p), -1)
            if closest is not None:
                closest[:, cols] = c.reshape(len(p), -1, 3)  # type: ignore[union-attr]
        return dist, closest

    def obstacle_distances(self, points: np.ndarray) -> np.ndarray:
        """Signed distance from each point to each primitive.

        Parameters
        ----------
        points : ndarray, shape (N, 3)
            World positions [m].

        Returns
        -------
        ndarray, shape (N, n_obstacles + 1)
            Column 0 the tank, then ``obstacles`` in order [m]; > 0 in free
            space, < 0 inside the primitive (outside the tank for column 0).
        """
        return self._query(points, with_points=False)[0]

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance to the nearest obstacle surface [m], shape (N,).

        ``> 0`` in free space, ``< 0`` inside an obstacle or outside the tank.
        """
        return self.obstacle_distances(points).min(axis=1)

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (N,) and the closest obstacle-surface point (N, 3) [m]."""
        dist, closest = self._query(points)
        assert closest is not None
        k = np.argmin(dist, axis=1)
        rows = np.arange(len(dist))
        return dist[rows, k], closest[rows, k]
