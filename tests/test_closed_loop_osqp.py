"""The demonstrations fly the same with ``[filter] backend = "osqp"`` as with DAQP.

OSQP poses the cascade's task levels as proximal steps and certifies its answers by
polishing (docs/solvers.md); the flights must then agree with the exact backend's to
well below the radar's resolution. The default run flies a push and a multi-level
wall-follow (shortened); ``-m slow`` flies every ``filter-*`` demonstration whole, the
older demonstrations and a hybrid mission.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safefly.scenarios import load_scenario, scenario_names, simulate
from safefly.sim.metrics import metrics

#: Largest distance between the two flights' positions at the same time [m] (measured:
#: up to 2.1 cm, on valve-push and filter-wallfollow-lane).
POSITION_TOL = 0.03
#: Largest difference of the minimum clearance [m].
CLEARANCE_TOL = 0.005
#: Scenes that are mirror-symmetric about the vertical plane ``x = value`` through the
#: start: their two mirror-image flights are the same behaviour. When the stick of
#: ``filter-wall`` reverses at 9 s the drone turns to face its new direction of travel, a
#: half turn either way: clockwise with DAQP, anticlockwise with OSQP (the flights are
#: 3e-5 m apart before 9 s; at the end the OSQP flight is 0.34 m from the DAQP flight and
#: 5 mm from its mirror image).
MIRROR_X = {"filter-wall": 10.0}

FAST = [("filter-valve", None), ("filter-wallfollow", 8.0)]
SLOW = [
    (name, None)
    for name in [n for n in scenario_names() if n.startswith("filter-")]
    + ["valve-push", "wall-follow"]
    if name != "filter-valve"
]


def _fly(name: str, backend: str, duration: float | None) -> tuple[object, dict]:
    sc = load_scenario(name)
    sc = dataclasses.replace(sc, filter={**sc.filter, "backend": backend})
    log = simulate(sc, duration=duration)
    return log, metrics(log, sc)


def _same_flight(name: str, duration: float | None, position_tol: float = POSITION_TOL) -> None:
    log_d, m_d = _fly(name, "daqp", duration)
    log_o, m_o = _fly(name, "osqp", duration)
    assert m_o["collided"] == m_d["collided"] is False
    assert abs(m_o["min_clearance"] - m_d["min_clearance"]) <= CLEARANCE_TOL, name
    assert abs(m_o["d_safe_violation"] - m_d["d_safe_violation"]) <= CLEARANCE_TOL, name
    assert len(log_o.t) == len(log_d.t)
    pos_o, pos_d = np.asarray(log_o.position), np.asarray(log_d.position)
    gap = np.abs(pos_o - pos_d).max()
    if name in MIRROR_X:
        mirrored = pos_d.copy()
        mirrored[:, 0] = 2.0 * MIRROR_X[name] - mirrored[:, 0]
        gap = min(gap, np.abs(pos_o - mirrored).max())
    assert gap <= position_tol, f"{name}: flights {gap:.4f} m apart"
    status_o, status_d = list(log_o.status), list(log_d.status)
    same = np.mean([a == b for a, b in zip(status_o, status_d, strict=True)])
    assert same >= 0.99, f"{name}: filter status differs on {1 - same:.1%} of the ticks"


@pytest.mark.parametrize(("name", "duration"), FAST)
def test_osqp_flies_like_daqp(name: str, duration: float | None) -> None:
    _same_flight(name, duration)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "duration"), SLOW)
def test_osqp_flies_like_daqp_every_demonstration(name: str, duration: float | None) -> None:
    _same_flight(name, duration)


@pytest.mark.slow
def test_osqp_flies_a_hybrid_mission_like_daqp() -> None:
    """The hybrid's radar filter on OSQP (its global layer keeps its own backend)."""
    _same_flight("hybrid-headon", None, position_tol=0.05)
