"""Replay recorded QPs through QP backends: latency, failures and wrong answers.

The comparison behind ``benchmarks/solvers.py`` and ``docs/solvers.md``: problems
recorded by :mod:`safefly.solvers.recording` are replayed in their recorded order
through fresh instances of each backend (one per QP structure, set up with that
structure's first problem, as the filter does), so warm starts see the flight's
sequence; each answer is judged against :func:`~safefly.solvers.reference.reference_solutions`.
The *floor* is DAQP's bare one-shot solve (``daqp.solve``) of the same problems from
Python, data converted beforehand: what a QP of the filter costs at the least.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from safefly.errors import SolverError
from safefly.solvers.base import QPSolver
from safefly.solvers.recording import QPProblem, QPStructure
from safefly.solvers.reference import velocity_error, violation

#: Optional backends and the pip distribution each comes from (the ``solvers`` extra).
OPTIONAL = {
    "daqp": "daqp",
    "quadprog": "quadprog",
    "clarabel": "clarabel",
    "proxqp": "proxsuite",
    "piqp": "piqp",
    "highs": "highspy",
}
#: qpsolvers backends tried, in table order.
QPSOLVERS_ORDER = ("daqp", "proxqp", "quadprog", "clarabel", "piqp", "highs", "osqp")
#: A backend answer violating a row by more than this counts as a bad answer [m/s].
VIOLATION_TOL = 1e-4
#: ... and one farther than this from the reference counts as a wrong answer [m/s].
AGREE_TOL = 1e-3
#: Problems solved untimed before each backend's timed replays.
WARMUP = 100
#: Label of the floor row.
FLOOR = "floor: daqp.solve"


@dataclass(frozen=True)
class Backend:
    """A named way to build a backend instance for one QP structure.

    Attributes
    ----------
    name : str
        Label in the tables.
    make : callable
        ``() -> QPSolver`` (a fresh instance; set up once per structure).
    note : str
        How it is called.
    """

    name: str
    make: Callable[[], QPSolver]
    note: str


def available_backends(
    wanted: Sequence[str] | None = None,
    extra: Sequence[Backend] = (),
    extra_missing: Sequence[str] = (),
) -> tuple[list[Backend], list[str]]:
    """Backends that can run here, and messages about the ones that cannot.

    Parameters
    ----------
    wanted : sequence of str, optional
        Restrict to these names (``osqp``, ``osqp-cold``, ``daqp``, ``qpsolvers:<x>``, or
        one of ``extra``); a name not available is reported.
    extra : sequence of Backend
        Further backends of the caller (the benchmark's casadi plugins), listed last.
    extra_missing : sequence of str
        The caller's messages about backends it could not build.
    """
    import qpsolvers

    from safefly.solvers.daqp_backend import DaqpSolver
    from safefly.solvers.osqp_backend import OsqpColdSolver, OsqpSolver
    from safefly.solvers.qpsolvers_backend import QpsolversSolver

    out: list[Backend] = [
        Backend("osqp", lambda: OsqpSolver(eps=1e-5), "native, update + warm start"),
        Backend("osqp-cold", OsqpColdSolver, "native, new set-up every call"),
    ]
    missing: list[str] = []
    try:
        DaqpSolver()
        out.append(Backend("daqp", DaqpSolver, "native daqp.Model, update (default)"))
    except SolverError:
        missing.append("daqp native: not installed (pip install 'safefly[solvers]')")
    avail = set(qpsolvers.available_solvers)
    for s in QPSOLVERS_ORDER:
        if s in avail:
            out.append(
                Backend(f"qpsolvers:{s}", lambda s=s: QpsolversSolver(s), "qpsolvers.solve_qp")
            )
        else:
            dist = OPTIONAL.get(s, s)
            missing.append(f"qpsolvers:{s}: {dist} not installed (pip install 'safefly[solvers]')")
    out += list(extra)
    missing += list(extra_missing)
    if wanted:
        known = {b.name for b in out}
        missing += [f"{w}: requested but not available here" for w in wanted if w not in known]
        out = [b for b in out if b.name in set(wanted)]
    return out, missing


@dataclass(frozen=True)
class ReplayResult:
    """One backend over the recorded problems.

    Attributes
    ----------
    name, note : str
        Backend label and how it is called.
    measured : ndarray of bool, shape (n_problems,)
        Problems this backend was run on (all, unless it was too slow for the budget and
        every ``stride``-th problem was taken).
    stride : int
        1, or the subsampling step forced by the time budget.
    latency_us : ndarray, shape (n_problems,)
        Median over repeats of the wall time of each call [µs]; NaN where not measured.
    ok : ndarray of bool, shape (n_problems,)
        The backend reported success (last repeat).
    error : ndarray, shape (n_problems,)
        :func:`~safefly.solvers.reference.velocity_error` against the reference [m/s];
        NaN where either failed.
    violation : ndarray, shape (n_problems,)
        Largest row violation of the answer [m/s]; inf where it failed.
    """

    name: str
    note: str
    measured: np.ndarray
    stride: int
    latency_us: np.ndarray
    ok: np.ndarray
    error: np.ndarray
    violation: np.ndarray


def _instances(
    backend: Backend, problems: Sequence[QPProblem], structures: Sequence[QPStructure]
) -> dict[int, QPSolver]:
    """One instance per structure, set up with that structure's first problem."""
    out: dict[int, QPSolver] = {}
    for s in structures:
        first = next((p for p in problems if p.structure == s.index), None)
        if first is None:
            continue
        inst = backend.make()
        inst.setup(first.P, first.q, first.A, first.l, first.u, s.P_pattern, s.A_pattern)
        out[s.index] = inst
    return out


def _timed_solve(solver: QPSolver, p: QPProblem) -> tuple[float, bool, np.ndarray]:
    """``(µs, ok, x)`` of one call; a backend's own exception counts as a failure."""
    t0 = time.perf_counter_ns()
    try:
        sol = solver.solve(p.P, p.q, p.A, p.l, p.u)
        good, x = bool(sol.ok), np.asarray(sol.x, dtype=float)
    except Exception:
        good, x = False, np.full(len(p.q), np.nan)
    return (time.perf_counter_ns() - t0) / 1e3, good, x


def replay(
    backend: Backend,
    problems: Sequence[QPProblem],
    structures: Sequence[QPStructure],
    refs: Sequence[np.ndarray | None],
    repeats: int = 2,
    budget_s: float = 60.0,
) -> ReplayResult:
    """Replay ``problems`` in recorded order through fresh instances of ``backend``.

    Up to :data:`WARMUP` problems (at most 2 s) run untimed first; from their cost, a
    backend that would need more than ``budget_s`` for ``repeats`` timed passes is run
    on every ``stride``-th problem only (reported).
    """
    n = len(problems)
    reps = max(int(repeats), 1)
    solvers = _instances(backend, problems, structures)
    t_start, done = time.perf_counter(), 0
    for p in problems[:WARMUP]:
        _timed_solve(solvers[p.structure], p)
        done += 1
        if time.perf_counter() - t_start > 2.0:
            break
    per_call = (time.perf_counter() - t_start) / max(done, 1)
    stride = max(1, math.ceil(per_call * n * reps / budget_s))
    idx = np.arange(0, n, stride)
    lat = np.full((reps, n), np.nan)
    ok = np.zeros(n, dtype=bool)
    xs: list[np.ndarray] = [np.full(len(p.q), np.nan) for p in problems]
    for rep in range(reps):
        solvers = _instances(backend, problems, structures)
        gc.disable()
        try:
            for i in idx:
                p = problems[i]
                lat[rep, i], ok[i], xs[i] = _timed_solve(solvers[p.structure], p)
        finally:
            gc.enable()
    measured = np.zeros(n, dtype=bool)
    measured[idx] = True
    err = np.full(n, np.nan)
    viol = np.full(n, np.inf)
    for i in idx:
        p, r = problems[i], refs[i]
        if ok[i]:
            viol[i] = violation(p, xs[i])
            if r is not None and xs[i].shape == r.shape:
                err[i] = velocity_error(p, xs[i], r)
    latency = np.full(n, np.nan)
    latency[idx] = np.median(lat[:, idx], axis=0)
    return ReplayResult(backend.name, backend.note, measured, stride, latency, ok, err, viol)


def floor_latency(problems: Sequence[QPProblem], repeats: int = 2) -> np.ndarray | None:
    """Bare DAQP solve time of each problem from Python [µs], shape (n_problems,).

    ``daqp.solve(H, f, A, bupper, blower, sense)`` one-shot (DAQP builds its workspace
    in C), the arrays prepared outside the timing: the least a QP of the filter costs
    from Python. Median over ``repeats``; None when daqp is not installed.
    """
    try:
        import daqp
    except ImportError:
        return None
    data = []
    for p in problems:
        lo, hi = np.maximum(p.l, -1e30), np.minimum(p.u, 1e30)
        sense = np.where(lo == hi, 5, 0).astype(np.int32)
        data.append(
            (np.ascontiguousarray(p.P), p.q.copy(), np.ascontiguousarray(p.A), hi, lo, sense)
        )
    lat = np.empty((max(int(repeats), 1), len(problems)))
    gc.disable()
    try:
        for rep in range(lat.shape[0]):
            for i, (H, f, A, bu, bl, s) in enumerate(data):
                t0 = time.perf_counter_ns()
                daqp.solve(H, f, A, bu, bl, s)
                lat[rep, i] = (time.perf_counter_ns() - t0) / 1e3
    finally:
        gc.enable()
    return np.median(lat, axis=0)


def summarise(
    r: ReplayResult,
    problems: Sequence[QPProblem],
    refs: Sequence[np.ndarray | None],
    floor_us: np.ndarray | None = None,
) -> dict[str, Any]:
    """Table row of one backend over the problems it was run on.

    ``failures``: feasible problems (reference solved) the backend did not solve;
    ``bad_answers``: solved but violating a row by > :data:`VIOLATION_TOL` or farther than
    :data:`AGREE_TOL` from the reference; ``false_ok_on_infeasible``: claimed success on a
    problem the reference finds infeasible; ``max_dv``: largest velocity error;
    ``x_floor_median`` / ``x_floor_p99``: median / p99 latency over those of
    :func:`floor_latency` on the same problems (NaN without a floor).
    """
    mes = r.measured
    feas = np.array([x is not None for x in refs]) & mes
    infeas = ~np.array([x is not None for x in refs]) & mes
    lvl = np.array([p.level for p in problems])
    levels = sorted(set(lvl[mes]))
    lat = r.latency_us
    err = r.error[feas & r.ok]
    med, p99 = float(np.median(lat[mes])), float(np.percentile(lat[mes], 99))
    x_med = x_p99 = math.nan
    if floor_us is not None:
        x_med = med / float(np.median(floor_us[mes]))
        x_p99 = p99 / float(np.percentile(floor_us[mes], 99))
    return {
        "backend": r.name,
        "note": r.note,
        "n": int(mes.sum()),
        "stride": r.stride,
        "median_us": med,
        "p99_us": p99,
        "x_floor_median": x_med,
        "x_floor_p99": x_p99,
        "failures": int(np.sum(feas & ~r.ok)),
        "bad_answers": int(
            np.sum(feas & r.ok & ((r.violation > VIOLATION_TOL) | (r.error > AGREE_TOL)))
        ),
        "false_ok_on_infeasible": int(np.sum(infeas & r.ok)),
        "max_dv": float(err.max()) if err.size else math.nan,
        "p99_dv": float(np.percentile(err, 99)) if err.size else math.nan,
        "failures_by_level": {
            name: int(np.sum(feas & ~r.ok & (lvl == name)))
            for name in levels
            if np.any(feas & ~r.ok & (lvl == name))
        },
        "levels": {
            name: {
                "n": int(np.sum(mes & (lvl == name))),
                "median_us": float(np.median(lat[mes & (lvl == name)])),
                "p99_us": float(np.percentile(lat[mes & (lvl == name)], 99)),
            }
            for name in levels
        },
        "quantiles_us": np.percentile(lat[mes], np.linspace(0, 100, 101)).round(2).tolist(),
    }


def floor_row(floor_us: np.ndarray, problems: Sequence[QPProblem]) -> dict[str, Any]:
    """The floor as a table row (latency columns only)."""
    lvl = np.array([p.level for p in problems])
    return {
        "backend": FLOOR,
        "note": "bare daqp.solve from Python, data prepared beforehand",
        "n": len(floor_us),
        "stride": 1,
        "median_us": float(np.median(floor_us)),
        "p99_us": float(np.percentile(floor_us, 99)),
        "x_floor_median": 1.0,
        "x_floor_p99": 1.0,
        "levels": {
            name: {
                "n": int(np.sum(lvl == name)),
                "median_us": float(np.median(floor_us[lvl == name])),
                "p99_us": float(np.percentile(floor_us[lvl == name], 99)),
            }
            for name in sorted(set(lvl))
        },
        "quantiles_us": np.percentile(floor_us, np.linspace(0, 100, 101)).round(2).tolist(),
    }


def markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    """The main table (one line per backend; the floor row has latency only)."""
    head = (
        "| backend | QPs | median µs | p99 µs | × floor (median / p99) | failures "
        "| bad answers | ok on infeasible | max ‖Δv‖ m/s |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    lines = [head]
    for r in rows:
        ratio = (
            f"{r['x_floor_median']:.1f} / {r['x_floor_p99']:.1f}"
            if math.isfinite(r.get("x_floor_median", math.nan))
            else "-"
        )
        if "failures" not in r:
            tail = "- | - | - | -"
        else:
            tail = (
                f"{r['failures']} | {r['bad_answers']} | {r['false_ok_on_infeasible']} "
                f"| {r['max_dv']:.1e}"
            )
        lines.append(
            f"| {r['backend']} | {r['n']}{'*' if r['stride'] > 1 else ''} "
            f"| {r['median_us']:.1f} | {r['p99_us']:.1f} | {ratio} | {tail} |"
        )
    return "\n".join(lines)


def level_table(rows: Sequence[dict[str, Any]]) -> str:
    """Median / p99 latency per cascade level and backend [µs]."""
    levels = sorted({k for r in rows for k in r["levels"]})
    counts = {k: max(r["levels"].get(k, {}).get("n", 0) for r in rows) for k in levels}
    head = "| backend | " + " | ".join(f"{k} (n={counts[k]})" for k in levels) + " |"
    lines = [head, "|---|" + "---:|" * len(levels)]
    for r in rows:
        cells = [
            f"{r['levels'][k]['median_us']:.0f} / {r['levels'][k]['p99_us']:.0f}"
            if k in r["levels"]
            else "-"
            for k in levels
        ]
        lines.append(f"| {r['backend']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
