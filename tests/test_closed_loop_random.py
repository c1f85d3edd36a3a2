"""Seeded randomised closed-loop sweep: random start, stick direction and obstacle.

Each flight is a :func:`~safefly.scenarios.random_push.random_scenario` (radar range
noise σ = 0.02 m). Asserted: no collision, and the clearance never
drops below ``d_safe − NOISE_TOL``. ``benchmarks/closed_loop_sweep.py`` flies more.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from safefly.scenarios import simulate
from safefly.scenarios.random_push import D_SAFE, random_scenario

NOISE_TOL = 0.10
"""Allowed dip below d_safe with that noise [m]."""


def _start_is_clear(sc: Any) -> bool:
    d = float(np.asarray(sc.world.distance(sc.start[None, :])).ravel()[0]) - 0.3
    return d > D_SAFE + 0.5


@pytest.mark.parametrize("seed", range(20))
def test_random_push_keeps_d_safe(seed: int) -> None:
    sc = random_scenario(seed)
    if not _start_is_clear(sc):
        pytest.skip("random start too close to the obstacle")
    log = simulate(sc)
    assert log.clearance.min() > 0.0  # no collision
    assert log.clearance.min() >= D_SAFE - NOISE_TOL, f"seed {seed}"
