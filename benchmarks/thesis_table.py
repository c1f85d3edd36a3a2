"""Thesis Table 6.1 side by side: the thesis' algorithm and safefly on the same scenarios.

Every row of Table 6.1 (Bjelland 2018) is flown twice in our simulator: with the thesis'
algorithm (our faithful baseline: PID, closed-form NSB, reactive, VO) and with
``algorithm = "safefly"`` (the hybrid: set-based NSB cascade on the known map, local radar
map and re-planner, radar safety filter; for a stick or goal-beyond-the-wall pilot the
plain safety filter). Prints one markdown table and writes it to
``benchmarks/results/thesis_table.md``.

Columns: time [s] (first time within 0.1 m of the goal; for the multi-waypoint missions the
time every waypoint has been passed in order, within the pilot tolerance, and the last one
reached within 0.1 m; for the wall-override row, whose goal lies beyond the wall, the time
the drone has come to rest, marked "stop"), the smallest body clearance to any surface
[m] (missions: floor excluded, it is the landing pad), whether it fell below ``d_safe``,
and the path length [m]. Scenario files: ``safefly/scenarios/{pid,thesis,table}-*.toml``
(obstacle positions the thesis does not give are chosen there and stated).

Usage::

    python benchmarks/thesis_table.py [--jobs 2] [--rows nsb-ta3,square]
"""

from __future__ import annotations

import argparse
import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Row:
    """One row of thesis Table 6.1."""

    key: str
    method: str
    obstacles: str
    trajectory: str
    comment: str
    thesis_s: float
    scenario: str
    algorithm: str


ROWS = (
    Row("pid-none", "PID", "None", "Step", "smooth trajectory", 8.65, "pid-step", "pid"),
    Row("pid-wall", "PID", "Wall", "Step", "pilot override", 9.20, "pid-wall-override", "pid"),
    Row("nsb-l6", "NSB", "1", "Step", "λ1 = 6, Λ2 = 2 I", 9.00, "table-nsb-l6", "nsb"),
    Row("nsb-l80", "NSB", "1", "Step", "λ1 = 80, Λ2 = 2 I", 7.25, "table-nsb-l80", "nsb"),
    Row("nsb-ta2", "NSB", "1", "Step", "task act., R_thresh 2", 36.65, "table-nsb-ta2", "nsb"),
    Row("nsb-ta3", "NSB", "1", "Step", "task act., R_thresh 3", 37.35, "table-nsb-ta3", "nsb"),
    Row("square", "NSB", "1", "Square", "inspection", 220.05, "table-square", "nsb"),
    Row("full", "NSB", "1", "Full", "inspection + take-off/landing", 319.20, "table-full", "nsb"),
    Row("reactive-1", "Reactive", "1", "Step", "", 10.05, "thesis-reactive-1", "reactive"),
    Row("reactive-2", "Reactive", "2", "Step", "safety threatened", 10.05, "thesis-reactive-2",
        "reactive"),
    Row("vo-1", "VO", "1", "Step", "", 9.10, "thesis-vo-1", "vo"),
    Row("vo-3", "VO", "3", "Step", "overshoot at the end", 9.95, "table-vo-3", "vo"),
    Row("vo-4", "VO", "4", "Step", "safety threatened", 9.30, "table-vo-4", "vo"),
)  # fmt: skip


@dataclass(frozen=True)
class Outcome:
    """Measured numbers of one run."""

    time_s: float | None
    time_kind: str
    min_clearance: float
    violated: bool
    path_m: float
    wall_s: float
    error: str = ""


def _rest_time(t: np.ndarray, v: np.ndarray, speed: float = 0.05) -> float | None:
    """First time after which the speed stays below ``speed`` [m/s] (None if it never does)."""
    moving = np.flatnonzero(np.linalg.norm(v, axis=1) >= speed)
    if moving.size == 0 or moving[-1] + 1 >= len(t):
        return None
    return float(t[moving[-1] + 1])


def run_one(scenario_name: str, algorithm: str) -> Outcome:
    """Fly one scenario with one algorithm and measure it."""
    from safefly.hybrid.mission import completion_time, mission_clearance
    from safefly.scenarios import load_scenario
    from safefly.sim import metrics, simulate
    from safefly.sim.pilots import WaypointSpec

    sc = load_scenario(scenario_name)
    w0 = time.perf_counter()
    try:
        log = simulate(sc, algorithm)
    except Exception as exc:  # a baseline that fails is a result to print, not a crash
        return Outcome(None, "", math.nan, True, math.nan, 0.0, f"{type(exc).__name__}: {exc}")
    wall = time.perf_counter() - w0
    m = metrics(log, sc)
    spec = sc.pilot
    clearance = float(m["min_clearance"])
    kind = "goal"
    t_goal = m["time_to_goal"]
    if isinstance(spec, WaypointSpec) and spec.waypoints.shape[0] > 1:
        kind = "mission"
        clearance = float(mission_clearance(sc.world, log.position, log.radius).min())
        t_all = completion_time(log.t, log.position, spec.waypoints[:-1], spec.tolerance)
        t_goal = None
        if t_all is not None:
            i0 = int(np.searchsorted(log.t, t_all))
            d = np.linalg.norm(log.position[i0:] - spec.waypoints[-1], axis=1)
            hit = np.flatnonzero(d <= 0.1)
            t_goal = float(log.t[i0 + hit[0]]) if hit.size else None
    if t_goal is None and isinstance(spec, WaypointSpec):
        box = np.asarray(sc.world.tank.size, dtype=float)
        if np.any(spec.waypoints[-1] < 0) or np.any(spec.waypoints[-1] > box):
            kind = "stop"
            t_goal = _rest_time(log.t, log.velocity)
    violated = clearance < sc.d_safe - 1e-9
    return Outcome(t_goal, kind, clearance, violated, float(m["path_length"]), wall)


def _fmt(o: Outcome) -> str:
    if o.error:
        return f"error: {o.error[:40]} | – | – | –"
    t = "not reached" if o.time_s is None else f"{o.time_s:.2f}"
    if o.time_kind == "stop" and o.time_s is not None:
        t += " (stop)"
    v = "**yes**" if o.violated else "no"
    return f"{t} | {o.min_clearance:.2f} | {v} | {o.path_m:.1f}"


def main() -> None:
    """Run the table and print it."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="parallel worker processes")
    ap.add_argument("--rows", default="", help="comma-separated row keys (default: all)")
    args = ap.parse_args()
    rows = ROWS
    if args.rows:
        keys = set(args.rows.split(","))
        rows = tuple(r for r in ROWS if r.key in keys)
    jobs = [(r.scenario, r.algorithm) for r in rows] + [(r.scenario, "safefly") for r in rows]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        out = list(pool.map(run_one, *zip(*jobs, strict=True)))
    n = len(rows)
    thesis_runs, safefly_runs = out[:n], out[n:]
    head = (
        "| method | obst. | traj. | comment | thesis t [s] | scenario "
        "| thesis algo: t [s] | min clr [m] | d_safe viol.? | path [m] "
        "| safefly: t [s] | min clr [m] | d_safe viol.? | path [m] |"
    )
    lines = [head, "|" + "---|" * 14]
    for r, a, b in zip(rows, thesis_runs, safefly_runs, strict=True):
        lines.append(
            f"| {r.method} | {r.obstacles} | {r.trajectory} | {r.comment} | {r.thesis_s:.2f} "
            f"| `{r.scenario}` | {_fmt(a)} | {_fmt(b)} |"
        )
    total = time.perf_counter() - t0
    lines.append("")
    lines.append(
        f"d_safe = 1.0 m (2.0 m for the wall-override row); {len(jobs)} runs in {total:.0f} s "
        f"wall with {args.jobs} workers."
    )
    text = "\n".join(lines)
    print(text)
    res = Path(__file__).resolve().parent / "results"
    res.mkdir(exist_ok=True)
    (res / "thesis_table.md").write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
