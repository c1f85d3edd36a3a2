"""The world: a tank and its obstacles, with exact distance queries.

:meth:`World.obstacle_distances` (the distances only) is one compiled kernel call
(:func:`_distances`, a loop over points and primitives); :meth:`World.nearest` (the
distances and the closest surface points) is vectorised numpy (``World._query`` and the
per-type functions it calls). Both evaluate the same formulas in the same order, so their
distances are the same floats (``tests/test_world_kernel.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from safefly.errors import ConfigError, InputError
from safefly.jit import jit, kernel_array
from safefly.world.primitives import Box, Cylinder, Obstacle, Segment, Tank

_TINY = 1e-12
_NOT_FINITE = "points must be finite"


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


def _shaped(points: np.ndarray) -> np.ndarray:
    """``points`` as a float array (N, 3) (one point (3,) is a row)."""
    p = np.asarray(points, dtype=float)
    if p.ndim == 1 and p.shape == (3,):
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points must have shape (N, 3), got {np.shape(points)}")
    return p


def _points(points: np.ndarray) -> np.ndarray:
    """``points`` as a finite float array (N, 3)."""
    p = _shaped(points)
    if not np.isfinite(p).all():
        raise InputError(_NOT_FINITE)
    return p


def _kernel_rows(pk: PackedWorld) -> tuple[np.ndarray, ...]:
    """``pk`` as :func:`_distances` takes it: the tank size (3,), rows of the cylinders
    ``(x, y, radius, z0, z1)`` (mc, 5), of the segments ``(a, b, radius)`` (ms, 7) and of
    the boxes ``(min, max)`` (mb, 6), and the output column of each (cylinders, then
    segments, then boxes)."""
    return (
        kernel_array(pk.tank_size),
        kernel_array(np.column_stack([pk.cyl_center, pk.cyl_radius, pk.cyl_z])),
        kernel_array(np.column_stack([pk.seg_a, pk.seg_b, pk.seg_radius])),
        kernel_array(np.column_stack([pk.box_min, pk.box_max])),
        kernel_array(1 + np.concatenate([pk.cyl_index, pk.seg_index, pk.box_index]), np.int64),
    )


@jit
def _gap(v: float, lo: float, hi: float) -> float:
    """``v`` minus ``v`` clipped to ``[lo, hi]``."""
    c = v if v > lo else lo
    c = c if c < hi else hi
    return v - c


@jit
def _distances(
    p: np.ndarray,
    size: np.ndarray,
    cyl: np.ndarray,
    seg: np.ndarray,
    box: np.ndarray,
    cols: np.ndarray,
) -> tuple[np.ndarray, bool]:
    """Signed distance (N, n + 1) of points ``p`` (N, 3) to the tank (column 0) and to the
    primitives (rows and ``cols`` of :func:`_kernel_rows`), and whether ``p`` is finite
    (if not, the distances are not computed).

    The formulas of :func:`_tank_query`, :func:`_cylinder_query`, :func:`_segment_query`
    and :func:`_box_query`, operation by operation in the same order (numpy sums three
    elements from the first, ``(x0 + x1) + x2``), so the floats are the same; numba
    contracts nothing into fused multiply-adds. One exception: at a coordinate -0.0 a
    zero distance to the tank or a box may have the other sign (which of -0.0 and 0.0
    numpy's ``min`` over the walls or faces keeps is left to the CPU's vector minimum).
    """
    n, mc, ms, mb = p.shape[0], cyl.shape[0], seg.shape[0], box.shape[0]
    out = np.empty((n, 1 + mc + ms + mb))
    for i in range(n):
        for k in range(3):
            if not math.isfinite(p[i, k]):
                return out, False
    sx, sy, sz = size[0], size[1], size[2]
    for i in range(n):
        x, y, z = p[i, 0], p[i, 1], p[i, 2]
        # Tank: the nearest wall inside; outside, minus the distance to the box.
        wall = min(x, y, z, sx - x, sy - y, sz - z)
        if wall >= 0.0:
            out[i, 0] = wall
        else:
            gx, gy, gz = _gap(x, 0.0, sx), _gap(y, 0.0, sy), _gap(z, 0.0, sz)
            out[i, 0] = -math.sqrt(gx * gx + gy * gy + gz * gz)
        for j in range(mc):
            cx, cy, r, z0, z1 = cyl[j, 0], cyl[j, 1], cyl[j, 2], cyl[j, 3], cyl[j, 4]
            rx, ry = x - cx, y - cy
            q_r = math.sqrt(rx * rx + ry * ry) - r
            q_z = abs(z - 0.5 * (z0 + z1)) - 0.5 * (z1 - z0)
            if q_r > 0.0 or q_z > 0.0:
                d = math.hypot(max(q_r, 0.0), max(q_z, 0.0))
            else:
                d = max(q_r, q_z)
            out[i, cols[j]] = d
        for j in range(ms):
            ax, ay, az, r = seg[j, 0], seg[j, 1], seg[j, 2], seg[j, 6]
            dx, dy, dz = seg[j, 3] - ax, seg[j, 4] - ay, seg[j, 5] - az
            rx, ry, rz = x - ax, y - ay, z - az
            tau = (rx * dx + ry * dy + rz * dz) / (dx * dx + dy * dy + dz * dz)
            tau = min(max(tau, 0.0), 1.0)
            ox, oy, oz = x - (ax + tau * dx), y - (ay + tau * dy), z - (az + tau * dz)
            out[i, cols[mc + j]] = math.sqrt(ox * ox + oy * oy + oz * oz) - r
        for j in range(mb):
            lx, ly, lz = box[j, 0], box[j, 1], box[j, 2]
            hx, hy, hz = box[j, 3], box[j, 4], box[j, 5]
            depth = min(x - lx, y - ly, z - lz, hx - x, hy - y, hz - z)
            if depth >= 0.0:
                d = -depth
            else:
                gx, gy, gz = _gap(x, lx, hx), _gap(y, ly, hy), _gap(z, lz, hz)
                d = math.sqrt(gx * gx + gy * gy + gz * gz)
            out[i, cols[mc + ms + j]] = d
    return out, True


def _tank_query(size: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (N,) and the closest surface point (N, 3) for the tank."""
    clipped = np.minimum(np.maximum(p, 0.0), size)
    gap = p - clipped
    out_dist = np.sqrt((gap * gap).sum(axis=1))
    # Inside: nearest wall.
    walls = np.concatenate([p, size - p], axis=1)  # (N, 6)
    in_dist = walls.min(axis=1)
    inside = in_dist >= 0.0
    dist = np.where(inside, in_dist, -out_dist)
    k = np.argmin(walls, axis=1)
    proj = p.copy()
    axis = k % 3
    proj[np.arange(len(p)), axis] = np.where(k < 3, 0.0, size[axis])
    return dist, np.where(inside[:, None], proj, clipped)


def _box_query(lo: np.ndarray, hi: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (N, mb) and closest surface points (N, mb, 3) for boxes."""
    q = p[:, None, :]  # (N, 1, 3)
    clipped = np.minimum(np.maximum(q, lo), hi)  # (N, mb, 3)
    gap = q - clipped
    out_dist = np.sqrt((gap * gap).sum(axis=2))
    faces = np.concatenate([q - lo, hi - q], axis=2)  # (N, mb, 6), > 0 inside
    in_depth = faces.min(axis=2)
    inside = in_depth >= 0.0
    dist = np.where(inside, -in_depth, out_dist)
    k = np.argmin(faces, axis=2)
    bounds = np.concatenate([lo, hi], axis=1)  # (mb, 6), face k lies at bounds[k]
    target = np.take_along_axis(np.broadcast_to(bounds, faces.shape), k[..., None], axis=2)
    proj = np.broadcast_to(q, clipped.shape).copy()
    np.put_along_axis(proj, (k % 3)[..., None], target, axis=2)
    return dist, np.where(inside[..., None], proj, clipped)


def _cylinder_query(
    center: np.ndarray, radius: np.ndarray, z: np.ndarray, p: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (N, mc) and closest surface points (N, mc, 3) for cylinders."""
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
    a: np.ndarray, b: np.ndarray, radius: np.ndarray, p: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (N, ms) and closest surface points (N, ms, 3) for capsules."""
    d = b - a  # (ms, 3)
    dd = (d * d).sum(axis=1)
    rel = p[:, None, :] - a  # (N, ms, 3)
    tau = np.minimum(np.maximum((rel * d).sum(axis=2) / dd, 0.0), 1.0)
    axis_pt = a + tau[..., None] * d
    off = p[:, None, :] - axis_pt
    dist_axis = np.sqrt((off * off).sum(axis=2))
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
    _rows: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)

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
        object.__setattr__(self, "_rows", _kernel_rows(self.packed))

    def known_only(self) -> World:
        """The world global planners may see: the tank and the ``known=True`` obstacles."""
        return World(self.tank, tuple(o for o in self.obstacles if o.known))

    def _query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-primitive signed distances (N, n+1) and closest points (N, n+1, 3), in numpy."""
        p = _points(points)
        pk = self.packed
        n_obs = len(self.obstacles)
        dist = np.empty((len(p), n_obs + 1))
        closest = np.empty((len(p), n_obs + 1, 3))
        parts = [(np.zeros(1, dtype=int), _tank_query(pk.tank_size, p))]
        if len(pk.cyl_index):
            parts.append(
                (1 + pk.cyl_index, _cylinder_query(pk.cyl_center, pk.cyl_radius, pk.cyl_z, p))
            )
        if len(pk.seg_index):
            parts.append((1 + pk.seg_index, _segment_query(pk.seg_a, pk.seg_b, pk.seg_radius, p)))
        if len(pk.box_index):
            parts.append((1 + pk.box_index, _box_query(pk.box_min, pk.box_max, p)))
        for cols, (d, c) in parts:
            dist[:, cols] = d.reshape(len(p), len(cols))
            closest[:, cols] = c.reshape(len(p), len(cols), 3)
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
        dist, finite = _distances(kernel_array(_shaped(points)), *self._rows)
        if not finite:
            raise InputError(_NOT_FINITE)
        return dist

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance to the nearest obstacle surface [m], shape (N,).

        ``> 0`` in free space, ``< 0`` inside an obstacle or outside the tank.
        """
        return self.obstacle_distances(points).min(axis=1)

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (N,) and the closest obstacle-surface point (N, 3) [m]."""
        dist, closest = self._query(points)
        k = np.argmin(dist, axis=1)
        rows = np.arange(len(dist))
        return dist[rows, k], closest[rows, k]
