"""QP recording (safefly.solvers.recording), reference and replay (safefly.solvers.replay)."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from safefly import FilterConfig, SafetyFilter
from safefly.errors import InputError, SolverError
from safefly.radar import RadarConfig, sensor_specs
from safefly.radar.scan import RadarScan, SensorSpec
from safefly.solvers import DaqpSolver, make_solver
from safefly.solvers.recording import UNLABELLED, QPRecorder, RecordingSolver
from safefly.solvers.reference import reference_solutions, velocity_error, violation
from safefly.solvers.replay import (
    FLOOR,
    available_backends,
    floor_latency,
    floor_row,
    markdown_table,
    replay,
    summarise,
)
from safefly.state import VehicleState
from safefly.tasks import WallDistance

ROOT = Path(__file__).resolve().parents[1]


def ring() -> tuple[SensorSpec, ...]:
    """The thesis ring: six 60° sectors, ±15° high, 5 m range (no up/down)."""
    return sensor_specs(RadarConfig())


def scan(ranges: np.ndarray, t: float = 0.0) -> RadarScan:
    n = len(ranges)
    return RadarScan(t, "range", ring(), np.eye(3), np.isfinite(ranges), ranges,
                     np.full(n, t), np.ones(n, bool))  # fmt: skip


def test_recording_filter_gives_same_answer_and_copies_the_problem():
    plain = SafetyFilter(FilterConfig())
    rec = QPRecorder()
    r = np.array([3.0, np.inf, np.inf, np.inf, 2.5, np.inf])
    v_p = np.array([3.0, 0.0, 0.0])
    a = plain.filter(v_p, scan(r))
    with rec.recording(source="hand"):  # the filter makes its solvers at the first scan
        recorded = SafetyFilter(FilterConfig())
        b = recorded.filter(v_p, scan(r))
    np.testing.assert_allclose(a.velocity, b.velocity, atol=1e-9)
    # the pilot wants 3 m/s at a wall 3 m ahead: braked, not passed through
    assert b.velocity[0] < 2.9
    assert len(rec.problems) == 1 and len(rec.structures) == 2  # cascade + fallback
    p = rec.problems[0]
    assert (p.source, p.run, p.level, p.ok) == ("hand", 0, "safety", True)
    np.testing.assert_allclose(p.x[:3], b.velocity, atol=1e-9)
    # later ticks must not alter the stored copy; outside the block nothing new is wrapped
    saved = p.u.copy()
    recorded.filter(v_p, scan(np.full(6, 1.6), 0.05))
    np.testing.assert_array_equal(rec.problems[0].u, saved)
    assert rec.problems[-1].run == 1
    assert not isinstance(make_solver("daqp"), RecordingSolver)


def test_cascade_levels_are_labelled_in_solve_order():
    rec = QPRecorder()
    f = SafetyFilter(FilterConfig(), solver_factory=rec.factory("daqp"))
    r = np.array([np.inf, 3.0, np.inf, np.inf, np.inf, np.inf])  # wall on the left
    state = VehicleState.from_vector(0.0, np.zeros(12))
    res = f.filter(np.array([1.0, 0.0, 0.0]), scan(r), state, [WallDistance("left", 2.0)])
    assert [lv.name for lv in res.levels] == ["safety", "tasks", "pilot"]
    assert [p.level for p in rec.problems] == ["safety", "tasks", "pilot"]


def test_osqp_task_levels_are_proximal_steps_of_one_level():
    """On OSQP a task level is several strictly convex QPs, all labelled with the level,
    and its answer is the exact level's (DAQP's) to the backend's accuracy."""
    rec = QPRecorder()
    cfg = FilterConfig(backend="osqp")
    f = SafetyFilter(cfg, solver_factory=rec.factory("osqp"))
    exact = SafetyFilter(FilterConfig(backend="daqp"))
    r = np.array([np.inf, 3.0, np.inf, np.inf, np.inf, np.inf])
    state = VehicleState.from_vector(0.0, np.zeros(12))
    args = (np.array([1.0, 0.0, 0.0]), scan(r), state, [WallDistance("left", 2.0)])
    res, ref = f.filter(*args), exact.filter(*args)
    assert [lv.name for lv in res.levels] == ["safety", "tasks", "pilot"]
    levels = [p.level for p in rec.problems]
    assert levels[0] == "safety" and levels[-1] == "pilot"
    assert set(levels[1:-1]) == {"tasks"} and len(levels) >= 3
    task_P = [p.P for p in rec.problems if p.level == "tasks"]
    assert min(np.linalg.eigvalsh(P[:3, :3]).min() for P in task_P) > 0.5  # not flat
    np.testing.assert_allclose(res.velocity, ref.velocity, atol=1e-3)


def test_solve_before_setup_raises():
    rs = RecordingSolver(DaqpSolver(), QPRecorder())
    with pytest.raises(InputError, match="before setup"):
        rs.solve(np.eye(3), np.zeros(3), np.eye(3), -np.ones(3), np.ones(3))


def test_unannounced_solve_is_unlabelled_and_tolerance_is_the_inner_one():
    rec = QPRecorder()
    s = rec.wrap(make_solver("osqp", 1e-6))
    assert s.tolerance == 1e-6 and rec.wrap(DaqpSolver()).tolerance == 0.0
    P, q, A = 2 * np.eye(3), np.zeros(3), np.eye(3)
    s.setup(P, q, A, -np.ones(3), np.ones(3), np.ones((3, 3), bool), np.ones((3, 3), bool))
    s.solve(P, q, A, -np.ones(3), np.ones(3))
    s.note_level("pilot")
    s.solve(P, q, A, -np.ones(3), np.ones(3))
    assert [p.level for p in rec.problems] == [UNLABELLED, "pilot"]


def test_recording_blocks_nest_and_end():
    outer, inner = QPRecorder(), QPRecorder()
    with outer.recording("a"):
        with inner.recording("b"):
            s = make_solver("daqp")
        t = make_solver("daqp")
    assert isinstance(s, RecordingSolver) and isinstance(s.inner, RecordingSolver)
    assert s.recorder is outer and s.inner.recorder is inner
    assert isinstance(t, RecordingSolver) and isinstance(t.inner, DaqpSolver)
    assert not isinstance(make_solver("daqp"), RecordingSolver)
    with pytest.raises(SolverError, match="unknown QP backend"):
        QPRecorder().factory("nope")


@pytest.fixture(scope="module")
def recorded() -> QPRecorder:
    """Two short OSQP-flown wall-follow flights (multi-level tasks) and a stop."""
    from safefly.scenarios import load_scenario, simulate

    rec = QPRecorder()
    for name, t in (("filter-wallfollow", 3.0), ("filter-valve", 1.5)):
        sc = load_scenario(name)
        sc = dataclasses.replace(sc, filter={**sc.filter, "backend": "osqp"})
        with rec.recording(source=name):
            simulate(sc, duration=t)
    return rec


@pytest.fixture(scope="module")
def refs(recorded):
    return reference_solutions(recorded.problems)[0]


def test_replay_reproduces_the_flight_answers(recorded, refs):
    probs = recorded.problems
    assert len(probs) > 100
    levels = {p.level for p in probs}
    # (the band level, met by the answer above on these 3 s, is frozen without a QP)
    assert {"safety", "pilot", "tasks:1"} <= levels
    backends, _ = available_backends(["osqp", "daqp"])
    assert {b.name for b in backends} == {"osqp", "daqp"}
    feasible = np.array([r is not None for r in refs])
    assert feasible.sum() >= len(probs) - 5
    for b in backends:
        res = replay(b, probs, recorded.structures, refs, repeats=1)
        row = summarise(res, probs, refs)
        # OSQP, posed for an iterative backend and certified by polishing, fails no
        # feasible QP here (nor in the full benchmark, docs/solvers.md)
        assert row["failures"] == 0, row
        assert row["bad_answers"] == 0 and row["false_ok_on_infeasible"] == 0, row
        assert np.nanmax(res.error[res.ok & feasible]) < 1e-4, b.name
        assert np.all(res.latency_us[res.measured] > 0)
        assert row["median_us"] <= row["p99_us"]
    # the flight's own answers (OSQP) agree with the reference too
    flown = [velocity_error(p, p.x, r) for p, r in zip(probs, refs, strict=True) if r is not None]
    assert max(flown) < 1e-4


def test_reference_marks_infeasible_problem_and_violation():
    rec = QPRecorder()
    s = RecordingSolver(DaqpSolver(), rec)
    P, q, A = 2 * np.eye(3), np.zeros(3), np.vstack([np.eye(3), -np.eye(3)])
    lo = np.full(6, -np.inf)
    hi = np.array([1.0, 1.0, 1.0, -2.0, 1.0, 1.0])  # x <= 1 and -x <= -2: infeasible
    pat = np.ones((6, 3), bool)
    s.setup(P, q, A, lo, np.ones(6), np.ones((3, 3), bool), pat)
    s.solve(P, q, A, lo, np.ones(6))
    s.solve(P, q, A, lo, hi)
    refs, _ = reference_solutions(rec.problems)
    assert refs[0] is not None and np.allclose(refs[0], 0.0, atol=1e-9)
    assert refs[1] is None
    assert violation(rec.problems[1], np.array([1.5, 0.0, 0.0])) == pytest.approx(0.5)


def test_velocity_error_on_tasks_level_uses_the_level_metric(recorded):
    p = next(p for p in recorded.problems if p.level.startswith("tasks"))
    ref = p.x.copy()
    Pv = 0.5 * p.P[:3, :3]
    w, V = np.linalg.eigh(Pv)
    for k in (0, -1):
        moved = ref.copy()
        moved[:3] += 0.3 * V[:, k]
        assert velocity_error(p, moved, ref) == pytest.approx(0.3 * math.sqrt(w[k]), rel=1e-6)
    safety = next(p for p in recorded.problems if p.level == "safety")
    assert velocity_error(safety, safety.x + 0.1, safety.x) == pytest.approx(0.1 * math.sqrt(3))


def test_floor_and_ratios(recorded, refs):
    probs = recorded.problems[:200]
    floor = floor_latency(probs, repeats=1)
    assert floor is not None and floor.shape == (len(probs),) and np.all(floor > 0)
    (daqp,), _ = available_backends(["daqp"])
    res = replay(daqp, probs, recorded.structures, refs[:200], repeats=1)
    row = summarise(res, probs, refs[:200], floor)
    assert row["x_floor_median"] == pytest.approx(
        row["median_us"] / float(np.median(floor)), rel=1e-9
    )
    top = floor_row(floor, probs)
    table = markdown_table([top, row])
    assert f"| {FLOOR} | {len(probs)} |" in table and "| 1.0 / 1.0 | - |" in table


def test_replay_subsamples_a_backend_too_slow_for_the_budget(recorded, refs):
    probs = recorded.problems
    (osqp,), _ = available_backends(["osqp"])
    res = replay(osqp, probs, recorded.structures, refs, repeats=1, budget_s=1e-4)
    assert res.stride > 1
    assert res.measured.sum() == len(range(0, len(probs), res.stride))
    assert np.isnan(res.latency_us[~res.measured]).all()
    row = summarise(res, probs, refs)
    assert row["n"] == res.measured.sum() and row["stride"] == res.stride
    assert np.isfinite(row["median_us"]) and row["failures"] == 0
    assert "*" in markdown_table([row])


def test_default_dependencies_only_skip_optional_backends(monkeypatch, recorded):
    """Without the solvers extra: daqp and the qpsolvers backends other than osqp are
    reported missing, and the reference falls back to tight OSQP."""
    import qpsolvers

    import safefly.solvers.daqp_backend as daqp_backend

    def no_daqp(self, primal_tol=1e-8):
        raise SolverError("backend 'daqp' is not installed (pip install daqp)")

    monkeypatch.setattr(qpsolvers, "available_solvers", ["osqp"])
    monkeypatch.setattr(daqp_backend.DaqpSolver, "__init__", no_daqp)
    backends, missing = available_backends()
    names = {b.name for b in backends}
    assert {"osqp", "osqp-cold", "qpsolvers:osqp"} <= names
    assert "daqp" not in names and "qpsolvers:quadprog" not in names
    assert any(m.startswith("daqp native: not installed") for m in missing)
    assert any("quadprog not installed (pip install 'safefly[solvers]')" in m for m in missing)
    probs = recorded.problems[:30]
    refs, method = reference_solutions(probs)
    assert method.startswith("OSQP eps 1e-10")
    assert all(r is not None for r in refs)
    for p, r in zip(probs, refs, strict=True):
        assert violation(p, r) <= 1e-6
        assert velocity_error(p, p.x, r) < 1e-3


def test_benchmark_script_prints_table_with_floor_and_writes_json(tmp_path):
    nb = tmp_path / "nb.json"
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "solvers.py"), "--quick", "--random", "1",
         "--duration", "2", "--repeats", "1", "--out", str(tmp_path), "--demos",
         "filter-valve", "--backends", "osqp", "daqp", "no-such", "--no-plot",
         "--save-notebook-data", str(nb)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert "| backend | QPs | median µs | p99 µs | × floor" in out.stdout
    assert f"| {FLOOR} |" in out.stdout and "| osqp |" in out.stdout
    assert "skipped: no-such: requested but not available here" in out.stdout
    data = json.loads(nb.read_text())
    assert data == json.loads((tmp_path / "solvers.json").read_text())
    assert {r["backend"] for r in data["rows"]} == {FLOOR, "osqp", "daqp"}
    assert data["n_problems"] > 0 and len(data["rows"][0]["quantiles_us"]) == 101
    assert data["demos"] == ["filter-valve"] and data["flights"] == [
        "filter-valve",
        "flight-000000",
    ]
    assert data["record_backend"] == "osqp"
    bad = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "solvers.py"), "--repeats", "0"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert bad.returncode == 2
