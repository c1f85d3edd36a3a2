"""Time of ``SafetyController.update`` with and without the stick-pilot altitude hold.

Flies ``valve-push`` (full stick into a valve; the braking cones of the pitched body
would make the drone climb without the hold) several times each way and prints the
median and p99 of one controller tick [µs] and how many ticks needed the cascade's
``tasks:soft`` re-solve (the hold outranking the reachable-velocity rows).

Usage::

    python benchmarks/hold_latency.py [--runs 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from safefly.controller import Command, Observation
from safefly.filter.controller import SafetyController
from safefly.scenarios import load_scenario
from safefly.sim import Simulator


class _Timed(SafetyController):
    """SafetyController that records the wall time of every ``update``."""

    def __init__(self, scenario: object) -> None:
        super().__init__(scenario)
        self.times: list[float] = []
        self.soft = 0

    def update(self, obs: Observation) -> Command:
        t0 = time.perf_counter()
        cmd = super().update(obs)
        self.times.append(time.perf_counter() - t0)
        self.soft += bool(getattr(cmd.diagnostics, "hold_soft_dropped", False))
        return cmd


def run(hold: bool, runs: int) -> tuple[float, float, int, int]:
    """Median and p99 tick time [µs], ticks and soft re-solves over ``runs`` flights."""
    sc = load_scenario("valve-push")
    sc = dataclasses.replace(sc, filter={**sc.filter, "hold_altitude": hold})
    ctl = _Timed(sc)
    for _ in range(runs):
        ctl.reset()
        Simulator(sc, ctl).run()
    us = np.array(ctl.times) * 1e6
    return float(np.median(us)), float(np.percentile(us, 99)), len(us), ctl.soft


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    for hold in (True, False):
        med, p99, n, soft = run(hold, args.runs)
        print(
            f"hold_altitude={str(hold).lower():5s}: update() median {med:4.0f} µs, "
            f"p99 {p99:5.0f} µs over {n} ticks, tasks:soft re-solves {soft}"
        )


if __name__ == "__main__":
    main()
