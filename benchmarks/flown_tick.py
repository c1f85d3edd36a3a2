"""What one flown tick costs, beside the floor: the bare backend solve of the same QPs.

Each scenario is flown once in the simulator with :class:`SafetyController`; its
observations are kept and replayed, in order, to

* a fresh controller: ``SafetyController.update`` (radar conversion, free-space memory
  for boolean scans, altitude hold, wall-follow tasks, the filter),
* a fresh :class:`SafetyFilter` given exactly the calls the controller made
  (``filter()`` alone, detection memory and blind-zone rows included),

and the floor of each tick is the backend time of the QPs that tick's ``filter()`` solved
(``FilterResult.solve_us``: bounds update and solve from Python, as a bare DAQP call).
Ticks where the pilot's command passes without a QP have a floor of 0 and are counted
apart. Prints per scenario the thread-CPU p50/p99 [µs] and the ratios to the floor's
p50 over the ticks that solved, all from one run.

Usage::

    python benchmarks/flown_tick.py [--scenarios valve-push filter-slide ...]
"""

from __future__ import annotations

import argparse
import gc
import os
import time
from typing import Any

import numpy as np

from safefly import SafetyFilter
from safefly.filter.controller import SafetyController
from safefly.scenarios import load_scenario, simulate

SCENARIOS = (
    "valve-push",  # range, up/down, altitude hold, detection memory
    "filter-slide",  # targets, a slide along a wall
    "thesis-reactive-1",  # boolean scans through the free-space memory
    "filter-wallfollow",  # targets, wall-follow tasks
    "wall-follow",  # wall-follow demonstration
)


class _Recorder(SafetyController):
    """A controller that keeps every observation it is given."""

    def __init__(self, scenario: Any) -> None:
        super().__init__(scenario)
        self.observations: list[Any] = []

    def update(self, obs: Any) -> Any:
        self.observations.append(obs)
        return super().update(obs)


def _pct(a: np.ndarray, q: float) -> float:
    return float(np.percentile(a, q)) if len(a) else float("nan")


def measure(name: str) -> dict[str, Any]:
    """Fly ``name`` once, replay it to a controller and to a filter; times in µs."""
    scenario = load_scenario(name)
    rec = _Recorder(scenario)
    simulate(scenario, controller=rec)
    obs = rec.observations

    ctl = SafetyController(scenario)
    calls: list[tuple[tuple, dict]] = []
    inner = ctl.filter.filter

    def keep(*args: Any, **kwargs: Any) -> Any:
        calls.append((args, kwargs))
        return inner(*args, **kwargs)

    ctl.filter.filter = keep  # type: ignore[method-assign]
    ctl.update(obs[0])  # warm-up (layout, solver set-up)
    ctl.reset()
    calls.clear()
    update_us = np.empty(len(obs))
    gc.disable()
    for i, o in enumerate(obs):
        c0 = time.thread_time()
        ctl.update(o)
        update_us[i] = (time.thread_time() - c0) * 1e6
    gc.enable()

    filt = SafetyFilter(ctl.filter.config)
    filt.filter(*calls[0][0], **calls[0][1])
    filt.reset()
    filter_us = np.empty(len(calls))
    floor_us = np.empty(len(calls))
    gc.disable()
    for i, (args, kwargs) in enumerate(calls):
        c0 = time.thread_time()
        res = filt.filter(*args, **kwargs)
        filter_us[i] = (time.thread_time() - c0) * 1e6
        floor_us[i] = res.solve_us
    gc.enable()
    solved = floor_us > 0.0
    return {
        "name": name,
        "mode": scenario.radar.mode if scenario.radar is not None else "-",
        "ticks": len(obs),
        "passed": int((~solved).sum()),
        "update": update_us,
        "filter": filter_us,
        "floor": floor_us[solved],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    args = parser.parse_args()
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}; thread CPU [µs]")
    head = (
        f"{'scenario':20s} {'mode':8s} {'ticks':>5s} {'no QP':>5s} {'floor p50':>9s} "
        f"{'filter p50':>10s} {'p99':>7s} {'update p50':>10s} {'p99':>7s} "
        f"{'filter/floor':>12s} {'update/floor':>12s}"
    )
    print(head)
    for name in args.scenarios:
        r = measure(name)
        fl = _pct(r["floor"], 50)
        f50, u50 = _pct(r["filter"], 50), _pct(r["update"], 50)
        print(
            f"{r['name']:20s} {r['mode']:8s} {r['ticks']:5d} {r['passed']:5d} {fl:9.1f} "
            f"{f50:10.1f} {_pct(r['filter'], 99):7.1f} {u50:10.1f} {_pct(r['update'], 99):7.1f} "
            f"{f50 / fl:12.1f} {u50 / fl:12.1f}"
        )


if __name__ == "__main__":
    main()
