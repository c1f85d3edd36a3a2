"""Seeded randomised closed-loop sweep: random start, stick direction and obstacle.

Each flight: the drone hovers at a random point, the pilot holds full stick (3 m/s) in
a random horizontal direction (with a random climb) and a random unknown obstacle
(valve, wire or box) is placed near the path. Radar ``range`` or ``targets`` with
Gaussian range noise σ = 0.02 m. Asserted: no collision, and the clearance never
drops below ``d_safe − NOISE_TOL``. ``benchmarks/closed_loop_sweep.py`` flies more.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from safefly.scenarios.checks import reaches_into
from safefly.scenarios.loader import parse_scenario
from safefly.sim.loop import simulate
from safefly.world import Box, Cylinder, Segment

D_SAFE = 1.0
NOISE_STD = 0.02
"""Radar range noise σ [m]."""
NOISE_TOL = 0.10
"""Allowed dip below d_safe with that noise [m]."""


def random_scenario(seed: int, duration: float = 7.0, noise_std: float = NOISE_STD) -> Any:
    """One random stick-push scenario (see module doc); deterministic in ``seed``."""
    rng = np.random.default_rng(seed)
    start = np.array([rng.uniform(4, 16), rng.uniform(4, 16), rng.uniform(6, 14)])
    heading = rng.uniform(-np.pi, np.pi)
    u = np.array([np.cos(heading), np.sin(heading), 0.0])
    v = 3.0 * u + np.array([0.0, 0.0, rng.uniform(-0.5, 0.5)])
    ahead = start + u * rng.uniform(4.0, 7.0)
    side = np.array([-u[1], u[0], 0.0]) * rng.uniform(-1.0, 1.0)
    c = ahead + side
    kind = ("cylinder", "segment", "box")[seed % 3]
    if kind == "cylinder":
        obstacle = {"type": "cylinder", "center": [c[0], c[1]], "radius": rng.uniform(0.2, 1.0)}
        obstacle["z"] = [0.0, 20.0]
    elif kind == "segment":
        obstacle = {"type": "segment", "a": [c[0], c[1], 0.0], "b": [c[0], c[1], 20.0]}
        obstacle["radius"] = 0.0025
    else:
        h = rng.uniform(0.3, 1.0)
        obstacle = {
            "type": "box",
            "min": [c[0] - h, c[1] - h, 0.0],
            "max": [c[0] + h, c[1] + h, 20.0],
        }
    obstacle["known"] = False
    # An obstacle drawn beyond a wall cannot be reached (the wall is nearer from inside):
    # leave it out, as the scenario loader rejects obstacles entirely outside the tank.
    inside = reaches_into(_primitive(obstacle), np.full(3, 20.0))
    data = {
        "name": f"random-{seed}",
        "duration": duration,
        "algorithm": "safefly",
        "tank": {"size": [20.0, 20.0, 20.0]},
        "obstacles": [obstacle] if inside else [],
        "drone": {"start": start.tolist(), "yaw": float(np.degrees(heading))},
        "radar": {
            "mode": ("range", "targets")[seed % 2],
            "up_down": True,
            "noise_std": noise_std,
            "seed": seed,
        },
        "filter": {"d_safe": D_SAFE},
        "pilot": {"commands": [{"t": 0.0, "v": v.tolist()}]},
    }
    return parse_scenario(data, f"random-{seed}")


def _primitive(o: dict) -> Any:
    if o["type"] == "cylinder":
        return Cylinder(o["center"], o["radius"], o["z"])
    if o["type"] == "segment":
        return Segment(o["a"], o["b"], o["radius"])
    return Box(o["min"], o["max"])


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
