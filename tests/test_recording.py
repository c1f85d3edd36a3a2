"""QP recording wrapper and the solver benchmark's replay / reference / table logic."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from safefly import FilterConfig, SafetyFilter
from safefly.errors import InputError
from safefly.radar import RadarConfig, sensor_specs
from safefly.radar.scan import RadarScan, SensorSpec
from safefly.solvers import DaqpSolver
from safefly.solvers.recording import QPRecorder, RecordingSolver, record_filter
from safefly.state import VehicleState
from safefly.tasks import WallDistance

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import solvers as bench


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
    recorded = record_filter(FilterConfig(), rec, source="hand")
    r = np.array([3.0, np.inf, np.inf, np.inf, 2.5, np.inf])
    v_p = np.array([3.0, 0.0, 0.0])
    a, b = plain.filter(v_p, scan(r)), recorded.filter(v_p, scan(r))
    np.testing.assert_allclose(a.velocity, b.velocity, atol=1e-9)
    # the pilot wants 3 m/s at a wall 3 m ahead: braked, not passed through
    assert b.velocity[0] < 2.9
    assert len(rec.problems) == 1 and len(rec.structures) == 2  # cascade + fallback
    p = rec.problems[0]
    assert (p.source, p.tick, p.level, p.ok) == ("hand", 0, "safety", True)
    np.testing.assert_allclose(p.x[:3], b.velocity, atol=1e-4)
    # later ticks must not alter the stored copy
    saved = p.u.copy()
    recorded.filter(v_p, scan(np.full(6, 1.6), 0.05))
    np.testing.assert_array_equal(rec.problems[0].u, saved)
    assert rec.problems[-1].tick == 1


def test_cascade_levels_are_labelled_in_solve_order():
    rec = QPRecorder()
    f = record_filter(FilterConfig(), rec, source="wall")
    r = np.array([np.inf, 3.0, np.inf, np.inf, np.inf, np.inf])  # wall on the left
    state = VehicleState.from_vector(0.0, np.zeros(12))
    res = f.filter(np.array([1.0, 0.0, 0.0]), scan(r), state, [WallDistance("left", 2.0)])
    assert [lv.name for lv in res.levels] == ["safety", "tasks", "pilot"]
    assert [p.level for p in rec.problems] == ["safety", "tasks", "pilot"]


def test_solve_before_setup_raises():
    rs = RecordingSolver(DaqpSolver(), QPRecorder())
    with pytest.raises(InputError, match="before setup"):
        rs.solve(np.eye(3), np.zeros(3), np.eye(3), -np.ones(3), np.ones(3))


def test_label_mismatch_gives_unknown():
    rec = QPRecorder()
    s = RecordingSolver(DaqpSolver(), rec)
    P, q, A = 2 * np.eye(3), np.zeros(3), np.eye(3)
    s.setup(P, q, A, -np.ones(3), np.ones(3), np.ones((3, 3), bool), np.ones((3, 3), bool))
    s.solve(P, q, A, -np.ones(3), np.ones(3))
    rec.label_last(["safety", "tasks"], 1)
    assert rec.problems[0].level == "unknown"


@pytest.fixture(scope="module")
def recorded() -> QPRecorder:
    return bench.record_flights([bench.random_scenario(0, 1.5), bench.random_scenario(2, 1.5)])


def test_replay_reproduces_the_flight_answers(recorded):
    probs = recorded.problems
    assert len(probs) > 40
    levels = {p.level for p in probs}
    assert {"safety", "pilot"} <= levels
    assert any(name.startswith("tasks") for name in levels)  # "tasks" or "tasks:<k>"
    refs, _ = bench.reference_solutions(probs)
    backends, _ = bench.available_backends(["osqp", "daqp"])
    names = [b.name for b in backends]
    assert "osqp" in names
    # a wall-follow band tried as a constraint can be out of reach: the cascade then
    # re-poses it as an objective, so such recorded QPs are infeasible by design
    feasible = np.array([r is not None for r in refs])
    assert feasible.sum() > 40
    for b in backends:
        res = bench.replay(b, probs, recorded.structures, refs, repeats=1)
        row = bench.summarise(res, probs, refs)
        if b.name == "daqp":  # exact: every feasible QP solved
            assert res.ok[feasible].all()
            assert row["failures"] == 0
        else:  # OSQP (eps 1e-5) misses some of the tightly frozen multi-level task QPs
            # (16 of 131 on this recording, all at task levels 1-2)
            assert row["failures"] <= 0.2 * feasible.sum(), row
        ok = res.ok & feasible
        assert np.nanmax(res.error[ok]) < 1e-3, b.name  # OSQP eps 1e-5; DAQP exact
        assert np.all(res.latency_us > 0)
        assert row["bad_answers"] == 0
        assert row["median_us"] <= row["p99_us"]
    # the flight's own answers (OSQP) agree with the reference too
    # (where the flight's OSQP failed, the filter fell back and x is no answer)
    flown = [
        bench.velocity_error(p, p.x, r)
        for p, r in zip(probs, refs, strict=True)
        if r is not None and p.ok
    ]
    assert max(flown) < 1e-3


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
    refs, _ = bench.reference_solutions(rec.problems)
    assert refs[0] is not None and np.allclose(refs[0], 0.0, atol=1e-9)
    assert refs[1] is None
    assert bench._violation(rec.problems[1], np.array([1.5, 0.0, 0.0])) == pytest.approx(0.5)


def test_velocity_error_on_tasks_level_ignores_the_null_space(recorded):
    p = next(p for p in recorded.problems if p.level.startswith("tasks"))
    ref = p.x.copy()
    Pv = 0.5 * p.P[:3, :3]
    w, V = np.linalg.eigh(Pv)
    moved = ref.copy()
    moved[:3] += 0.3 * V[:, 0]  # along the weakest (null-space) direction
    assert w[0] < 1e-5
    assert bench.velocity_error(p, moved, ref) < 1e-3
    moved = ref.copy()
    moved[:3] += 0.3 * V[:, -1]  # along the task direction
    assert bench.velocity_error(p, moved, ref) == pytest.approx(0.3 * math.sqrt(w[-1]), rel=1e-6)


def test_benchmark_main_prints_table_and_writes_json(tmp_path, capsys):
    nb = tmp_path / "nb.json"
    code = bench.main(
        ["--quick", "--random", "1", "--repeats", "1", "--out", str(tmp_path),
         "--demos", "filter-valve", "--backends", "osqp", "daqp", "no-such", "--no-plot",
         "--save-notebook-data", str(nb)]
    )  # fmt: skip
    assert code == 0
    out = capsys.readouterr().out
    assert "| backend | QPs | median µs |" in out and "| osqp |" in out
    assert "skipped: no-such: requested but not available here" in out
    data = json.loads(nb.read_text())
    assert data == json.loads((tmp_path / "solvers.json").read_text())
    assert {r["backend"] for r in data["rows"]} <= {"osqp", "daqp"}
    assert data["n_problems"] > 0 and len(data["rows"][0]["quantiles_us"]) == 101
    assert data["demos"] == ["filter-valve"] and data["flights"] == ["filter-valve", "random-0"]


def test_benchmark_rejects_bad_arguments():
    with pytest.raises(SystemExit):
        bench.main(["--repeats", "0"])


def test_record_flights_needs_a_safety_filter():
    from safefly.errors import ScenarioError
    from safefly.scenarios import load_scenario

    with pytest.raises(ScenarioError, match=r"pid-step.*no safety filter"):
        bench.record_flights([load_scenario("pid-step")], duration=0.1)


def test_instrument_finds_the_filters_of_the_registry_controllers():
    from safefly.algorithms import make_controller
    from safefly.scenarios import load_scenario
    from safefly.solvers.recording import LabellingFilter

    ctrl = make_controller("safefly", load_scenario("filter-valve"))
    assert bench.instrument(ctrl, QPRecorder()) == 1
    assert isinstance(ctrl.filter, LabellingFilter)
    hybrid = make_controller("safefly", load_scenario("hybrid-headon"))
    assert bench.instrument(hybrid, QPRecorder()) >= 1


def test_replay_subsamples_a_backend_too_slow_for_the_budget(recorded):
    probs = recorded.problems
    refs, _ = bench.reference_solutions(probs)
    (osqp,), _ = bench.available_backends(["osqp"])
    res = bench.replay(osqp, probs, recorded.structures, refs, repeats=1, budget_s=1e-4)
    assert res.stride > 1
    assert res.measured.sum() == len(range(0, len(probs), res.stride))
    assert np.isnan(res.latency_us[~res.measured]).all()
    row = bench.summarise(res, probs, refs)
    assert row["n"] == res.measured.sum() and row["stride"] == res.stride
    assert np.isfinite(row["median_us"]) and row["failures"] == 0
    assert "*" in bench.markdown_table([row])


def test_default_dependencies_only_skip_optional_backends(monkeypatch, recorded):
    """Without the solvers extra: daqp and the qpsolvers backends other than osqp are
    reported missing, and the reference falls back to tight OSQP."""
    import qpsolvers

    import safefly.solvers.daqp_backend as daqp_backend

    def no_daqp(self, primal_tol=1e-8):
        raise bench.SolverError("backend 'daqp' is not installed (pip install daqp)")

    monkeypatch.setattr(qpsolvers, "available_solvers", ["osqp"])
    monkeypatch.setattr(daqp_backend.DaqpSolver, "__init__", no_daqp)
    backends, missing = bench.available_backends()
    names = {b.name for b in backends}
    assert {"osqp", "osqp-cold", "qpsolvers:osqp"} <= names
    assert "daqp" not in names and "qpsolvers:quadprog" not in names
    assert any(m.startswith("daqp native: not installed") for m in missing)
    assert any("quadprog not installed (pip install 'safefly[solvers]')" in m for m in missing)
    probs = recorded.problems[:30]
    refs, method = bench.reference_solutions(probs)
    assert method.startswith("OSQP eps 1e-10")
    assert all(r is not None for r in refs)
    for p, r in zip(probs, refs, strict=True):
        assert bench._violation(p, r) <= 1e-6
        assert bench.velocity_error(p, p.x, r) < 1e-3
