"""Longer seeded closed-loop sweep than ``tests/test_closed_loop_random.py``; prints a table.

Usage: ``python benchmarks/closed_loop_sweep.py [N_FLIGHTS] [NOISE_STD_M]`` (default 60, 0.02).
"""

from __future__ import annotations

import sys

import numpy as np

from safefly.scenarios import simulate
from safefly.scenarios.random_push import D_SAFE, random_scenario
from safefly.sim.metrics import metrics


def main() -> None:
    """Fly the sweep and print one line per flight plus a summary."""
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 60
    noise = float(sys.argv[2]) if len(sys.argv) > 2 else 0.02
    print(f"{'seed':>4} {'mode':>8} {'obstacle':>9} {'min_clear':>9} {'collided':>8} {'p99_us':>7}")
    worst, hits = np.inf, 0
    for seed in range(n):
        sc = random_scenario(seed, duration=8.0, noise_std=noise)
        log = simulate(sc)
        m = metrics(log, sc)
        worst = min(worst, m["min_clearance"])
        hits += int(m["collided"])
        kind = type(sc.world.obstacles[0]).__name__ if sc.world.obstacles else "none"
        p99 = m["filter_us"]["p99"] if m["filter_us"] else float("nan")
        print(
            f"{seed:>4} {sc.radar.mode:>8} {kind:>9} {m['min_clearance']:>9.3f}"
            f" {m['collided']!s:>8} {p99:>7.0f}"
        )
    print(f"flights {n}  noise {noise} m  collisions {hits}  worst clearance {worst:.3f} m")
    print(f"worst d_safe violation {max(0.0, D_SAFE - worst):.3f} m")


if __name__ == "__main__":
    main()
