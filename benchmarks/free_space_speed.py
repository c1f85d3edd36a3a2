"""Time per boolean scan of the free-space memory (``FreeSpaceMemory.update``).

Flies a straight line past the thesis-reactive-2 valves (30 x 30 x 20 m tank, 0.25 m
cells) with a slowly turning, slightly tilted body, and prints the median and p99 time
of one update [µs] for the six-sector ring and for the ring plus up/down sensors, with
the median over the flown controller tick measured first in the same run (the tick of
``radar_speed.py``: ``SafetyController.update`` on ``valve-push``).

Usage::

    python benchmarks/free_space_speed.py [--scans 400]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from radar_speed import flown_tick  # benchmarks/ is the script's directory

from safefly.radar import FreeSpaceMemory, RadarArray, RadarConfig, RadarFaults
from safefly.scenarios import load_scenario
from safefly.state import rotation_zxy


def run(scans: int, up_down: bool) -> tuple[float, float, float]:
    """Median and p99 update time [µs] and the mean number of detecting sensors."""
    sc = load_scenario("thesis-reactive-2")
    radar = RadarArray(RadarConfig(mode="boolean", up_down=up_down), RadarFaults(), sc.world)
    mem = FreeSpaceMemory(sc.world.tank.size)
    times, det = [], []
    for k in range(scans):
        t = 0.05 * k
        p = np.array([15.0 + 0.5 * np.sin(0.3 * t), 4.0 + 16.0 * k / scans, 10.0])
        rot = rotation_zxy(np.array([0.05 * np.sin(t), 0.04 * np.cos(t), np.pi / 2 + 0.2 * t]))
        scan = radar.scan(t, p, rot)
        t0 = time.perf_counter()
        mem.update(scan, p)
        times.append(time.perf_counter() - t0)
        det.append(int(scan.detected.sum()))
    us = np.array(times[5:]) * 1e6
    return float(np.median(us)), float(np.percentile(us, 99)), float(np.mean(det))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=400)
    args = parser.parse_args()
    tick, tick99 = flown_tick()
    label = "flown controller tick (valve-push, targets, memory, hold)"
    print(f"{label}: {tick:5.0f} / {tick99:5.0f} µs")
    for up_down in (False, True):
        med, p99, det = run(args.scans, up_down)
        label = "6 sectors + up/down" if up_down else "6 sectors"
        print(
            f"{label:20s}: median {med:5.0f} µs, p99 {p99:5.0f} µs ({det:.1f} detecting), "
            f"{med / tick:.2f} of the flown tick"
        )


if __name__ == "__main__":
    main()
