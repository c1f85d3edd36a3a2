"""Thesis Table 6.1 side by side: the thesis' algorithm and safefly on the same scenarios.

Every row of Table 6.1 (Bjelland 2018) is flown three times in our simulator, all on the
same scenario file (same world, start, goal, ``d_safe``, radar faults):

1. with the thesis' algorithm (our faithful baseline: PID, closed-form NSB, reactive, VO)
   and the scenario's own radar;
2. with ``algorithm = "safefly"`` (the hybrid: set-based NSB cascade on the known map, local
   radar map and re-planner, radar safety filter; for a stick or goal-beyond-the-wall pilot
   the plain safety filter) and the scenario's own radar;
3. with safefly and the radar switched to ``targets`` mode (range *and* bearing per
   detection, like an mmWave point cloud; the scenario's radar config with only ``mode``
   replaced). Where the scenario's radar already is ``targets`` this is the same run as 2
   and is flown once (the "sensor" column says so).

Why column 3: with a ``range`` radar a reading means "an obstacle may be anywhere in this
60° sector", so the filter throttles flight parallel to a wall 2 m away (the PID rows); with
a ``boolean`` radar a detected sector is blocked entirely (the reactive rows). Column 3 shows
what safefly does with the sensor it is designed for.

Run length: every run lasts ``max(scenario duration, 4 × thesis time)`` [s] (the "run [s]"
column), so "time to goal" is a number wherever the drone gets there and "not reached"
means it did not get there in four times the thesis' time.

Cells are ``t / min clr / viol.``: time [s] (first time within 0.1 m of the goal; for the
multi-waypoint missions the time every waypoint has been passed in order, within the pilot
tolerance, and the last one reached within 0.1 m; for the wall-override row, whose goal
lies beyond the wall, the time the drone has come to rest, marked "stop"), the smallest
body clearance to any surface [m] (missions: floor excluded, it is the landing pad), and
whether it fell below ``d_safe`` (**yes**/no). Path lengths [m] are in a second table, to
keep the first one readable. Scenario files: ``safefly/scenarios/{pid,thesis,table}-*.toml``
(obstacle positions the thesis does not give are chosen there and stated).

Usage::

    python benchmarks/thesis_table.py [--jobs 2] [--rows nsb-ta3,square]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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
    Row("vo-3", "VO", "3", "Step", "overshoot at the end", 9.95, "thesis-vo-3", "vo"),
    Row("vo-4", "VO", "4", "Step", "safety threatened", 9.30, "thesis-vo-4", "vo"),
)  # fmt: skip


RUN_FACTOR = 4.0
"""Every run lasts at least this many times the thesis' time [-]."""

TARGETS = "targets"
"""Radar mode of the third column: range and bearing per detection."""


@dataclass(frozen=True)
class Job:
    """One closed-loop run of the table.

    Attributes
    ----------
    scenario : str
        Built-in scenario name (or file path).
    algorithm : str
        Registry name of the high-level controller.
    radar_mode : str or None
        Replace the scenario radar's ``mode`` by this (None: the scenario's own radar).
    duration : float
        Simulated time [s].
    """

    scenario: str
    algorithm: str
    radar_mode: str | None
    duration: float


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


@dataclass(frozen=True)
class RowResult:
    """The three runs of one row and what they were flown with."""

    row: Row
    sensor: str
    duration: float
    thesis: Outcome
    safefly: Outcome
    targets: Outcome
    targets_is_same_run: bool


def run_duration(row: Row, scenario_duration: float) -> float:
    """Simulated time [s] of every run of ``row``: ``max(scenario duration, 4 × thesis time)``."""
    return max(float(scenario_duration), RUN_FACTOR * row.thesis_s)


def sensor_label(scenario: Any) -> str:
    """Short text for the scenario's radar: mode plus "+u/d" with up/down sensors."""
    radar = getattr(scenario, "radar", None)
    if radar is None:
        return "off"
    return radar.mode + ("+u/d" if radar.up_down else "")


def with_radar_mode(scenario: Any, mode: str) -> Any:
    """``scenario`` with only its radar's ``mode`` replaced (world, start, goal, faults kept).

    Raises
    ------
    ScenarioError
        The scenario has no radar to switch.
    """
    from safefly.errors import ScenarioError

    radar = getattr(scenario, "radar", None)
    if radar is None:
        raise ScenarioError(f"scenario {getattr(scenario, 'name', '?')!r} has no radar")
    return dataclasses.replace(scenario, radar=dataclasses.replace(radar, mode=mode))


def _rest_time(t: np.ndarray, v: np.ndarray, speed: float = 0.05) -> float | None:
    """First time after which the speed stays below ``speed`` [m/s] (None if it never does)."""
    moving = np.flatnonzero(np.linalg.norm(v, axis=1) >= speed)
    if moving.size == 0 or moving[-1] + 1 >= len(t):
        return None
    return float(t[moving[-1] + 1])


def measure(log: Any, sc: Any, wall: float) -> Outcome:
    """Table numbers of one flight ``log`` of scenario ``sc``; ``wall`` is its run time [s]."""
    from safefly.hybrid.mission import completion_time, mission_clearance
    from safefly.sim import metrics
    from safefly.sim.pilots import WaypointSpec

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


def run_job(job: Job) -> Outcome:
    """Fly one :class:`Job` and measure it (a run that raises is reported, not re-raised)."""
    from safefly.scenarios import load_scenario, simulate

    sc = load_scenario(job.scenario)
    w0 = time.perf_counter()
    try:
        if job.radar_mode is not None:
            sc = with_radar_mode(sc, job.radar_mode)
        log = simulate(sc, job.algorithm, duration=job.duration)
    except Exception as exc:  # a baseline that fails is a result to print, not a crash
        return Outcome(None, "", math.nan, True, math.nan, 0.0, f"{type(exc).__name__}: {exc}")
    return measure(log, sc, time.perf_counter() - w0)


def row_jobs(row: Row) -> tuple[Job, Job, Job, str, float]:
    """The thesis, safefly and safefly-targets jobs of ``row``, its sensor label and run time.

    The targets job equals the safefly job when the scenario's radar already is ``targets``.
    """
    from safefly.scenarios import load_scenario

    sc = load_scenario(row.scenario)
    dur = run_duration(row, sc.duration)
    thesis = Job(row.scenario, row.algorithm, None, dur)
    safefly = Job(row.scenario, "safefly", None, dur)
    own_mode = getattr(sc.radar, "mode", None)
    targets = safefly if own_mode == TARGETS else Job(row.scenario, "safefly", TARGETS, dur)
    return thesis, safefly, targets, sensor_label(sc), dur


def run_rows(rows: Sequence[Row], jobs: int = 2) -> list[RowResult]:
    """Fly every run of ``rows`` (distinct runs once) with ``jobs`` worker processes."""
    plans = [row_jobs(r) for r in rows]
    unique = list(dict.fromkeys(j for p in plans for j in p[:3]))
    if jobs <= 1:
        outs = [run_job(j) for j in unique]
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            outs = list(pool.map(run_job, unique))
    done = dict(zip(unique, outs, strict=True))
    return [
        RowResult(r, lab, dur, done[a], done[b], done[c], c == b)
        for r, (a, b, c, lab, dur) in zip(rows, plans, strict=True)
    ]


def _cell(o: Outcome) -> str:
    """``t / min clr / viol.`` of one run."""
    if o.error:
        return f"error: {o.error[:40]}"
    t = "not reached" if o.time_s is None else f"{o.time_s:.2f}"
    if o.time_kind == "stop" and o.time_s is not None:
        t += " (stop)"
    v = "**yes**" if o.violated else "no"
    return f"{t} / {o.min_clearance:.2f} / {v}"


def _path(o: Outcome) -> str:
    return "–" if o.error else f"{o.path_m:.1f}"


def format_tables(results: Sequence[RowResult]) -> str:
    """The main table (times, clearances, violations) and the path-length table, markdown."""
    lines = [
        "| method | obst. | traj. | comment | thesis t [s] | scenario | sensor | run [s] "
        "| thesis algo: t / clr / viol. | safefly, scenario sensor: t / clr / viol. "
        "| safefly, targets: t / clr / viol. |",
        "|" + "---|" * 11,
    ]
    for res in results:
        r = res.row
        tgt = "same run" if res.targets_is_same_run else _cell(res.targets)
        lines.append(
            f"| {r.method} | {r.obstacles} | {r.trajectory} | {r.comment} | {r.thesis_s:.2f} "
            f"| `{r.scenario}` | {res.sensor} | {res.duration:.0f} "
            f"| {_cell(res.thesis)} | {_cell(res.safefly)} | {tgt} |"
        )
    lines += [
        "",
        "Path length [m]:",
        "",
        "| scenario | thesis algo | safefly, scenario sensor | safefly, targets |",
        "|---|---|---|---|",
    ]
    for res in results:
        tgt = "same run" if res.targets_is_same_run else _path(res.targets)
        lines.append(
            f"| `{res.row.scenario}` | {_path(res.thesis)} | {_path(res.safefly)} | {tgt} |"
        )
    return "\n".join(lines)


def main() -> None:
    """Run the table, print it and save it to ``benchmarks/results/thesis_table.md``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="parallel worker processes")
    ap.add_argument("--rows", default="", help="comma-separated row keys (default: all)")
    args = ap.parse_args()
    rows = ROWS
    if args.rows:
        keys = set(args.rows.split(","))
        unknown = keys - {r.key for r in ROWS}
        if unknown:
            ap.error(f"unknown row keys {sorted(unknown)}; known: {[r.key for r in ROWS]}")
        rows = tuple(r for r in ROWS if r.key in keys)
    t0 = time.perf_counter()
    results = run_rows(rows, max(1, args.jobs))
    total = time.perf_counter() - t0
    n_runs = len({id(o) for res in results for o in (res.thesis, res.safefly, res.targets)})
    text = format_tables(results) + (
        "\n\nd_safe = 1.0 m (2.0 m for the wall-override row); each run lasts "
        f"max(scenario duration, {RUN_FACTOR:g} × thesis time); {n_runs} runs in {total:.0f} s "
        f"wall with {args.jobs} workers."
    )
    print(text)
    res = Path(__file__).resolve().parent / "results"
    res.mkdir(exist_ok=True)
    (res / "thesis_table.md").write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
