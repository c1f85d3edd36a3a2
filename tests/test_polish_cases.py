"""The certified polish on the QPs OSQP native once failed (docs/solvers.md), and its
exact fallback, the dual active-set method, on random and infeasible QPs.

``tests/data/osqp_polish_cases.json`` holds QPs recorded by ``benchmarks/solvers.py``
(rows inactive at the optimum removed, which keeps the optimum) with the OSQP iterate
``(x, y)`` that reached the polish in the warm-started replay, and the exact reference
(quadprog). A cold start of OSQP solves the feasible ones; the warm-started sequence
ended ADMM where the polish's active-set guess could not be certified.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from safefly.solvers import DaqpSolver, OsqpSolver
from safefly.solvers import polish as polish_module
from safefly.solvers.polish import dual_active_set, polish

CASES = json.loads((Path(__file__).parent / "data" / "osqp_polish_cases.json").read_text())["cases"]
FEASIBLE = [c for c in CASES if c["feasible"]]
INFEASIBLE = [c for c in CASES if not c["feasible"]]


def qp_of(case):
    """``(P, q, A, l, u)`` of a stored case."""
    return tuple(np.array(case[k], dtype=float) for k in ("P", "q", "A", "l", "u"))


def solved_by(solver, qp):
    """``solver`` set up on ``qp`` (dense patterns) and its answer."""
    P, q, A, l, u = qp  # noqa: E741
    solver.setup(P, q, A, l, u, np.ones(P.shape, bool), np.ones(A.shape, bool))
    return solver.solve(P, q, A, l, u)


@pytest.mark.parametrize("case", FEASIBLE, ids=[c["why"].split(",")[0] for c in FEASIBLE])
def test_formerly_failing_qp_is_solved_to_the_reference(case):
    qp = qp_of(case)
    x, y = np.array(case["x"]), np.array(case["y"])
    ref = np.array(case["reference"])
    exact = solved_by(DaqpSolver(), qp)
    assert exact.ok
    np.testing.assert_allclose(exact.x, ref, atol=1e-9)
    # the active rows guessed from OSQP's iterate certify nothing (where it failed) ...
    assert polish_module._certified_guess(qp, *polish_module._guess(qp, x, y)[:3]) is None
    # ... the polish's exact fallback does
    got = polish(*qp, x, y)
    assert got is not None
    np.testing.assert_allclose(got, ref, atol=1e-6)
    assert float(np.abs(got - ref).max()) < 1e-9
    # and OSQP native answers the QP with the reference
    sol = solved_by(OsqpSolver(), qp)
    assert sol.ok
    np.testing.assert_allclose(sol.x, ref, atol=1e-6)


@pytest.mark.parametrize("case", INFEASIBLE, ids=[c["why"].split(" (")[0] for c in INFEASIBLE])
def test_infeasible_recorded_qp_is_still_reported_failed(case):
    qp = qp_of(case)
    x, y = np.array(case["x"]), np.array(case["y"])
    assert not solved_by(DaqpSolver(), qp).ok
    assert polish(*qp, x, y) is None
    assert not solved_by(OsqpSolver(), qp).ok
    # the exact method from nothing claims no point (on the nearly dependent rows,
    # rounding loses the face before the multipliers prove them infeasible: given up)
    P, q, A, l, u = qp  # noqa: E741
    assert dual_active_set(P, q, *one_sided(A, l, u)) is None
    # the corner whose only feasible velocity is 0, closed by 1 mm/s (beyond OSQP's eps)
    P, q, A, l, u = qp_of(FEASIBLE[-1])  # noqa: E741
    shut = u.copy()
    shut[np.argmax(u < np.inf)] = -1e-3
    assert not solved_by(DaqpSolver(), (P, q, A, l, shut)).ok
    assert not solved_by(OsqpSolver(), (P, q, A, l, shut)).ok


def one_sided(A, l, u):  # noqa: E741
    """``N x <= b`` of ``l <= A x <= u``."""
    return np.vstack([A, -A]), np.concatenate([u, -l])


def test_dual_active_set_matches_daqp_on_random_and_degenerate_qps():
    rng = np.random.default_rng(3)
    for trial in range(40):
        n, m = 3 + trial % 4, 25
        L = rng.normal(size=(n, n))
        P = L @ L.T + 0.1 * np.eye(n)
        q = rng.normal(size=n) * 5
        A = rng.normal(size=(m, n))
        A[: m // 3] = A[0]  # repeated rows: a degenerate vertex
        u = rng.uniform(0.0, 1.0, m)
        u[: m // 3] = u[0]
        l = np.full(m, -np.inf)  # noqa: E741
        N, b = one_sided(A, l, u)
        start = rng.choice(2 * m, size=4, replace=False).tolist()  # any start, any signs
        found = dual_active_set(P, q, N, b, start)
        assert found is not None
        x, active = found
        assert np.all(N @ x - b <= 1e-8)
        ref = solved_by(DaqpSolver(), (P, q, A, l, u))
        assert ref.ok
        np.testing.assert_allclose(x, ref.x, atol=1e-8)
        assert len(active) <= n


def test_dual_active_set_reports_infeasible_rows_and_rejects_indefinite_cost():
    A = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    l, u = np.array([-np.inf, 1.0, -1.0]), np.array([-1.0, np.inf, 1.0])  # noqa: E741
    N, b = one_sided(A, l, u)
    assert dual_active_set(2 * np.eye(2), np.zeros(2), N, b) is None
    with pytest.raises(np.linalg.LinAlgError):
        dual_active_set(np.diag([1.0, 0.0]), np.zeros(2), N, b)
    # min |x - (2, 2)|² with x <= 1: two additions, so one step is not enough
    N1, b1 = np.eye(2), np.ones(2)
    assert dual_active_set(2 * np.eye(2), -4 * np.ones(2), N1, b1, max_iter=1) is None
    x, active = dual_active_set(2 * np.eye(2), -4 * np.ones(2), N1, b1, max_iter=2)
    np.testing.assert_allclose(x, 1.0)
    assert sorted(active) == [0, 1]
