"""Cascade priorities: level 2 never degrades level 1; level 3 only uses level 2's null space."""

from __future__ import annotations

import numpy as np
import pytest

from safefly.errors import ConfigError
from safefly.hqp import Cascade
from safefly.solvers import make_solver
from safefly.tasks import TaskRow

INF3 = np.full(3, np.inf)


def cascade(backend="daqp", m_hard=4, max_tasks=2):
    freeze = 1e-7 if backend == "daqp" else 5e-5
    return Cascade(make_solver(backend), m_hard, max_tasks, np.ones(3), 1e3, freeze)


def set_rows(c, A, ub):
    c.hard_A[:] = A
    return np.full(len(ub), -np.inf), np.asarray(ub, float)


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_single_level_is_projection_onto_hard_rows(backend):
    c = cascade(backend)
    lb, ub = set_rows(c, np.vstack([[1.0, 0, 0], np.eye(3)]), [1.0, 3, 3, 3])
    r = c.solve(lb, ub, -INF3, INF3, np.array([2.0, 1.0, 0.0]), np.zeros(3), 0.0)
    assert r.ok and len(r.levels) == 1
    np.testing.assert_allclose(r.v, [1.0, 1.0, 0.0], atol=1e-4)


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_task_never_degrades_safety_and_pilot_uses_null_space(backend):
    c = cascade(backend)
    # hard: v_x <= 0.5; task asks v_x = 2 (conflicts) and pilot asks (0, 1, 1)
    lb, ub = set_rows(c, np.vstack([[1.0, 0, 0], np.eye(3)]), [0.5, 3, 3, 3])
    task = TaskRow("t", np.array([1.0, 0, 0]), 2.0)
    r = c.solve(lb, ub, -INF3, INF3, np.array([0.0, 1.0, 1.0]), np.zeros(3), 0.0, [task])
    assert [lv.name for lv in r.levels] == ["safety", "tasks", "pilot"]
    assert r.v[0] <= 0.5 + 1e-4  # safety kept
    assert r.v[0] == pytest.approx(0.5, abs=1e-4)  # task as close as safety allows
    np.testing.assert_allclose(r.v[1:], [1.0, 1.0], atol=1e-4)  # pilot in the null space


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_pilot_cannot_undo_task(backend):
    c = cascade(backend)
    lb, ub = set_rows(c, np.vstack([[0, 0, 1.0], np.eye(3)]), [np.inf, 3, 3, 3])
    n = np.array([0.0, -1.0, 0.0])
    task = TaskRow("wall", n, 0.4)  # approach the wall at 0.4 m/s
    r = c.solve(lb, ub, -INF3, INF3, np.array([1.5, 2.0, 0.0]), np.zeros(3), 0.0, [task])
    assert n @ r.v == pytest.approx(0.4, abs=1e-4)
    assert r.v[0] == pytest.approx(1.5, abs=1e-4)


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_soft_rows_slack_is_frozen_for_lower_levels(backend):
    c = cascade(backend)
    lb, ub = set_rows(c, np.vstack([[1.0, 0, 0], np.eye(3)]), [0.0, 3, 3, 3])
    # soft: v_x >= 1 conflicts with hard v_x <= 0 -> slack 1 on x
    soft_lb, soft_ub = np.array([1.0, -1, -1]), np.array([2.0, 1, 1])
    task = TaskRow("t", np.array([0.0, 1, 0]), 3.0)
    r = c.solve(lb, ub, soft_lb, soft_ub, np.zeros(3), np.zeros(3), 0.0, [task])
    assert r.slack[0] == pytest.approx(-1.0, abs=1e-3)
    assert r.v[0] <= 1e-4
    # the task (level 2) may not buy its wish by growing the level-1 slack on y
    assert r.v[1] == pytest.approx(1.0, abs=1e-3)


def test_too_many_tasks():
    c = cascade()
    lb, ub = set_rows(c, np.vstack([[1.0, 0, 0], np.eye(3)]), [1.0, 3, 3, 3])
    tasks = [TaskRow("t", np.array([1.0, 0, 0]), 0.0)] * 3
    with pytest.raises(ConfigError, match="task slots"):
        c.solve(lb, ub, -INF3, INF3, np.zeros(3), np.zeros(3), 0.0, tasks)


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_band_level_ranks_above_lower_equality_and_pilot(backend):
    """Level 0 band 0.2 ≤ v_y ≤ 0.5, level 1 asks v_y = 1 (outside), pilot asks v_y = -1."""
    c_tasks = cascade(backend, max_tasks=3)
    lb, ub = set_rows(c_tasks, np.vstack([[1.0, 0, 0], np.eye(3)]), [1.0, 3, 3, 3])
    ey = np.array([0.0, 1.0, 0.0])
    band = TaskRow("band", ey, 0.2, level=0, lower=0.2, upper=0.5)
    eq = TaskRow("exact", ey, 1.0, level=1)
    progress = TaskRow("progress", np.array([1.0, 0, 0]), 2.0, level=1)
    pilot = np.array([0.0, -1.0, 0.7])
    r = c_tasks.solve(lb, ub, -INF3, INF3, pilot, np.zeros(3), 0.0, [band, eq, progress])
    assert [lv.name for lv in r.levels] == ["safety", "tasks:0", "tasks:1", "pilot"]
    assert r.v[1] == pytest.approx(0.5, abs=1e-4)  # the band's edge nearest level 1's wish
    assert r.v[0] == pytest.approx(1.0, abs=1e-4)  # progress as far as safety allows
    assert r.v[2] == pytest.approx(0.7, abs=1e-4)  # the pilot gets the free direction only


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_band_out_of_reach_becomes_an_objective(backend):
    """Safety caps v_y ≤ 0.1; a band asking v_y ≥ 0.4 is pursued as closely as possible."""
    c_tasks = cascade(backend, max_tasks=3)
    lb, ub = set_rows(c_tasks, np.vstack([[0, 1.0, 0], np.eye(3)]), [0.1, 3, 3, 3])
    band = TaskRow("band", np.array([0.0, 1.0, 0.0]), 0.4, level=0, lower=0.4, upper=0.8)
    r = c_tasks.solve(lb, ub, -INF3, INF3, np.array([0.5, -2.0, 0.0]), np.zeros(3), 0.0, [band])
    assert r.ok
    assert r.v[1] == pytest.approx(0.1, abs=1e-4)  # safety wins, the band gets its nearest
    assert r.v[0] == pytest.approx(0.5, abs=1e-4)  # and the pilot keeps the rest


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_over_soft_row_outranks_the_reachable_rows_never_the_hard_ones(backend):
    # a pitched braking facet: stop approaching along u (forward and a little down);
    # the reachable rows (v_y ≥ 1.5) want to keep flying, so level 1 climbs to keep speed
    c = cascade(backend)
    u_facet = np.array([0.0, 0.9, -0.436])
    lb, ub = set_rows(c, np.vstack([u_facet, np.eye(3)]), [0.0, 3, 3, 3])
    soft_lb, soft_ub = np.array([-0.5, 1.5, -0.5]), np.array([0.5, 2.5, 0.5])
    pilot = np.array([0.0, 2.0, 0.0])
    hold = TaskRow("hold", np.array([0.0, 0, 1]), 0.0)
    plain = c.solve(lb, ub, soft_lb, soft_ub, pilot, np.zeros(3), 0.0, [hold])
    assert plain.v[2] > 0.05  # frozen slack: the hold cannot undo the climb
    strong = c.solve(
        lb,
        ub,
        soft_lb,
        soft_ub,
        pilot,
        np.zeros(3),
        0.0,
        [TaskRow("hold", hold.J, 0.0, over_soft=True)],
    )
    assert "tasks:soft" in [lv.name for lv in strong.levels]
    assert abs(strong.v[2]) < 1e-3
    assert u_facet @ strong.v <= 1e-4  # still safe


def test_task_met_by_level_one_skips_the_lower_levels():
    c = cascade()
    lb, ub = set_rows(c, np.vstack([[1.0, 0, 0], np.eye(3)]), [1.0, 3, 3, 3])
    met = TaskRow("z", np.array([0.0, 0, 1]), 0.0)  # the pilot asks v_z = 0 anyway
    r = c.solve(lb, ub, -INF3, INF3, np.array([2.0, 1.0, 0.0]), np.zeros(3), 0.0, [met])
    assert [lv.name for lv in r.levels] == ["safety"]
    np.testing.assert_allclose(r.v, [1.0, 1.0, 0.0], atol=1e-4)
    unmet = TaskRow("z", np.array([0.0, 0, 1]), 0.5)
    r2 = c.solve(lb, ub, -INF3, INF3, np.array([2.0, 1.0, 0.0]), np.zeros(3), 0.0, [unmet])
    assert [lv.name for lv in r2.levels] == ["safety", "tasks", "pilot"]
    assert r2.v[2] == pytest.approx(0.5, abs=1e-3)


@pytest.mark.parametrize("backend", ["daqp", "osqp"])
def test_levels_met_by_the_answer_above_are_frozen_without_a_qp(backend):
    """Pilot (2, 0.3, 0.4) under v_x ≤ 1: level 1's answer (1, 0.3, 0.4) is inside the band
    0.2 ≤ v_y ≤ 0.5 (level 0) and meets v_y = 0.3 (level 2), not v_x = 0.5 (level 1)."""
    c = cascade(backend, max_tasks=3)
    lb, ub = set_rows(c, np.vstack([[1.0, 0, 0], np.eye(3)]), [1.0, 3, 3, 3])
    ex, ey = np.array([1.0, 0, 0]), np.array([0.0, 1.0, 0.0])
    band = TaskRow("band", ey, 0.2, level=0, lower=0.2, upper=0.5)
    slow = TaskRow("slow", ex, 0.5, level=1)
    side = TaskRow("side", ey, 0.3, level=2)
    pilot = np.array([2.0, 0.3, 0.4])
    r = c.solve(lb, ub, -INF3, INF3, pilot, np.zeros(3), 0.0, [band, slow, side])
    assert [lv.name for lv in r.levels] == ["safety", "tasks:1", "pilot"]
    np.testing.assert_allclose(r.v, [0.5, 0.3, 0.4], atol=1e-4)
    # every level met: the pilot level would return level 1's answer again
    capped = TaskRow("capped", ex, 1.0, level=1)
    r = c.solve(lb, ub, -INF3, INF3, pilot, np.zeros(3), 0.0, [band, capped, side])
    assert [lv.name for lv in r.levels] == ["safety"]
    np.testing.assert_allclose(r.v, [1.0, 0.3, 0.4], atol=1e-4)
    # the frozen band still binds the levels below: v_y = 0.9 is out of reach
    far = TaskRow("far", ey, 0.9, level=2)
    r = c.solve(lb, ub, -INF3, INF3, pilot, np.zeros(3), 0.0, [band, capped, far])
    assert [lv.name for lv in r.levels] == ["safety", "tasks:2", "pilot"]
    assert r.v[1] == pytest.approx(0.5, abs=1e-4)


def test_iterative_backend_gets_wider_freeze_and_proximal_task_levels():
    from safefly.hqp.cascade import FREEZE_FACTOR, PROX_STEPS

    assert cascade("daqp").freeze_tol == 1e-7
    c = Cascade(make_solver("osqp", 1e-5), 4, 2, np.ones(3), 1e3)
    assert c.freeze_tol == pytest.approx(FREEZE_FACTOR * 1e-5)
    calls = []

    class Counting:
        """OSQP that counts the QPs of each announced level."""

        def __init__(self):
            self.inner = make_solver("osqp", 1e-5)
            self.name, self.tolerance, self.level = "counting", 1e-5, ""

        def note_level(self, name):
            self.level = name

        def setup(self, *args):
            self.inner.setup(*args)

        def solve(self, *args):
            calls.append(self.level)
            return self.inner.solve(*args)

    c = Cascade(Counting(), 4, 2, np.ones(3), 1e3)
    lb, ub = set_rows(c, np.vstack([[1.0, 0, 0], np.eye(3)]), [0.5, 3, 3, 3])
    task = TaskRow("t", np.array([1.0, 0, 0]), 2.0)
    r = c.solve(lb, ub, -INF3, INF3, np.array([0.0, 1.0, 1.0]), np.zeros(3), 0.0, [task])
    assert [lv.name for lv in r.levels] == ["safety", "tasks", "pilot"]
    assert calls[0] == "safety" and calls[-1] == "pilot"
    assert 2 <= calls.count("tasks") <= PROX_STEPS  # proximal steps, one level
    # certified answers: exact, up to the frozen band the pilot level may use
    assert r.v[0] == pytest.approx(0.5, abs=c.freeze_tol + 1e-9)
    np.testing.assert_allclose(r.v[1:], [1.0, 1.0], atol=1e-6)
