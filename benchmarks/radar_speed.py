"""Print the cost of one radar scan (µs) in a tank with a few obstacles.

Run: ``python benchmarks/radar_speed.py``. Prints median and p99 per mode, for
random poses inside the tank (drone level and tilted), then the scan cost in the
empty tank at its centre and near the corner [2, 2, 18] (the sim-speed case;
``range`` mode, 6 + 2 sensors, small random tilts).
"""

from __future__ import annotations

import time

import numpy as np

from safefly.radar import RadarArray, RadarConfig, RadarFaults
from safefly.state import rotation_zxy
from safefly.world import Box, Cylinder, Segment, Tank, World


def bench_world() -> World:
    """The benchmark tank: 20 m cube with a valve, a pipe, a wire, a box and a column."""
    return World(
        Tank((20.0, 20.0, 20.0)),
        (
            Cylinder((2.0, 10.0), 1.0, (0.0, 20.0)),
            Cylinder((14.0, 6.0), 0.3, (0.0, 8.0)),
            Segment((0.0, 5.0, 15.0), (20.0, 5.0, 15.0), 0.2),
            Segment((0.0, 12.0, 10.0), (20.0, 12.0, 10.0), 0.005),
            Box((8.0, 8.0, 0.0), (12.0, 12.0, 4.0)),
        ),
    )


def run(mode: str, up_down: bool, n: int = 2000, seed: int = 0) -> tuple[float, float]:
    """Median and p99 time of one ``scan`` [µs] over ``n`` random poses."""
    rng = np.random.default_rng(seed)
    cfg = RadarConfig(mode=mode, up_down=up_down)
    faults = RadarFaults(noise_std=0.02, seed=seed)
    radar = RadarArray(cfg, faults, bench_world())
    poses = rng.uniform(1.0, 19.0, (n, 3))
    eulers = rng.uniform(-0.3, 0.3, (n, 3)) * np.array([1.0, 1.0, 10.0])
    rots = [rotation_zxy(e) for e in eulers]
    times = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        radar.scan(0.05 * i, poses[i], rots[i])
        times[i] = time.perf_counter() - t0
    return float(np.median(times) * 1e6), float(np.percentile(times, 99) * 1e6)


def run_empty(
    position: tuple[float, float, float], n: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """Median and p99 time of one ``range`` scan [µs] in the empty 20 m tank at ``position``."""
    rng = np.random.default_rng(seed)
    radar = RadarArray(RadarConfig(mode="range", up_down=True), RadarFaults(), World(Tank()))
    p = np.array(position, dtype=float)
    rots = [rotation_zxy(e) for e in rng.uniform(-0.1, 0.1, (n, 3)) * np.array([1, 1, 30])]
    times = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        radar.scan(0.05 * i, p, rots[i])
        times[i] = time.perf_counter() - t0
    return float(np.median(times) * 1e6), float(np.percentile(times, 99) * 1e6)


def main() -> None:
    """Print µs per scan for each output level, 6 and 6+2 sensors, and the empty-tank cases."""
    print("radar scan cost, tank 20 m + 5 obstacles, random poses (median / p99 µs)")
    for up_down in (False, True):
        for mode in ("boolean", "range", "targets"):
            med, p99 = run(mode, up_down)
            sensors = 8 if up_down else 6
            print(f"  {mode:8s} {sensors} sensors: {med:7.1f} / {p99:7.1f}")
    print("empty 20 m tank, range, 8 sensors (median / p99 µs)")
    for name, pos in (
        ("centre [10, 10, 10]", (10.0, 10.0, 10.0)),
        ("corner [2, 2, 18]", (2.0, 2.0, 18.0)),
    ):
        med, p99 = run_empty(pos)
        print(f"  {name:20s}: {med:7.1f} / {p99:7.1f}")


if __name__ == "__main__":
    main()
