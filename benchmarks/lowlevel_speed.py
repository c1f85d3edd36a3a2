"""Speed of the low-level stack alone: µs per 50 ms tick and real-time factor.

Run: ``python benchmarks/lowlevel_speed.py [--ticks N]``.  Flies the thesis y-step
(position mode) and a velocity-mode segment, with the compiled (C) Function when a
compiler is available and with the casadi VM.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from safefly.control import LowLevelStack
from safefly.control.compile import find_compiler
from safefly.model import hover_trim


def measure(stack: LowLevelStack, ticks: int) -> np.ndarray:
    """Wall time of each ``tick`` call [s], shape (ticks,)."""
    x = hover_trim(stack.params, np.array([2.0, 2.0, 18.0])).x
    xr = stack.initial_reference(x)
    times = np.empty(ticks)
    for k in range(ticks):
        mode, target = ("position", np.array([2.0, 18.0, 18.0]))
        if k >= ticks // 2:
            mode, target = ("velocity", np.array([1.0, -1.0, 0.0]))
        t0 = time.perf_counter()
        res = stack.tick(x, xr, mode, target, 0.0)
        times[k] = time.perf_counter() - t0
        x, xr = res.x, res.xr
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ticks", type=int, default=2000)
    args = parser.parse_args()
    variants = [("vm", False)] + ([("compiled", True)] if find_compiler() else [])
    for label, compiled in variants:
        t0 = time.perf_counter()
        stack = LowLevelStack(compile=compiled)
        build = time.perf_counter() - t0
        times = measure(stack, args.ticks)
        p50, p99 = np.percentile(times, [50, 99]) * 1e6
        rtf = stack.dt / times.mean()
        print(
            f"{label:9s} build {build:6.2f} s  tick p50 {p50:7.1f} us  p99 {p99:7.1f} us  "
            f"mean {times.mean() * 1e6:7.1f} us  real-time factor {rtf:8.0f}x"
        )


if __name__ == "__main__":
    main()
