"""Seeded random stick-push scenarios: random start, stick direction and unknown obstacle.

The drone hovers at a random point, the pilot holds full stick (3 m/s) in a random
horizontal direction (with a random climb) and a random unknown obstacle (valve, wire
or box, by ``seed % 3``) is placed near the path. Radar ``range`` or ``targets`` (by
``seed % 2``) with Gaussian range noise. The test suite and
``benchmarks/closed_loop_sweep.py`` fly them.
"""

from __future__ import annotations

import numpy as np

from safefly.scenarios.checks import obstacle_primitive, reaches_into
from safefly.scenarios.loader import parse_scenario
from safefly.scenarios.model import Scenario

D_SAFE = 1.0
"""Clearance the random scenarios ask the filter to keep [m]."""
NOISE_STD = 0.02
"""Default radar range noise σ [m]."""


def random_scenario(seed: int, duration: float = 7.0, noise_std: float = NOISE_STD) -> Scenario:
    """One random stick-push scenario (see the module doc); deterministic in ``seed``.

    Parameters
    ----------
    seed : int
        Seeds the draws, the obstacle kind and the radar mode and noise.
    duration : float
        Simulated time [s].
    noise_std : float
        Radar range noise σ [m].
    """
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
    inside = reaches_into(obstacle_primitive(obstacle), np.full(3, 20.0))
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
