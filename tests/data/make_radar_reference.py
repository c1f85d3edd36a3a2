"""Write ``radar_reference.npz``: radar and free-space outputs the geometry must keep.

Run ``python tests/data/make_radar_reference.py`` only to record a deliberate change
of the radar's outputs; ``tests/test_radar_reference.py`` compares the current code
with the file (ranges and points to 1e-9 m).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from safefly.radar import FreeSpaceMemory, RadarArray, RadarConfig, RadarFaults
from safefly.state import rotation_zxy
from safefly.world import Box, Cylinder, Segment, Tank, World

OUT = Path(__file__).with_name("radar_reference.npz")
N_POSES = 120


def reference_world() -> World:
    """A 20 m tank with ten obstacles of every primitive type, some touching the walls."""
    return World(
        Tank((20.0, 20.0, 20.0)),
        (
            Cylinder((2.0, 10.0), 1.0, (0.0, 20.0)),
            Cylinder((14.0, 6.0), 0.3, (0.0, 8.0)),
            Cylinder((6.0, 15.0), 0.5, (3.0, 7.0)),
            Segment((0.0, 5.0, 15.0), (20.0, 5.0, 15.0), 0.2),
            Segment((0.0, 12.0, 10.0), (20.0, 12.0, 10.0), 0.005),
            Segment((4.0, 4.0, 4.0), (9.0, 7.0, 11.0), 0.4),
            Segment((15.0, 15.0, 2.0), (15.0, 15.0, 2.0 + 1e-3), 0.6),
            Box((8.0, 8.0, 0.0), (12.0, 12.0, 4.0)),
            Box((16.0, 2.0, 9.0), (18.0, 6.0, 11.0)),
            Box((10.0, 14.0, 12.0), (10.2, 19.0, 18.0)),
        ),
    )


def poses(n: int = N_POSES, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 3) [m] and ZXY Euler angles (n, 3) [rad]: random, level and tilted."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.5, 19.5, (n, 3))
    eul = rng.uniform(-0.4, 0.4, (n, 3)) * np.array([1.0, 1.0, 8.0])
    eul[: n // 4, :2] = 0.0  # a quarter level
    return pos, eul


def record() -> dict[str, np.ndarray]:
    """Every output that the equivalence test compares, keyed by name."""
    world = reference_world()
    pos, eul = poses()
    out: dict[str, np.ndarray] = {"position": pos, "euler": eul}
    faults = RadarFaults(noise_std=0.02, seed=3)
    for up_down in (False, True):
        tag = "ud" if up_down else "ring"
        exact = RadarArray(RadarConfig(mode="targets", up_down=up_down), RadarFaults(), world)
        dist, pts, tables = [], [], []
        for p, e in zip(pos, eul, strict=True):
            d, q = exact.true_hits(p, rotation_zxy(e))
            dist.append(d)
            pts.append(q)
            _, tg = exact.true_targets(p, rotation_zxy(e))
            tables.append(_pad(tg, 3))
        out[f"{tag}_hits"] = np.array(dist)
        out[f"{tag}_points"] = np.array(pts)
        out[f"{tag}_targets"] = np.array(tables)
        for mode in ("boolean", "range", "targets"):
            radar = RadarArray(RadarConfig(mode=mode, up_down=up_down), faults, world)
            ranges, det, tgts = [], [], []
            for k, (p, e) in enumerate(zip(pos, eul, strict=True)):
                scan = radar.scan(0.05 * k, p, rotation_zxy(e))
                ranges.append(scan.ranges)
                det.append(scan.detected)
                if mode == "targets":
                    tgts.append(_pad(list(scan.targets), 3))
            out[f"{tag}_{mode}_ranges"] = np.array(ranges)
            out[f"{tag}_{mode}_detected"] = np.array(det)
            if mode == "targets":
                out[f"{tag}_{mode}_tables"] = np.array(tgts)
        out[f"{tag}_memory_bounds"] = _memory(world, up_down)
    return out


def _memory(world: World, up_down: bool) -> np.ndarray:
    """Free-space bounds (n, S) along a line through the reference world."""
    radar = RadarArray(RadarConfig(mode="boolean", up_down=up_down), RadarFaults(), world)
    mem = FreeSpaceMemory(world.tank.size)
    rows = []
    for k in range(N_POSES):
        t = 0.05 * k
        p = np.array([3.0 + 14.0 * k / N_POSES, 8.0 + 2.0 * np.sin(0.4 * t), 9.0 + np.cos(t)])
        rot = rotation_zxy(np.array([0.05 * np.sin(t), 0.04 * np.cos(t), 0.3 * t]))
        rows.append(mem.update(radar.scan(t, p, rot), p).bounds)
    return np.array(rows)


def _pad(tables: list[np.ndarray], k: int) -> np.ndarray:
    """Per-sensor target tables (n_i, 4) padded with nan to (S, k, 4)."""
    out = np.full((len(tables), k, 4), np.nan)
    for i, t in enumerate(tables):
        out[i, : len(t)] = t
    return out


if __name__ == "__main__":
    np.savez_compressed(OUT, **record())
    print(f"wrote {OUT}")
