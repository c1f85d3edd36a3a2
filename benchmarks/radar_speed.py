"""Print the cost of one radar scan (µs) in a tank with 5 and with 10 obstacles.

Run: ``python benchmarks/radar_speed.py``. Prints median and p99 per mode, for
random poses inside the tank (drone level and tilted), then the scan cost in the
empty tank at its centre and near the corner [2, 2, 18] (the sim-speed case;
``range`` mode, 6 + 2 sensors, small random tilts), and beside them the flown
controller tick (``SafetyController.update`` on ``valve-push``: targets, memory,
altitude hold) measured in the same run. The radar's numba kernels are loaded from
their cache (or, the first time, compiled) by the flown tick's warm-up, before any
scan is timed.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from safefly.radar import RadarArray, RadarConfig, RadarFaults
from safefly.scenarios import simulator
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


def crowded_world() -> World:
    """:func:`bench_world` with five more obstacles: a second column, wires, crates."""
    base = bench_world()
    return World(
        base.tank,
        (
            *base.obstacles,
            Cylinder((16.0, 15.0), 0.6, (2.0, 14.0)),
            Segment((3.0, 3.0, 3.0), (8.0, 6.0, 12.0), 0.3),
            Segment((10.0, 0.0, 6.0), (10.0, 20.0, 6.0), 0.01),
            Box((15.0, 1.0, 12.0), (17.0, 4.0, 13.0)),
            Box((5.0, 15.0, 8.0), (5.3, 19.0, 16.0)),
        ),
    )


def run(
    mode: str, up_down: bool, n: int = 2000, seed: int = 0, world: World | None = None
) -> tuple[float, float]:
    """Median and p99 time of one ``scan`` [µs] over ``n`` random poses."""
    rng = np.random.default_rng(seed)
    cfg = RadarConfig(mode=mode, up_down=up_down)
    faults = RadarFaults(noise_std=0.02, seed=seed)
    radar = RadarArray(cfg, faults, bench_world() if world is None else world)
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


def flown_tick(scenario: str = "valve-push") -> tuple[float, float]:
    """Median and p99 time of the high-level controller's tick [µs] flying ``scenario``."""
    sim = simulator(scenario)
    sim.run()  # warm-up
    ctrl = sim.controller
    update = ctrl.update
    times: list[float] = []

    def timed(obs: Any) -> Any:
        t0 = time.perf_counter()
        out = update(obs)
        times.append(time.perf_counter() - t0)
        return out

    ctrl.update = timed  # type: ignore[method-assign]
    sim.run()
    return 1e6 * statistics.median(times), float(np.percentile(times, 99) * 1e6)


def main() -> None:
    """Print µs per scan for each output level, 6 and 6+2 sensors, and the empty-tank cases."""
    med, p99 = flown_tick()
    print(f"flown controller tick (valve-push, targets, memory, hold): {med:7.1f} / {p99:7.1f}")
    for label, world in (("5", bench_world()), ("10", crowded_world())):
        print(f"radar scan cost, tank 20 m + {label} obstacles, random poses (median / p99 µs)")
        for up_down in (False, True):
            for mode in ("boolean", "range", "targets"):
                med, p99 = run(mode, up_down, world=world)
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
