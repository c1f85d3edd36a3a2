"""Worst clearance per fault class: full stick at a wall, a valve and a wire, both modes.

Flies the fault model of ``docs/safety.md`` (the flights of ``tests/test_sensor_faults.py``)
with the detection memory on (the default) and off, and prints one markdown row per
fault class: the worst clearance over wall / valve / wire × range / targets, and where
the drone came to rest (its final clearance). Usage::

    python benchmarks/sensor_faults.py [--jobs 2] [--filter t_delay=0.5 --filter t_lag=0.25]

``--filter KEY=VALUE`` (repeatable, TOML values) adds a ``[filter]`` key to every flight.
"""

from __future__ import annotations

import argparse
import tomllib
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from safefly.scenarios import simulate
from safefly.scenarios.faults import FAULT_CLASSES, PUSH_OBSTACLES, push_scenario
from safefly.sim.metrics import metrics


def fly(case: tuple[str, str, str, bool, dict[str, Any]]) -> tuple[str, bool, float, float]:
    fault, obstacle, mode, memory, extra = case
    sc = push_scenario(fault, obstacle, mode, {**extra, "persistence": memory})
    log = simulate(sc)
    return fault, memory, metrics(log, sc)["min_clearance"], float(log.clearance[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--filter", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    extra = {}
    for item in args.filter:
        key, _, value = item.partition("=")
        extra[key] = tomllib.loads(f"v = {value}")["v"]
    cases = [
        (f, o, m, mem, extra)
        for f in FAULT_CLASSES
        for o in sorted(PUSH_OBSTACLES)
        for m in ("range", "targets")
        for mem in (True, False)
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(fly, cases))
    print("| fault class | worst clearance, memory on [m] | at rest [m] | memory off [m] |")
    print("|---|---|---|---|")
    for f in FAULT_CLASSES:
        on = [r for r in rows if r[0] == f and r[1]]
        off = [r for r in rows if r[0] == f and not r[1]]
        rest = f"{min(r[3] for r in on):.2f}–{max(r[3] for r in on):.2f}"
        print(f"| {f} | {min(r[2] for r in on):.3f} | {rest} | {min(r[2] for r in off):.3f} |")


if __name__ == "__main__":
    main()
