"""The Table 6.1 benchmark's row machinery (``benchmarks/thesis_table.py``) on short rows."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

from safefly.errors import ScenarioError
from safefly.scenarios import load_scenario

_SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "thesis_table.py"


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("thesis_table_under_test", _SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses resolve their module through sys.modules
    spec.loader.exec_module(mod)
    return mod


tt = _load()


def _row(scenario: str, algorithm: str, thesis_s: float) -> object:
    return tt.Row("k-" + scenario, "M", "1", "Step", "c", thesis_s, scenario, algorithm)


def test_run_duration_is_max_of_scenario_and_four_thesis_times() -> None:
    assert tt.run_duration(_row("pid-step", "pid", 8.65), 12.0) == pytest.approx(34.6)
    assert tt.run_duration(_row("pid-step", "pid", 2.0), 12.0) == pytest.approx(12.0)
    square = next(r for r in tt.ROWS if r.key == "square")
    assert tt.run_duration(square, 400.0) == pytest.approx(880.2)


def test_with_radar_mode_replaces_only_the_mode() -> None:
    sc = load_scenario("pid-step")
    out = tt.with_radar_mode(sc, "targets")
    assert out.radar.mode == "targets" and sc.radar.mode == "range"
    assert out.radar.up_down == sc.radar.up_down
    assert out.radar.max_range == sc.radar.max_range
    assert out.world is sc.world and out.pilot is sc.pilot and out.d_safe == sc.d_safe
    assert (out.start == sc.start).all()
    with pytest.raises(ScenarioError, match="no radar"):
        tt.with_radar_mode(tt.dataclasses.replace(sc, radar=None), "targets")


def test_targets_scenario_flies_its_targets_column_once() -> None:
    thesis, safefly, targets, sensor, dur = tt.row_jobs(_row("thesis-vo-1", "vo", 9.1))
    assert sensor == "targets" and targets == safefly and dur == pytest.approx(36.4)
    assert thesis.algorithm == "vo" and safefly.algorithm == "safefly"
    thesis, safefly, targets, sensor, _ = tt.row_jobs(_row("pid-step", "pid", 1.0))
    assert sensor == "range+u/d" and targets != safefly
    assert targets.radar_mode == "targets" and safefly.radar_mode is None


def test_short_row_runs_and_safefly_keeps_d_safe() -> None:
    # pid-step (range radar, 12 s): three distinct runs.
    (res,) = tt.run_rows([_row("pid-step", "pid", 1.0)], jobs=1)
    assert res.duration == pytest.approx(12.0) and not res.targets_is_same_run
    for o in (res.thesis, res.safefly, res.targets):
        assert o.error == ""
        assert o.min_clearance > 0.0
    assert not res.safefly.violated and not res.targets.violated
    assert res.safefly.min_clearance >= load_scenario("pid-step").d_safe
    # The PID reaches the goal 16 m away; safefly with bearings does too (range: slower).
    assert res.thesis.time_s is not None
    assert res.targets.time_s is not None and res.targets.time_s < 12.0
    assert res.targets.path_m == pytest.approx(16.0, abs=0.5)

    text = tt.format_tables([res])
    lines = text.splitlines()
    main = lines[: lines.index("")]
    assert len(main) == 3  # header, separator, one row
    assert all(ln.startswith("|") and ln.endswith("|") for ln in main)
    assert {ln.count("|") for ln in main} == {12}  # 11 columns
    cells = [c.strip() for c in main[2].strip("|").split("|")]
    assert cells[5] == "`pid-step`" and cells[6] == "range+u/d" and cells[7] == "12"
    for cell in cells[8:]:
        t, clr, viol = (s.strip() for s in cell.split(" / "))
        assert t == "not reached" or float(t) > 0.0
        assert float(clr) > 0.0 and viol in ("no", "**yes**")
    assert cells[9].endswith("/ no") and cells[10].endswith("/ no")
    paths = [ln for ln in lines if ln.startswith("| `pid-step`")]
    assert len(paths) == 1 and paths[0].count("|") == 5


def test_cells_report_errors_stops_and_misses() -> None:
    miss = tt.Outcome(None, "goal", 1.5, False, 3.0, 0.1)
    stop = tt.Outcome(8.71, "stop", 2.0, False, 14.7, 0.1)
    bad = tt.Outcome(None, "", float("nan"), True, float("nan"), 0.0, "SolverError: boom")
    hit = tt.Outcome(9.0, "goal", 0.2, True, 16.0, 0.1)
    assert tt._cell(miss) == "not reached / 1.50 / no"
    assert tt._cell(stop) == "8.71 (stop) / 2.00 / no"
    assert tt._cell(bad).startswith("error: SolverError: boom")
    assert tt._cell(hit) == "9.00 / 0.20 / **yes**"
    res = tt.RowResult(_row("pid-step", "pid", 1.0), "range", 12.0, hit, stop, stop, True)
    text = tt.format_tables([res])
    assert text.count("same run") == 2  # main table and path table


@pytest.mark.parametrize(
    ("key", "column", "time_s", "clearance", "path"),
    [
        ("pid-wall", "same", 33.95, 2.67, 2.0),
        ("full", "same", 49.74, 1.70, 98.8),
        ("pid-none", "targets", 8.94, 1.70, 16.0),
        ("nsb-ta3", "same", 9.96, 1.70, 17.2),
        ("reactive-1", "same", 12.79, 2.97, 22.6),
        ("reactive-2", "same", 17.86, 3.84, 31.1),
        ("reactive-1", "targets", 9.09, 2.21, 18.0),
        ("reactive-2", "targets", 8.09, 1.62, 17.3),
        ("vo-1", "same", 9.09, 2.21, 18.0),
        ("vo-3", "same", 11.60, 1.61, 23.0),
        ("vo-4", "same", 11.32, 1.61, 22.8),
        pytest.param("square", "same", 33.73, 1.70, 64.1, marks=pytest.mark.slow),  # 15 s
    ],
)
def test_safefly_cells_the_readme_quotes(key, column, time_s, clearance, path) -> None:
    """README Table 6.1 and docs/hybrid.md, safefly's cells at the table's precision: the
    wall-override row (range radar, held back by the detection memory), the full
    inspection (its landing capped by the braking law), the y-step with bearings, the
    tuned NSB step, both reactive rows with the boolean radar and with bearings, and the
    VO rows (their true clearances: ``tests/test_hybrid_vo_rows.py``)."""
    row = next(r for r in tt.ROWS if r.key == key)
    _thesis, safefly, targets, _sensor, _dur = tt.row_jobs(row)
    out = tt.run_job(safefly if column == "same" else targets)
    assert out.error == "" and not out.violated
    assert out.time_s == pytest.approx(time_s, abs=0.005)
    assert round(out.min_clearance, 2) == clearance
    assert round(out.path_m, 1) == path
