"""Real-time factor of the closed loop: the thesis' PID y-step with the radar on.

Target: >= 200x real time. Usage::

    python benchmarks/sim_speed.py [--repeat 5] [--scenario pid-step]

Prints the per-run real-time factor (simulated seconds / wall seconds of the
loop), the median, and a per-tick breakdown (radar scan, controller, low-level
stack) measured separately on the same scenario.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from safefly.algorithms import make_controller
from safefly.controller import Observation
from safefly.scenarios import load_scenario, simulator
from safefly.sim.loop import Simulator
from safefly.sim.metrics import metrics
from safefly.sim.pilots import make_pilot
from safefly.state import VehicleState, rotation_zxy


def breakdown(sim: Simulator, n: int = 400) -> dict[str, float]:
    """Median µs per call of the radar scan, the controller and the stack tick."""
    sc = sim.scenario
    x = sc.initial_state
    xr = sim.stack.initial_reference(x)
    pilot = make_pilot(sc.pilot, sc.start_yaw)
    ctrl = make_controller(sim.algorithm, sc)
    out: dict[str, list[float]] = {"radar": [], "controller": [], "stack": []}
    for k in range(n):
        t = k * sim.dt_tick
        t0 = time.perf_counter()
        scan = sim.radar.scan(t, x[0:3], rotation_zxy(x[6:9])) if sim.radar else None
        t1 = time.perf_counter()
        cmd = ctrl.update(
            Observation(t, VehicleState.from_vector(t, x), scan, pilot(t, x[0:3]), sim.dt_tick)
        )
        t2 = time.perf_counter()
        res = sim.stack.tick(x, xr, cmd.mode, cmd.target, float(x[8]))
        t3 = time.perf_counter()
        x, xr = res.x, res.xr
        out["radar"].append(t1 - t0)
        out["controller"].append(t2 - t1)
        out["stack"].append(t3 - t2)
    return {k: 1e6 * float(np.median(v)) for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenario", default="pid-step")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    sim = simulator(sc)
    print(
        f"scenario {sc.name}: {sc.duration:.1f} s simulated, radar "
        f"{'on (' + sc.radar.mode + ')' if sc.radar is not None else 'off'}, "
        f"algorithm {sim.algorithm}"
    )
    sim.run()  # warm-up
    factors = []
    for i in range(args.repeat):
        log = sim.run()
        m = metrics(log, sc)
        factors.append(m["realtime_factor"])
        print(
            f"  run {i + 1}: loop {m['sim_wall_s'] * 1e3:7.1f} ms  "
            f"real-time factor {m['realtime_factor']:6.0f}x  "
            f"({1e6 * m['sim_wall_s'] / (log.tick[-1] + 1):.0f} µs/tick)"
        )
    print(f"median real-time factor: {statistics.median(factors):.0f}x (target >= 200x)")
    parts = breakdown(sim)
    print("median per-tick cost [µs]: " + ", ".join(f"{k} {v:.0f}" for k, v in parts.items()))


if __name__ == "__main__":
    main()
