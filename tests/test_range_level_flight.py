"""Level flight under a roof read by the up sensor (`range` mode), as docs/filter.md
quotes it: the up pyramid's rows cap the level speed, and on the thesis' y-step they bind
beside the side sector's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safefly import RadarScan, SafetyFilter
from safefly.scenarios import load_scenario
from safefly.sim import metrics


def _level_limit(rows, name: str, direction) -> float:
    """Largest speed along ``direction`` (3,) that the rows called ``name`` allow [m/s]."""
    a = np.asarray(direction, dtype=float)
    a /= np.linalg.norm(a)
    sel = np.array([n == name for n in rows.names])
    along = rows.A[sel] @ a
    ub = rows.ub[sel]
    return float(np.min(ub[along > 1e-9] / along[along > 1e-9]))


@pytest.mark.parametrize(
    ("direction", "quoted"), [((1, 0, 0), 0.79), ((0, 1, 0), 0.85), ((1, 1, 0), 0.60)]
)
def test_a_roof_read_2_m_above_caps_level_flight(direction, quoted):
    res = SafetyFilter().filter(np.zeros(3), RadarScan.from_ranges({"up": 2.0}))
    limit = _level_limit(res.rows, "braking:up", direction)
    assert round(limit, 2) == quoted
    # the level velocity at that limit meets every row, 1 cm/s more breaks one of the roof's
    a = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    assert res.rows.margin(limit * a).min() >= -1e-9
    assert res.rows.margin((limit + 0.01) * a).min() < 0.0


def test_the_y_step_without_the_memory_is_held_by_the_wall_sector_and_the_roof(fly_recording):
    sc = load_scenario("pid-step")
    sc = dataclasses.replace(
        sc, algorithm="safefly", filter={**sc.filter, "persistence": False}, duration=14.0
    )
    log, seen = fly_recording(sc)
    assert not metrics(log, sc)["collided"]
    t = np.array([ts for ts, _ in seen])
    wall = np.array(["braking:s2" in res.active for _, res in seen])
    roof = np.array(["braking:up" in res.active for _, res in seen])
    assert wall[(t >= 0.5) & (t <= 12.0)].mean() >= 0.95
    assert not roof[(t >= 1.0) & (t < 5.5)].any() and roof[(t >= 6.0) & (t <= 11.0)].all()
    speed = {round(ts, 2): float(np.linalg.norm(res.velocity)) for ts, res in seen}
    assert round(speed[1.0], 2) == 0.63 and round(speed[10.0], 1) == 1.0
    k10 = int(np.argmin(np.abs(log.t - 10.0)))
    assert round(float(log.position[k10, 0]), 1) == 2.6  # from the wall at x = 0
    assert round(20.0 - float(log.position[k10, 2]), 1) == 2.2  # below the roof
