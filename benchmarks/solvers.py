"""Replay the QPs the safety filter really solves through every available QP backend.

1. *Record*: fly the two thesis demonstrations (7a: stop in front of an obstacle while
   the pilot pushes; 7b: follow a wall past an object at the side) and a seeded random
   set of flights in the closed-loop simulator, with a recording solver wrapper
   (:mod:`safefly.solvers.recording`) that copies every QP the filter poses, labelled by
   cascade level (safety / tasks / pilot / min_violation).
2. *Reference*: solve each problem tightly (quadprog, an exact active-set method, when
   installed; else OSQP at eps 1e-10 with polishing). Problems the reference finds
   infeasible are kept apart: a backend should report failure on them.
3. *Replay* the recorded sequence through each backend: OSQP native with ``update`` +
   warm start (the default), OSQP cold (set up anew each call), DAQP native, every
   ``qpsolvers`` backend that is installed, and casadi's ``conic`` interface (qpoases,
   osqp, daqp, highs plugins). Latency is the wall time of the backend call as the filter
   makes it (data conversion included) [µs].

Prints markdown tables (overall, and per cascade level) and writes
``<out>/solvers.json`` and ``<out>/solvers.png`` (latency distribution per solver).
``--save-notebook-data`` also writes ``notebooks/data/solver_results.json``.

Usage::

    python benchmarks/solvers.py [--random 6] [--repeats 2] [--out benchmarks/results]
                                 [--backends osqp daqp ...] [--demos filter-valve ...]
                                 [--quick] [--save-notebook-data]
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import gc
import io
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from safefly.errors import SafeflyError, SolverError
from safefly.solvers.base import (
    INF_BOUND,
    QPBackend,
    QPData,
    QPSolution,
    QPSolver,
    timed_solution,
)
from safefly.solvers.qpsolvers_backend import HIGHS_TIME_LIMIT
from safefly.solvers.recording import QPProblem, QPRecorder, QPStructure

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DATA = ROOT / "notebooks" / "data" / "solver_results.json"
#: Optional backends and the pip distribution each comes from (the ``solvers`` extra).
OPTIONAL = {
    "daqp": "daqp",
    "quadprog": "quadprog",
    "clarabel": "clarabel",
    "proxqp": "proxsuite",
    "piqp": "piqp",
    "highs": "highspy",
}
QPSOLVERS_ORDER = ("daqp", "proxqp", "quadprog", "clarabel", "piqp", "highs", "osqp")
CASADI_PLUGINS = ("qpoases", "osqp", "daqp", "highs")
#: A backend answer violating a row by more than this counts as a bad answer [m/s].
VIOLATION_TOL = 1e-4
#: ... and one farther than this from the reference counts as a wrong answer [m/s].
AGREE_TOL = 1e-3
#: Problems solved untimed before each backend's timed replays.
WARMUP = 100


# ------------------------------------------------------------------ recording
def _demo_names() -> list[str]:
    """The 7a/7b scenarios: the filter-* files when they exist, else the older ones."""
    from safefly.scenarios import scenario_names

    names = scenario_names()
    demos = [n for n in names if n.startswith("filter-")]
    return demos if demos else [n for n in ("valve-push", "wall-follow") if n in names]


def random_scenario(seed: int, duration: float = 8.0) -> Any:
    """A seeded random closed-loop flight in the default tank.

    One to three obstacles (vertical cylinders, boxes, horizontal pipes) placed at least
    2.5 m from the start, a random start and heading, and either three random stick
    commands (up to 3 m/s) or, every third seed, a wall-follow request starting 2.3 m from
    the wall on the requested side.
    """
    from safefly.scenarios import parse_scenario

    rng = np.random.default_rng(seed)
    start = rng.uniform(3.0, 17.0, 3)
    wall_follow = seed % 3 == 2
    yaw = float(rng.uniform(-180.0, 180.0))
    side = "left" if rng.random() < 0.5 else "right"
    if wall_follow:
        # Face along a wall, 2.3 m from the wall on the requested side, room ahead.
        k = int(rng.integers(0, 4))
        yaw = 90.0 * k
        heading = np.round([math.cos(math.radians(yaw)), math.sin(math.radians(yaw))])
        to_wall = np.array([-heading[1], heading[0]]) * (1.0 if side == "left" else -1.0)
        for axis in range(2):
            if to_wall[axis] != 0.0:
                start[axis] = 17.7 if to_wall[axis] > 0 else 2.3
            if heading[axis] != 0.0:
                start[axis] = 3.0 if heading[axis] > 0 else 17.0
    obstacles: list[dict[str, Any]] = []
    while len(obstacles) < int(rng.integers(1, 4)):
        kind = ("cylinder", "box", "segment")[int(rng.integers(0, 3))]
        c = rng.uniform(2.0, 18.0, 3)
        if kind == "cylinder":
            r = float(rng.uniform(0.3, 1.2))
            if np.hypot(*(c[:2] - start[:2])) < r + 2.5:
                continue
            obstacles.append(
                {"type": "cylinder", "center": c[:2].tolist(), "radius": r, "z": [0.0, 20.0]}
            )
        elif kind == "box":
            h = rng.uniform(0.5, 1.5, 3)
            if np.all(np.abs(c - start) < h + 2.5):
                continue
            obstacles.append({"type": "box", "min": (c - h).tolist(), "max": (c + h).tolist()})
        else:
            if abs(c[2] - start[2]) < 2.5:
                continue
            obstacles.append(
                {
                    "type": "segment",
                    "a": [0.0, float(c[1]), float(c[2])],
                    "b": [20.0, float(c[1]), float(c[2])],
                    "radius": float(rng.uniform(0.005, 0.2)),
                    "known": False,
                }
            )
    if wall_follow:
        pilot: dict[str, Any] = {"wall_follow": {"side": side, "distance": 2.0, "speed": 1.5}}
    else:
        cmds = []
        for k in range(3):
            v = rng.normal(size=3) * np.array([1.0, 1.0, 0.3])
            v *= float(rng.uniform(1.0, 3.0)) / max(float(np.linalg.norm(v)), 1e-9)
            cmds.append({"t": k * duration / 3, "v": v.tolist()})
        pilot = {"commands": cmds}
    data = {
        "name": f"random-{seed}",
        "duration": duration,
        "algorithm": "safefly",
        "tank": {"size": [20.0, 20.0, 20.0]},
        "obstacles": obstacles,
        "drone": {"start": start.tolist(), "yaw": yaw},
        "radar": {"mode": "range", "up_down": True, "seed": seed},
        "pilot": pilot,
    }
    return parse_scenario(data, f"random-{seed}.toml")


def instrument(controller: Any, recorder: QPRecorder, backend: str = "osqp") -> int:
    """Replace every :class:`SafetyFilter` a controller holds by a recording one.

    Looks at the controller's attributes and, one level down, at those of any
    :class:`SafetyController` it holds (the hybrid controller keeps one as a fallback).
    Returns the number of filters replaced.
    """
    from safefly.filter.controller import SafetyController
    from safefly.filter.core import SafetyFilter
    from safefly.solvers.recording import LabellingFilter

    count = 0
    holders = [controller] + [
        v for v in vars(controller).values() if isinstance(v, SafetyController)
    ]
    for obj in holders:
        for name, val in list(vars(obj).items()):
            if isinstance(val, SafetyFilter):
                rec_filter = SafetyFilter(val.config, recorder.factory(backend, val.config.eps))
                setattr(obj, name, LabellingFilter(rec_filter, recorder))
                count += 1
    return count


def record_flights(
    scenarios: Sequence[Any], backend: str = "osqp", duration: float | None = None
) -> QPRecorder:
    """Fly each scenario with its registry controller, recording the filter's QPs.

    Parameters
    ----------
    scenarios : sequence of Scenario
        Flights; each is flown by ``make_controller(scenario.algorithm)`` with its safety
        filter(s) swapped for recording ones (see :func:`instrument`).
    backend : str
        Backend that solves during the flights.
    duration : float, optional
        Simulated time per flight [s] (default: each scenario's).

    Raises
    ------
    ScenarioError
        A scenario whose controller holds no safety filter.
    """
    from safefly.algorithms import make_controller
    from safefly.errors import ScenarioError
    from safefly.scenarios import simulate

    rec = QPRecorder()
    for sc in scenarios:
        ctrl = make_controller(sc.algorithm, sc)
        if instrument(ctrl, rec, backend) == 0:
            raise ScenarioError(f"{sc.name}: algorithm {sc.algorithm!r} has no safety filter")
        rec.source, rec.tick = sc.name, 0
        simulate(sc, controller=ctrl, duration=duration)
    return rec


# ------------------------------------------------------------------ backends
@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Silence stdout at the file-descriptor level (C libraries print banners)."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)


def _casadi_options(plugin: str) -> dict[str, Any]:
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
        opts = {"error_on_fail": False, **_casadi_options(self.plugin)}
        with _quiet():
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
        lb = np.maximum(lo, -np.inf)
        ub = np.minimum(hi, np.inf)
        r = self._fn(h=h, g=q, a=a, lba=lb, uba=ub)
        x = np.asarray(r["x"], dtype=float).ravel()
        ok = bool(self._fn.stats().get("success", False)) and bool(np.isfinite(x).all())
        return timed_solution(t0, x, ok, str(self._fn.stats().get("return_status", "")))


class ColdOsqp(QPBackend):
    """OSQP native, set up from scratch on every call (no reuse, no warm start)."""

    name = "osqp-cold"

    def _setup(self, qp: QPData, P_pattern: np.ndarray, A_pattern: np.ndarray) -> None:
        """Remember the patterns only."""
        self._pat = (P_pattern, A_pattern)

    def _solve(
        self, P: np.ndarray, q: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> QPSolution:
        """Set up a fresh :class:`~safefly.solvers.osqp_backend.OsqpSolver` and solve once."""
        from safefly.solvers.osqp_backend import OsqpSolver

        t0 = time.perf_counter()
        s = OsqpSolver(eps=1e-5)
        s.setup(P, q, A, lo, hi, *self._pat)
        sol = s.solve(P, q, A, lo, hi)
        return timed_solution(t0, sol.x, sol.ok, sol.status)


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
) -> tuple[list[Backend], list[str]]:
    """Backends that can run here, and messages about the ones that cannot.

    Parameters
    ----------
    wanted : sequence of str, optional
        Restrict to these names (``osqp``, ``osqp-cold``, ``daqp``, ``qpsolvers:<x>``,
        ``casadi:<plugin>``).
    """
    from safefly.solvers.daqp_backend import DaqpSolver
    from safefly.solvers.osqp_backend import OsqpSolver
    from safefly.solvers.qpsolvers_backend import QpsolversSolver

    out: list[Backend] = [
        Backend("osqp", lambda: OsqpSolver(eps=1e-5), "native, update + warm start (default)"),
        Backend("osqp-cold", ColdOsqp, "native, new set-up every call"),
    ]
    missing: list[str] = []
    try:
        DaqpSolver()
        out.append(Backend("daqp", DaqpSolver, "native daqp.Model, update"))
    except SolverError:
        missing.append("daqp native: not installed (pip install 'safefly[solvers]')")
    import qpsolvers

    avail = set(qpsolvers.available_solvers)
    for s in QPSOLVERS_ORDER:
        if s in avail:
            out.append(
                Backend(f"qpsolvers:{s}", lambda s=s: QpsolversSolver(s), "qpsolvers.solve_qp")
            )
        else:
            dist = OPTIONAL.get(s, s)
            missing.append(f"qpsolvers:{s}: {dist} not installed (pip install 'safefly[solvers]')")
    import casadi as ca

    for p in CASADI_PLUGINS:
        if ca.has_conic(p):
            out.append(Backend(f"casadi:{p}", lambda p=p: CasadiConic(p), "casadi.conic"))
        else:
            missing.append(f"casadi:{p}: plugin not in this casadi build")
    if wanted:
        known = {b.name for b in out}
        for w in wanted:
            if w not in known:
                missing.append(f"{w}: requested but not available here")
        out = [b for b in out if b.name in set(wanted)]
    return out, missing


# ------------------------------------------------------------------ reference
def _violation(p: QPProblem, x: np.ndarray) -> float:
    """Largest row violation of ``x`` (inf when not finite)."""
    if x.shape != p.q.shape or not np.isfinite(x).all():
        return math.inf
    Ax = p.A @ x
    lo = np.where(p.l > -INF_BOUND, p.l - Ax, -np.inf)
    hi = np.where(p.u < INF_BOUND, Ax - p.u, -np.inf)
    return max(float(lo.max(initial=0.0)), float(hi.max(initial=0.0)), 0.0)


def _tight_osqp(p: QPProblem) -> np.ndarray | None:
    import osqp
    import scipy.sparse as sp

    prob = osqp.OSQP()
    with _quiet():
        prob.setup(
            sp.csc_matrix(np.triu(p.P)),
            p.q,
            sp.csc_matrix(p.A),
            np.maximum(p.l, -1e30),
            np.minimum(p.u, 1e30),
            eps_abs=1e-10,
            eps_rel=1e-10,
            polishing=True,
            verbose=False,
            max_iter=200000,
        )
        res = prob.solve(raise_error=False)
    ok = res.info.status_val == int(osqp.SolverStatus.OSQP_SOLVED)
    x = np.asarray(res.x, dtype=float)
    return x.copy() if ok and np.isfinite(x).all() and np.abs(x).max() < 1e8 else None


def reference_solutions(problems: Sequence[QPProblem]) -> tuple[list[np.ndarray | None], str]:
    """Tight solution of each problem (None = infeasible / unsolvable) and the method used.

    quadprog (exact dual active set) when installed, each answer checked for feasibility
    within 1e-8 and re-solved by tight OSQP when quadprog fails; else tight OSQP.
    """
    import qpsolvers

    from safefly.solvers.qpsolvers_backend import QpsolversSolver

    use_qp = "quadprog" in qpsolvers.available_solvers
    method = "quadprog (exact), tight OSQP where it fails" if use_qp else "OSQP eps 1e-10 + polish"
    qp = QpsolversSolver("quadprog") if use_qp else None
    out: list[np.ndarray | None] = []
    for p in problems:
        x: np.ndarray | None = None
        if qp is not None:
            sol = qp.solve(p.P, p.q, p.A, p.l, p.u)
            if sol.ok and _violation(p, sol.x) <= 1e-8:
                x = sol.x
        if x is None:
            x = _tight_osqp(p)
            if x is not None and _violation(p, x) > 1e-6:
                x = None
        out.append(x)
    return out, method


# ------------------------------------------------------------------ replay
def velocity_error(p: QPProblem, x: np.ndarray, ref: np.ndarray) -> float:
    """Disagreement of ``x`` with the reference in the velocity part [m/s].

    ``‖v − v_ref‖`` for every level except ``"tasks"``: there only the task values ``J v``
    are defined (the other directions carry a 1e-6 regulariser and are re-solved by the
    pilot level), so the error is ``√(Δv' (P_vv / 2) Δv) ≈ ‖J Δv‖``.
    """
    dv = x[:3] - ref[:3]
    if p.level.startswith("tasks"):  # "tasks", or "tasks:<k>" for multi-level tasks
        return float(math.sqrt(max(float(dv @ (0.5 * p.P[:3, :3]) @ dv), 0.0)))
    return float(np.linalg.norm(dv))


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
        :func:`velocity_error` against the reference [m/s]; NaN where either failed.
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

    One instance per structure is set up with that structure's first problem (as the
    filter does), then the problems are solved in order, so warm starts see the same
    sequence as in flight. Up to :data:`WARMUP` problems (at most 2 s) run untimed first;
    from their cost, a backend that would need more than ``budget_s`` for ``repeats``
    timed passes is run on every ``stride``-th problem only (reported).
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
            viol[i] = _violation(p, xs[i])
            if r is not None and xs[i].shape == r.shape:
                err[i] = velocity_error(p, xs[i], r)
    latency = np.full(n, np.nan)
    latency[idx] = np.median(lat[:, idx], axis=0)
    return ReplayResult(backend.name, backend.note, measured, stride, latency, ok, err, viol)


def summarise(
    r: ReplayResult, problems: Sequence[QPProblem], refs: Sequence[np.ndarray | None]
) -> dict[str, Any]:
    """Table row of one backend over the problems it was run on.

    ``failures``: feasible problems (reference solved) the backend did not solve;
    ``bad_answers``: solved but violating a row by > :data:`VIOLATION_TOL` or farther than
    :data:`AGREE_TOL` from the reference; ``false_ok_on_infeasible``: claimed success on a
    problem the reference finds infeasible; ``max_dv``: largest :func:`velocity_error`.
    """
    mes = r.measured
    feas = np.array([x is not None for x in refs]) & mes
    infeas = ~np.array([x is not None for x in refs]) & mes
    lvl = np.array([p.level for p in problems])
    levels = sorted(set(lvl[mes]))
    lat = r.latency_us
    err = r.error[feas & r.ok]
    return {
        "backend": r.name,
        "note": r.note,
        "n": int(mes.sum()),
        "stride": r.stride,
        "median_us": float(np.median(lat[mes])),
        "p99_us": float(np.percentile(lat[mes], 99)),
        "failures": int(np.sum(feas & ~r.ok)),
        "bad_answers": int(
            np.sum(feas & r.ok & ((r.violation > VIOLATION_TOL) | (r.error > AGREE_TOL)))
        ),
        "false_ok_on_infeasible": int(np.sum(infeas & r.ok)),
        "max_dv": float(err.max()) if err.size else float("nan"),
        "p99_dv": float(np.percentile(err, 99)) if err.size else float("nan"),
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


# ------------------------------------------------------------------ output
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


def markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    """The main table (one line per backend)."""
    head = (
        "| backend | QPs | median µs | p99 µs | failures | bad answers | ok on infeasible "
        "| max ‖Δv‖ m/s |\n|---|---:|---:|---:|---:|---:|---:|---:|"
    )
    lines = [head]
    for r in rows:
        lines.append(
            f"| {r['backend']} | {r['n']}{'*' if r['stride'] > 1 else ''} "
            f"| {r['median_us']:.1f} | {r['p99_us']:.1f} | {r['failures']} "
            f"| {r['bad_answers']} | {r['false_ok_on_infeasible']} | {r['max_dv']:.1e} |"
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


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Record, reference, replay; return the full results mapping."""
    from safefly.scenarios import load_scenario

    duration = 4.0 if args.quick else None
    demos = [load_scenario(n) for n in (args.demos if args.demos is not None else _demo_names())]
    rand_dur = 4.0 if args.quick else 8.0
    scenarios = demos + [random_scenario(s, rand_dur) for s in range(args.random)]
    t0 = time.perf_counter()
    rec = record_flights(scenarios, duration=duration)
    t_rec = time.perf_counter() - t0
    problems = rec.problems
    if not problems:
        raise SolverError("no QPs were recorded (did the flights have a radar?)")
    refs, method = reference_solutions(problems)
    backends, missing = available_backends(args.backends)
    results = []
    for b in backends:
        with _quiet():  # some backends print banners (HiGHS through qpsolvers)
            results.append(replay(b, problems, rec.structures, refs, args.repeats, args.budget))
    rows = [summarise(r, problems, refs) for r in results]
    by_level: dict[str, int] = {}
    for p in problems:
        by_level[p.level] = by_level.get(p.level, 0) + 1
    return {
        "machine": machine_info(),
        "flights": [sc.name for sc in scenarios],
        "demos": [sc.name for sc in demos],
        "n_problems": len(problems),
        "n_infeasible": int(sum(x is None for x in refs)),
        "problems_by_level": by_level,
        "shapes": sorted({f"{s.shape[0]}x{s.shape[1]}" for s in rec.structures}),
        "record_s": t_rec,
        "reference": method,
        "repeats": args.repeats,
        "missing": missing,
        "rows": rows,
        "_results": results,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (see the module docstring)."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--random", type=int, default=6, help="random flights (default 6)")
    ap.add_argument("--repeats", type=int, default=2, help="timed replays (default 2)")
    ap.add_argument("--backends", nargs="+", default=None, help="only these backends")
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
    if args.random < 0 or args.repeats < 1:
        ap.error("--random must be >= 0 and --repeats >= 1")
    try:
        res = run(args)
    except SafeflyError as exc:
        print(f"solvers.py: error: {exc}", file=sys.stderr)
        return 2
    results = res.pop("_results")
    m = res["machine"]
    print(
        f"# QP backends on the safety filter's own QPs ({m['date']}, {m['cpu']}, "
        f"{m['cores']} cores, Python {m['python']})\n"
    )
    print(
        f"{res['n_problems']} QPs recorded from {len(res['flights'])} flights "
        f"({', '.join(res['demos'])} + {len(res['flights']) - len(res['demos'])} random) "
        f"in {res['record_s']:.1f} s; shapes (n x m) {', '.join(res['shapes'])}; "
        f"by level {res['problems_by_level']}; {res['n_infeasible']} infeasible; "
        f"reference: {res['reference']}; latency = median of {res['repeats']} replays.\n"
    )
    print(markdown_table(res["rows"]))
    if any(r["stride"] > 1 for r in res["rows"]):
        print("\n\\* too slow for the time budget: run on every k-th QP only (k = 'stride').")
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
