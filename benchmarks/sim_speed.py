"""Real-time factor of the closed loop, its breakdown, and RotorPy's bare loop beside it.

Usage::

    python benchmarks/sim_speed.py [--repeat 5] [--scenario pid-step]
    python benchmarks/sim_speed.py --all [--repeat 3]

The default flies the thesis' PID y-step with the radar on (``pid-step``) and prints
the per-run real-time factor (simulated seconds / wall seconds of the loop), the
median, where the loop's time goes (radar scan, high-level controller, low-level
stack, the rest of the loop), and, when ``rotorpy`` is installed (``pip install
rotorpy``; not a dependency of safefly), RotorPy's bare loop on the same step in the
same run: its ``Multirotor`` with the ``SE3Control`` controller and a hover target at
the goal, stepped at 100 Hz with nothing else (no sensors, estimator or logging), and
the ratio of the two real-time factors. ``--all`` flies every built-in scenario
``--repeat`` times after a warm-up run and prints the median, the range and the median
shares for each (single runs of one scenario swing by ±20 % on a shared machine).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from safefly.scenarios import load_scenario, simulator
from safefly.sim.loop import Simulator
from safefly.sim.metrics import metrics

SCENARIOS = sorted(p.stem for p in (Path(__file__).parents[1] / "safefly/scenarios").glob("*.toml"))


def _timed(fn: Callable[..., Any], acc: dict[str, float], key: str) -> Callable[..., Any]:
    def call(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        acc[key] += time.perf_counter() - t0
        return out

    return call


def fly(sim: Simulator) -> tuple[float, dict[str, float]]:
    """One run: real-time factor and the share of the loop's wall time per part [%]."""
    acc = {"radar": 0.0, "controller": 0.0, "stack": 0.0}
    parts = [(sim.controller, "update", "controller"), (sim.stack, "tick", "stack")]
    if sim.radar is not None:
        parts.append((sim.radar, "scan", "radar"))
    for obj, name, key in parts:
        setattr(obj, name, _timed(getattr(obj, name), acc, key))
    try:
        log = sim.run()
    finally:
        for obj, name, _ in parts:
            delattr(obj, name)
    wall = log.sim_wall_s
    share = {k: 100.0 * v / wall for k, v in acc.items()}
    share["rest"] = 100.0 - sum(share.values())
    return metrics(log, sim.scenario)["realtime_factor"], share


def rotorpy_factor(duration: float, start: np.ndarray, goal: np.ndarray) -> float | None:
    """Real-time factor of RotorPy's bare loop on a step ``start`` -> ``goal`` (None: none)."""
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.trajectories.hover_traj import HoverTraj
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError:
        return None
    state = {
        "x": np.array(start, dtype=float),
        "v": np.zeros(3),
        "q": np.array([0.0, 0.0, 0.0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(4, 1788.53),
    }
    vehicle = Multirotor(quad_params, initial_state=state)
    controller = SE3Control(quad_params)
    trajectory = HoverTraj(x0=np.array(goal, dtype=float))
    dt = 0.01
    n = round(duration / dt)
    t0 = time.perf_counter()
    for k in range(n):
        t = k * dt
        control = controller.update(t, state, trajectory.update(t))
        state = vehicle.step(state, control, dt)
    return duration / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenario", default="pid-step")
    ap.add_argument(
        "--all", action="store_true", help="every built-in scenario, --repeat times each"
    )
    args = ap.parse_args()
    if args.all:
        print(
            f"{'scenario':24s} {'algorithm':9s} {'x real time':>11s} {'min-max':>9s}  "
            f"share of the loop [%] (median of {args.repeat} runs)"
        )
        for name in SCENARIOS:
            sim = simulator(name)
            sim.run()  # warm-up (casadi functions, caches)
            runs = [fly(sim) for _ in range(args.repeat)]
            factors = [f for f, _ in runs]
            parts = "  ".join(
                f"{k} {statistics.median(s[k] for _, s in runs):3.0f}" for k in runs[0][1]
            )
            spread = f"{min(factors):.0f}-{max(factors):.0f}"
            print(
                f"{name:24s} {sim.algorithm:9s} {statistics.median(factors):10.0f}x "
                f"{spread:>9s}  {parts}",
                flush=True,
            )
        return
    sc = load_scenario(args.scenario)
    sim = simulator(sc)
    print(
        f"scenario {sc.name}: {sc.duration:.1f} s simulated, radar "
        f"{'on (' + sc.radar.mode + ')' if sc.radar is not None else 'off'}, "
        f"algorithm {sim.algorithm}"
    )
    sim.run()  # warm-up
    factors, shares = [], []
    for i in range(args.repeat):
        factor, share = fly(sim)
        factors.append(factor)
        shares.append(share)
        print(f"  run {i + 1}: real-time factor {factor:6.0f}x")
    median = statistics.median(factors)
    print(f"median real-time factor: {median:.0f}x")
    print(
        "share of the loop [%]: "
        + ", ".join(f"{k} {statistics.median(s[k] for s in shares):.0f}" for k in shares[0])
    )
    start = np.asarray(sc.initial_state[0:3])
    waypoints = getattr(sc.pilot, "waypoints", None)
    waypoints = np.reshape(start if waypoints is None else waypoints, (-1, 3))
    ref = rotorpy_factor(sc.duration, start, waypoints[-1])
    if ref is None:
        print("rotorpy not installed (pip install rotorpy): no comparison")
    else:
        print(f"RotorPy bare loop, same step: {ref:.1f}x real time; safefly {median / ref:.0f}x it")


if __name__ == "__main__":
    main()
