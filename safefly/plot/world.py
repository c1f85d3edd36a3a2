"""Drawing the tank and the obstacles (thesis table 5.1 colours).

Tank edges black; obstacles cyan with magenta edges; obstacles only the radar
can find (``known = false``) get dashed edges.
"""

from __future__ import annotations

from typing import Any

import numpy as np

OBSTACLE_FACE = "cyan"
OBSTACLE_EDGE = "magenta"
TANK_EDGE = "black"


def _style(obstacle: Any) -> str:
    return "-" if bool(getattr(obstacle, "known", True)) else "--"


def _kind(obstacle: Any) -> str:
    return type(obstacle).__name__.lower()


def _box_corners(obstacle: Any) -> tuple[np.ndarray, np.ndarray]:
    lo = getattr(obstacle, "min", None)
    hi = getattr(obstacle, "max", None)
    if lo is None or hi is None:
        lo, hi = obstacle.lo, obstacle.hi
    return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)


def tank_size(world: Any) -> np.ndarray:
    """Tank extent (3,) [m]."""
    return np.asarray(world.tank.size, dtype=float)


def draw_top(ax: Any, world: Any) -> None:
    """Tank outline and obstacles seen from above (x right, y up) on a 2D axes."""
    from matplotlib.patches import Circle, Rectangle

    sx, sy, _ = tank_size(world)
    ax.add_patch(Rectangle((0, 0), sx, sy, fill=False, edgecolor=TANK_EDGE, linewidth=2.0))
    for ob in world.obstacles:
        kind, ls = _kind(ob), _style(ob)
        if kind == "cylinder":
            c = np.asarray(ob.center, dtype=float)
            ax.add_patch(
                Circle(
                    (c[0], c[1]),
                    float(ob.radius),
                    facecolor=OBSTACLE_FACE,
                    edgecolor=OBSTACLE_EDGE,
                    linestyle=ls,
                    linewidth=1.5,
                    alpha=0.8,
                )
            )
        elif kind == "segment":
            a, b = np.asarray(ob.a, dtype=float), np.asarray(ob.b, dtype=float)
            ax.plot([a[0], b[0]], [a[1], b[1]], color=OBSTACLE_EDGE, linestyle=ls, linewidth=2.5)
        elif kind == "box":
            lo, hi = _box_corners(ob)
            ax.add_patch(
                Rectangle(
                    (lo[0], lo[1]),
                    hi[0] - lo[0],
                    hi[1] - lo[1],
                    facecolor=OBSTACLE_FACE,
                    edgecolor=OBSTACLE_EDGE,
                    linestyle=ls,
                    linewidth=1.5,
                    alpha=0.8,
                )
            )
    pad = 0.5
    ax.set_xlim(-pad, sx + pad)
    ax.set_ylim(-pad, sy + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _box_edges(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    edges = []
    for i in range(8):
        for j in range(i + 1, 8):
            if np.count_nonzero(corners[i] != corners[j]) == 1:
                edges.append(corners[[i, j]])
    return edges


def draw_3d(ax: Any, world: Any) -> None:
    """Tank edges and obstacles on a 3D axes."""
    size = tank_size(world)
    for e in _box_edges(np.zeros(3), size):
        ax.plot(e[:, 0], e[:, 1], e[:, 2], color=TANK_EDGE, linewidth=1.0)
    theta = np.linspace(0.0, 2.0 * np.pi, 40)
    for ob in world.obstacles:
        kind, ls = _kind(ob), _style(ob)
        if kind == "cylinder":
            c = np.asarray(ob.center, dtype=float)
            z = np.asarray(ob.z, dtype=float)
            r = float(ob.radius)
            xs, ys = c[0] + r * np.cos(theta), c[1] + r * np.sin(theta)
            tt, zz = np.meshgrid(theta, z)
            ax.plot_surface(
                c[0] + r * np.cos(tt),
                c[1] + r * np.sin(tt),
                zz,
                color=OBSTACLE_FACE,
                alpha=0.35,
                linewidth=0,
            )
            for zi in z:
                ax.plot(xs, ys, np.full_like(xs, zi), color=OBSTACLE_EDGE, linestyle=ls)
        elif kind == "segment":
            a, b = np.asarray(ob.a, dtype=float), np.asarray(ob.b, dtype=float)
            ax.plot(
                [a[0], b[0]],
                [a[1], b[1]],
                [a[2], b[2]],
                color=OBSTACLE_EDGE,
                linestyle=ls,
                linewidth=2.0,
            )
        elif kind == "box":
            lo, hi = _box_corners(ob)
            for e in _box_edges(lo, hi):
                ax.plot(e[:, 0], e[:, 1], e[:, 2], color=OBSTACLE_EDGE, linestyle=ls)
    ax.set_xlim(0, size[0])
    ax.set_ylim(0, size[1])
    ax.set_zlim(0, size[2])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


BAND_COLOR = "orange"


def draw_margin_top(ax: Any, world: Any, margin: float) -> None:
    """Top view of the band within ``margin`` [m] of every surface (walls and obstacles).

    Drawn as a translucent orange band with a dashed outer edge: the drone's centre
    must stay outside it (pass ``d_safe + body radius``).
    """
    from matplotlib.patches import Circle, PathPatch, Rectangle
    from matplotlib.path import Path as MplPath

    if margin <= 0.0:
        return
    sx, sy, _ = tank_size(world)
    kw = {"facecolor": BAND_COLOR, "alpha": 0.25, "edgecolor": "none", "zorder": 0.5}
    edge = {"fill": False, "edgecolor": BAND_COLOR, "linestyle": "--", "linewidth": 1.0}
    # walls: the frame between the tank outline and the outline shrunk by the margin
    outer = [(0, 0), (sx, 0), (sx, sy), (0, sy), (0, 0)]
    m = min(margin, sx / 2, sy / 2)
    inner = [(m, m), (m, sy - m), (sx - m, sy - m), (sx - m, m), (m, m)]
    codes = [MplPath.MOVETO] + [MplPath.LINETO] * 3 + [MplPath.CLOSEPOLY]
    ax.add_patch(PathPatch(MplPath(outer + inner, codes + codes), **kw))
    ax.add_patch(Rectangle((m, m), sx - 2 * m, sy - 2 * m, **edge))
    for ob in world.obstacles:
        kind = _kind(ob)
        if kind == "cylinder":
            c = np.asarray(ob.center, dtype=float)
            r = float(ob.radius) + margin
            ax.add_patch(Circle((c[0], c[1]), r, **kw))
            ax.add_patch(Circle((c[0], c[1]), r, **edge))
        elif kind == "box":
            lo, hi = _box_corners(ob)
            ax.add_patch(
                Rectangle(
                    (lo[0] - margin, lo[1] - margin),
                    hi[0] - lo[0] + 2 * margin,
                    hi[1] - lo[1] + 2 * margin,
                    **kw,
                )
            )
        elif kind == "segment":
            a, b = np.asarray(ob.a, dtype=float)[:2], np.asarray(ob.b, dtype=float)[:2]
            r = float(getattr(ob, "radius", 0.0)) + margin
            d = b - a
            n = float(np.linalg.norm(d))
            normal = np.array([-d[1], d[0]]) / n if n > 1e-9 else np.array([0.0, 1.0])
            quad = [a + r * normal, b + r * normal, b - r * normal, a - r * normal]
            ax.add_patch(PathPatch(MplPath([*map(tuple, quad), tuple(quad[0])], codes), **kw))
            for p in (a, b):
                ax.add_patch(Circle((p[0], p[1]), r, **kw))
