"""QP backends: OSQP (updated, warm-started) against exact DAQP / quadprog on random QPs."""

from __future__ import annotations

import numpy as np
import pytest

from safefly.errors import SolverError
from safefly.solvers import DaqpSolver, OsqpSolver, QpsolversSolver, make_solver


def random_qp(rng, m=30):
    """Filter-like QP in v (3,): min |v - vp|^2 s.t. random half-planes containing 0 + a box."""
    vp = rng.uniform(-5, 5, 3)
    A = rng.normal(size=(m, 3))
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    ub = rng.uniform(0, 3, m)
    ub[rng.random(m) < 0.3] = np.inf
    A = np.vstack([A, np.eye(3)])
    lb = np.concatenate([np.full(m, -np.inf), np.full(3, -3.0)])
    ub = np.concatenate([ub, np.full(3, 3.0)])
    return 2 * np.eye(3), -2 * vp, A, lb, ub


def test_osqp_matches_exact_daqp_on_random_qps():
    rng = np.random.default_rng(0)
    P, q, A, lb, ub = random_qp(rng)
    osqp_s, daqp_s = OsqpSolver(eps=1e-5), DaqpSolver()
    pattern_P, pattern_A = np.ones((3, 3), bool), np.ones(A.shape, bool)
    osqp_s.setup(P, q, A, lb, ub, pattern_P, pattern_A)
    daqp_s.setup(P, q, A, lb, ub, pattern_P, pattern_A)
    worst = 0.0
    for _ in range(60):
        P, q, A, lb, ub = random_qp(rng)
        a, b = osqp_s.solve(P, q, A, lb, ub), daqp_s.solve(P, q, A, lb, ub)
        assert a.ok and b.ok
        assert np.all(A @ b.x <= ub + 1e-7)
        worst = max(worst, float(np.linalg.norm(a.x - b.x)))
    assert worst < 1e-3


@pytest.mark.parametrize("name", ["quadprog", "daqp", "proxqp", "clarabel"])
def test_qpsolvers_backends_agree_with_daqp(name):
    rng = np.random.default_rng(1)
    ref = DaqpSolver()
    s = make_solver(f"qpsolvers:{name}")
    P, q, A, lb, ub = random_qp(rng)
    ref.setup(P, q, A, lb, ub, np.ones((3, 3), bool), np.ones(A.shape, bool))
    s.setup(P, q, A, lb, ub, np.ones((3, 3), bool), np.ones(A.shape, bool))
    for _ in range(10):
        P, q, A, lb, ub = random_qp(rng)
        a, b = s.solve(P, q, A, lb, ub), ref.solve(P, q, A, lb, ub)
        assert a.ok
        assert np.linalg.norm(a.x - b.x) < 1e-4


def test_equality_rows_are_respected():
    for s in (OsqpSolver(), DaqpSolver(), QpsolversSolver("quadprog")):
        P, q = 2 * np.eye(2), np.array([-2.0, -2.0])
        A = np.array([[1.0, 1.0], [1.0, 0.0]])
        lb, ub = np.array([1.0, -np.inf]), np.array([1.0, np.inf])
        s.setup(P, q, A, lb, ub, np.ones((2, 2), bool), np.ones((2, 2), bool))
        sol = s.solve(P, q, A, lb, ub)
        assert sol.ok
        np.testing.assert_allclose(sol.x, [0.5, 0.5], atol=1e-4)


@pytest.mark.parametrize("backend", ["osqp", "daqp"])
def test_infeasible_problem_is_reported_not_used(backend):
    s = make_solver(backend)
    P, q = 2 * np.eye(1), np.zeros(1)
    A = np.array([[1.0], [1.0]])
    lb, ub = np.array([1.0, -np.inf]), np.array([np.inf, -1.0])
    s.setup(P, q, A, lb, ub, np.ones((1, 1), bool), np.ones((2, 1), bool))
    sol = s.solve(P, q, A, lb, ub)
    assert not sol.ok


def test_osqp_keeps_pattern_with_zero_entries_updated_later():
    s = OsqpSolver()
    P = 2 * np.eye(2)
    A0 = np.array([[0.0, 0.0]])  # zero at set-up, nonzero later
    s.setup(
        P,
        np.zeros(2),
        A0,
        np.array([-np.inf]),
        np.array([np.inf]),
        np.ones((2, 2), bool),
        np.ones((1, 2), bool),
    )
    sol = s.solve(
        P, np.array([-4.0, 0.0]), np.array([[1.0, 0.0]]), np.array([-np.inf]), np.array([1.0])
    )
    assert sol.ok
    np.testing.assert_allclose(sol.x, [1.0, 0.0], atol=1e-4)


@pytest.mark.parametrize("bad", ["gurobi-nope", "", "qpsolvers:", "qpsolvers:nonexistent"])
def test_unknown_backend_raises_naming_it(bad):
    with pytest.raises(SolverError) as err:
        make_solver(bad)
    assert repr(bad.split(":")[-1])[1:-1] in str(err.value)


def degenerate_corner():
    """A braking-facet pair (a, b, ±c) per sensor, two sensors: the pilot pushes into the
    corner, whose vertex at v_z = 0 has four active rows in three variables."""
    rows = []
    for a, b in ((0.2968, 0.9077), (0.9077, 0.2967)):
        for c in (0.2968, -0.2968):
            rows.append([a, b, c])
    A = np.vstack([np.array(rows), np.eye(3)])
    ub = np.concatenate([np.full(4, 0.0209), np.full(3, 3.0)])
    lb = np.concatenate([np.full(4, -np.inf), np.full(3, -3.0)])
    return 2.1 * np.eye(3), -np.array([4.24, 4.24, 0.0]), A, lb, ub


def test_polish_certifies_a_degenerate_vertex_exactly():
    from safefly.solvers.polish import polish

    P, q, A, lb, ub = degenerate_corner()
    exact = DaqpSolver()
    exact.setup(P, q, A, lb, ub, np.ones((3, 3), bool), np.ones(A.shape, bool))
    ref = exact.solve(P, q, A, lb, ub)
    assert ref.ok
    for certify in (True, False):
        s = OsqpSolver(certify=certify)
        s.setup(P, q, A, lb, ub, np.ones((3, 3), bool), np.ones(A.shape, bool))
        sol = s.solve(P, q, A, lb, ub)
        assert sol.ok
        if certify:  # exact to rounding, not to OSQP's eps
            np.testing.assert_allclose(sol.x, ref.x, atol=1e-9)
    # a rough guess with a wrong multiplier still polishes to the optimum
    x = ref.x + 5e-5
    y = np.array([1.0, 1.0, 1.0, 1.0, 0.5, 0.0, 0.0])
    np.testing.assert_allclose(polish(P, q, A, lb, ub, x, y), ref.x, atol=1e-9)


def test_polish_returns_only_certified_optima():
    from safefly.solvers.polish import polish

    P, q, A, lb, ub = degenerate_corner()
    far = np.array([1.0, -1.0, 0.5])  # nowhere near the optimum: what it returns is it
    got = polish(P, q, A, lb, ub, far, np.zeros(7))
    exact = DaqpSolver()
    exact.setup(P, q, A, lb, ub, np.ones((3, 3), bool), np.ones(A.shape, bool))
    assert got is None or np.allclose(got, exact.solve(P, q, A, lb, ub).x, atol=1e-9)
    # infeasible rows: v_x <= -1 and v_x >= 1
    A2, lo2, hi2 = (
        np.array([[1.0, 0, 0], [1.0, 0, 0]]),
        np.array([-np.inf, 1.0]),
        np.array([-1.0, np.inf]),
    )
    assert (
        polish(2 * np.eye(3), np.zeros(3), A2, lo2, hi2, np.zeros(3), np.array([1.0, -1.0])) is None
    )
    # not strictly convex (an LP): no exception, no answer claimed
    P0 = np.zeros((3, 3))
    got = polish(P0, np.ones(3), np.eye(3), -np.ones(3), np.ones(3), -np.ones(3) * 0.9, -np.ones(3))
    assert got is None or np.allclose(got, -1.0)


def test_osqp_declares_its_tolerance_and_daqp_is_exact():
    assert OsqpSolver(eps=2e-5).tolerance == 2e-5
    assert DaqpSolver().tolerance == 0.0
