"""Replay the QPs the safety filter really solves through every available QP backend.

1. *Record* (:mod:`safefly.solvers.recording`): fly the ``filter-*`` demonstrations and
   ``--random`` flights of the campaign generator (the default campaign without
   waypoint missions) in the closed-loop simulator with ``[filter] backend`` set to
   ``--record-backend``, inside ``QPRecorder.recording()``, which records every QP
   posed, labelled by cascade level.
2. *Reference* (:mod:`safefly.solvers.reference`): solve each problem tightly; problems
   the reference finds infeasible are kept apart.
3. *Replay* (:mod:`safefly.solvers.replay`) the recorded sequence through each backend,
   and time the floor: DAQP's bare ``daqp.solve`` of the same problems from Python.

Prints markdown tables (overall with the ratio to the floor, and per cascade level)
and writes ``<out>/solvers.json`` and ``<out>/solvers.png``. ``--save-notebook-data``
also writes ``notebooks/data/solver_results.json``.

Usage::

    python benchmarks/solvers.py [--random 6] [--repeats 2] [--out benchmarks/results]
                                 [--backends osqp daqp ...] [--demos filter-valve ...]
                                 [--record-backend osqp] [--quick] [--save-notebook-data]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime as _dt
import json
import os
import platform
import sys
import time
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from safefly.errors import SafeflyError, SolverError
from safefly.solvers.base import QPBackend, QPData, QPSolution, quiet, timed_solution
from safefly.solvers.qpsolvers_backend import HIGHS_TIME_LIMIT
from safefly.solvers.recording import QPRecorder
from safefly.solvers.reference import reference_solutions
from safefly.solvers.replay import (
    OPTIONAL,
    Backend,
    ReplayResult,
    available_backends,
    floor_latency,
    floor_row,
    level_table,
    markdown_table,
    replay,
    summarise,
)

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DATA = ROOT / "notebooks" / "data" / "solver_results.json"
#: The campaign that draws the random flights: the default one, stick pilots only.
CAMPAIGN = {"pilot": {"kinds": {"waypoints": 0.0}}}


#: casadi conic plugins the solver comparison tries.
CASADI_PLUGINS = ("qpoases", "osqp", "daqp", "highs")


def casadi_options(plugin: str) -> dict[str, Any]:
    """Quiet options of a casadi conic plugin (OSQP at the filter's eps 1e-5, no polish)."""
    if plugin == "qpoases":
        return {"printLevel": "none"}
    if plugin == "osqp":
        return {"osqp": {"verbose": False, "eps_abs": 1e-5, "eps_rel": 1e-5, "polish": False}}
    if plugin == "highs":
        return {"highs": {"output_flag": False, "time_limit": HIGHS_TIME_LIMIT}}
    return {}


class CasadiConic(QPBackend):
    """casadi's ``conic`` QP interface with one plugin, built once per structure.

    Parameters
    ----------
    plugin : str
        casadi conic plugin, e.g. ``"qpoases"``, ``"osqp"``, ``"daqp"``, ``"highs"``.

    Raises
    ------
    SolverError
        The plugin is not in this casadi build.
    """

    def __init__(self, plugin: str) -> None:
        import casadi as ca

        if not ca.has_conic(plugin):
            raise SolverError(f"casadi conic plugin {plugin!r} is not available")
        self._ca = ca
        self.plugin = plugin
        self.name = f"casadi:{plugin}"
        self._fn: Any = None

    def _setup(self, qp: QPData, P_pattern: np.ndarray, A_pattern: np.ndarray) -> None:
        """Build the casadi Function for the pattern (and solve once, quietly)."""
        ca = self._ca
        self._Pi = np.nonzero(P_pattern.T)
        self._Ai = np.nonzero(A_pattern.T)
        self._Psp = ca.Sparsity.triplet(qp.n, qp.n, self._Pi[1], self._Pi[0])
        self._Asp = ca.Sparsity.triplet(qp.m, qp.n, self._Ai[1], self._Ai[0])
        opts = {"error_on_fail": False, **casadi_options(self.plugin)}
        with quiet():
            self._fn = ca.conic("qp", self.plugin, {"h": self._Psp, "a": self._Asp}, opts)
            self._solve(qp.P, qp.q, qp.A, qp.l, qp.u)

    def _solve(
        self, P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QPSolution:
        """One call of the casadi Function (values only)."""
        ca = self._ca
        t0 = time.perf_counter()
        h = ca.DM(self._Psp, P[self._Pi[1], self._Pi[0]])
        a = ca.DM(self._Asp, A[self._Ai[1], self._Ai[0]])
        r = self._fn(h=h, g=q, a=a, lba=lo, uba=hi)
        x = np.asarray(r["x"], dtype=float).ravel()
        stats = self._fn.stats()
        ok = bool(stats.get("success", False)) and bool(np.isfinite(x).all())
        return timed_solution(t0, x, ok, str(stats.get("return_status", "")))


def casadi_backends() -> tuple[list[Backend], list[str]]:
    """The casadi conic plugins of this casadi build, and messages about the others.

    They live here, not in :mod:`safefly.solvers`: casadi is the simulation's
    dependency, and the onboard library never imports it.
    """
    import casadi as ca

    out, missing = [], []
    for p in CASADI_PLUGINS:
        if ca.has_conic(p):
            out.append(Backend(f"casadi:{p}", lambda p=p: CasadiConic(p), "casadi.conic"))
        else:
            missing.append(f"casadi:{p}: plugin not in this casadi build")
    return out, missing


def demo_names() -> list[str]:
    """The ``filter-*`` demonstrations (thesis tasks 7a/7b and the wall-follow ones)."""
    from safefly.scenarios import scenario_names

    return [n for n in scenario_names() if n.startswith("filter-")]


def random_flights(n: int, duration: float) -> list[Any]:
    """Flights 0 … n−1 of :data:`CAMPAIGN` (the campaign generator's), ``duration`` [s] each."""
    from safefly.campaign.generate import generate_flight
    from safefly.campaign.spec import parse_spec

    spec = parse_spec(CAMPAIGN, "benchmarks/solvers.py")
    return [
        dataclasses.replace(generate_flight(spec, i).scenario(), duration=float(duration))
        for i in range(n)
    ]


def record_flights(
    scenarios: Sequence[Any], backend: str = "osqp", duration: float | None = None
) -> QPRecorder:
    """Fly each scenario with ``[filter] backend = backend``, recording every QP.

    Parameters
    ----------
    scenarios : sequence of Scenario
        Flights, each flown by its registry controller.
    backend : str
        Backend that solves (and so poses) the QPs during the flights.
    duration : float, optional
        Simulated time per flight [s] (default: each scenario's).
    """
    from safefly.scenarios import simulate

    rec = QPRecorder()
    for sc in scenarios:
        flown = dataclasses.replace(sc, filter={**sc.filter, "backend": backend})
        with rec.recording(source=sc.name):
            simulate(flown, duration=duration)
    return rec


def machine_info() -> dict[str, Any]:
    """Date, CPU, core count, Python and solver package versions."""
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    versions = {}
    for dist in ("numpy", "osqp", "qpsolvers", "casadi", *OPTIONAL.values()):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = None
    return {
        "date": _dt.date.today().isoformat(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": versions,
    }


def plot_latency(results: Sequence[ReplayResult], path: Path) -> Path:
    """Box plot (log scale) of the per-call latency of every backend; saved to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    order = sorted(results, key=lambda r: float(np.median(r.latency_us[r.measured])))
    fig, ax = plt.subplots(figsize=(8, 0.45 * len(order) + 1.5))
    ax.boxplot(
        [r.latency_us[r.measured] for r in order],
        orientation="horizontal",
        whis=(1, 99),
        showfliers=False,
        tick_labels=[r.name for r in order],
    )
    ax.set_xscale("log")
    ax.set_xlabel("latency per QP [µs] (box: quartiles, whiskers: p1–p99)")
    ax.set_title("QP backends on the filter's recorded QPs")
    ax.grid(True, axis="x", which="both", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(args: argparse.Namespace) -> tuple[dict[str, Any], list[ReplayResult]]:
    """Record, reference, replay; return the results mapping and the raw replays."""
    from safefly.scenarios import load_scenario

    names = args.demos if args.demos is not None else demo_names()
    demos = [load_scenario(n) for n in names]
    scenarios = demos + random_flights(args.random, args.duration)
    t0 = time.perf_counter()
    rec = record_flights(scenarios, args.record_backend, 4.0 if args.quick else None)
    t_rec = time.perf_counter() - t0
    problems = rec.problems
    if not problems:
        raise SolverError("no QPs were recorded (did the flights have a radar?)")
    refs, method = reference_solutions(problems)
    backends, missing = available_backends(args.backends, *casadi_backends())
    floor = floor_latency(problems, args.repeats)
    results = []
    for b in backends:
        with quiet():  # some backends print banners (HiGHS through qpsolvers)
            results.append(replay(b, problems, rec.structures, refs, args.repeats, args.budget))
    rows = [summarise(r, problems, refs, floor) for r in results]
    if floor is not None:
        rows.insert(0, floor_row(floor, problems))
    else:
        missing.append("floor: daqp not installed (pip install daqp)")
    by_level: dict[str, int] = {}
    for p in problems:
        by_level[p.level] = by_level.get(p.level, 0) + 1
    res = {
        "machine": machine_info(),
        "flights": [sc.name for sc in scenarios],
        "demos": [sc.name for sc in demos],
        "record_backend": args.record_backend,
        "n_problems": len(problems),
        "n_infeasible": int(sum(x is None for x in refs)),
        "problems_by_level": by_level,
        "shapes": sorted({f"{s.shape[0]}x{s.shape[1]}" for s in rec.structures}),
        "record_s": t_rec,
        "reference": method,
        "repeats": args.repeats,
        "missing": missing,
        "rows": rows,
    }
    return res, results


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (see the module docstring)."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--random", type=int, default=6, help="campaign flights (default 6)")
    ap.add_argument(
        "--duration", type=float, default=8.0, help="seconds per campaign flight (default 8)"
    )
    ap.add_argument("--repeats", type=int, default=2, help="timed replays (default 2)")
    ap.add_argument("--backends", nargs="+", default=None, help="only these backends")
    ap.add_argument(
        "--record-backend", default="osqp", help="backend the flights fly with (default osqp)"
    )
    ap.add_argument(
        "--demos", nargs="*", default=None, help="demo scenarios (default: every filter-*)"
    )
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument(
        "--budget", type=float, default=60.0, help="seconds per backend before subsampling"
    )
    ap.add_argument("--quick", action="store_true", help="4 s flights (for smoke tests)")
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument(
        "--save-notebook-data",
        nargs="?",
        const=NOTEBOOK_DATA,
        default=None,
        type=Path,
        help=f"also write the summary for the notebook (default {NOTEBOOK_DATA})",
    )
    args = ap.parse_args(argv)
    if args.random < 0 or args.repeats < 1 or not args.duration > 0:
        ap.error("--random must be >= 0, --repeats >= 1 and --duration > 0")
    try:
        res, results = run(args)
    except SafeflyError as exc:
        print(f"solvers.py: error: {exc}", file=sys.stderr)
        return 2
    m = res["machine"]
    print(
        f"# QP backends on the safety filter's own QPs ({m['date']}, {m['cpu']}, "
        f"{m['cores']} cores, Python {m['python']})\n"
    )
    print(
        f"{res['n_problems']} QPs recorded from {len(res['flights'])} flights "
        f"({', '.join(res['demos'])} + {len(res['flights']) - len(res['demos'])} campaign) "
        f"flown with {res['record_backend']} in {res['record_s']:.1f} s; shapes (n x m) "
        f"{', '.join(res['shapes'])}; by level {res['problems_by_level']}; "
        f"{res['n_infeasible']} infeasible; reference: {res['reference']}; "
        f"latency = median of {res['repeats']} replays.\n"
    )
    print(markdown_table(res["rows"]))
    if any(r["stride"] > 1 for r in res["rows"]):
        print("\n\\* too slow for the time budget: run on every k-th QP only (k = 'stride').")
    fails = {
        r["backend"]: r["failures_by_level"] for r in res["rows"] if r.get("failures_by_level")
    }
    if fails:
        print("\nFailures on feasible QPs by level: " + json.dumps(fails))
    print("\nPer cascade level, median / p99 µs:\n")
    print(level_table(res["rows"]))
    for msg in res["missing"]:
        print(f"skipped: {msg}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "solvers.json").write_text(json.dumps(res, indent=1))
    print(f"\nwrote {args.out / 'solvers.json'}")
    if not args.no_plot:
        print(f"wrote {plot_latency(results, args.out / 'solvers.png')}")
    if args.save_notebook_data is not None:
        path = Path(args.save_notebook_data)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(res, indent=1))
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
