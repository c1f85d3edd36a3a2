"""Where a hybrid flight's time goes: the closed loop and its parts, as real-time factors.

Flies each named scenario once with its own algorithm and prints, per flight, the
simulated time over the CPU time of the whole loop and of its parts: the radar
simulation, the low-level stack, the hybrid layer itself (local map, planner, global
cascade: the controller's tick without the radar filter under it) and the radar filter.

    python benchmarks/hybrid_speed.py                       # hybrid-* and mission-*
    python benchmarks/hybrid_speed.py hybrid-pipes:targets  # NAME[:radar mode]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

from safefly.scenarios import load_scenario, scenario_names, simulator

PARTS = ("loop", "radar", "stack", "hybrid", "filter")


def _timed(spent: dict[str, float], key: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` that adds its CPU time [s] to ``spent[key]``."""

    def call(*args: Any, **kwargs: Any) -> Any:
        c0 = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[key] += time.process_time() - c0

    return call


def measure(spec: str) -> dict[str, float]:
    """CPU seconds of the loop and its parts for one flight of ``NAME[:mode]``.

    Returns
    -------
    dict
        ``sim`` (simulated seconds) and one entry per name in :data:`PARTS` [s].
    """
    name, _, mode = spec.partition(":")
    sc = load_scenario(name)
    if mode:
        sc = dataclasses.replace(sc, radar=dataclasses.replace(sc.radar, mode=mode))
    sim = simulator(sc)
    spent: dict[str, float] = defaultdict(float)
    ctl = sim.controller
    ctl.update = _timed(spent, "controller", ctl.update)
    if getattr(ctl, "filter", None) is not None:
        ctl.filter.filter = _timed(spent, "filter", ctl.filter.filter)
    if sim.radar is not None:
        sim.radar.scan = _timed(spent, "radar", sim.radar.scan)
    sim.stack.tick = _timed(spent, "stack", sim.stack.tick)
    c0 = time.process_time()
    log = sim.run()
    spent["loop"] = time.process_time() - c0
    spent["hybrid"] = spent["controller"] - spent["filter"]
    return {"sim": float(log.t[-1]), **{k: spent[k] for k in PARTS}}


def main() -> None:
    """Print one markdown row per flight."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("specs", nargs="*", help="NAME[:radar mode] (default: hybrid-*, mission-*)")
    args = parser.parse_args()
    specs = args.specs or [
        n for n in scenario_names() if n.startswith("hybrid-") or n.startswith("mission-")
    ]
    print("| flight | simulated [s] | " + " | ".join(f"{p} [x real time]" for p in PARTS) + " |")
    print("|---|---:|" + "---:|" * len(PARTS))
    for spec in specs:
        r = measure(spec)
        cells = [f"{r['sim'] / r[p]:.0f}" if r[p] > 0 else "-" for p in PARTS]
        print(f"| `{spec}` | {r['sim']:.0f} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
