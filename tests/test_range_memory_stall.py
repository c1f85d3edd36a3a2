"""The stall the README's known limits quote: range readings' patch samples in free
space, kept by the detection memory and out of every view, brake the drone as blind
points near walls and the roof. Distances are the world's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safefly.scenarios import load_scenario, simulate
from safefly.sim.metrics import metrics


def _fly(name: str, persistence: bool | None, **kw):
    sc = load_scenario(name)
    table = dict(sc.filter)
    if persistence is not None:
        table["persistence"] = persistence
    sc = dataclasses.replace(sc, filter=table, **kw)
    # the y-step runs as long as Table 6.1 flies it: 4 × the thesis' 8.65 s
    log = simulate(sc, duration=4 * 8.65 if name == "pid-step" else None)
    m = metrics(log, sc)
    assert not m["collided"] and m["min_clearance"] >= sc.d_safe - 0.05
    return log, m


@pytest.mark.parametrize(("persistence", "quoted"), [(None, None), (False, 19.79)])
def test_the_y_step_with_the_range_radar(persistence, quoted):
    """safefly (the waypoint mission controller) on the thesis' y-step with its range
    radar: held near the start with the memory (README Table 6.1: "2.9 m flown"), 19.79 s
    without it."""
    _log, m = _fly("pid-step", persistence, algorithm="safefly")
    if quoted is None:
        assert m["time_to_goal"] is None and round(m["path_length"], 1) == 2.9
    else:
        assert m["time_to_goal"] == pytest.approx(quoted, abs=0.01)


@pytest.mark.parametrize(
    ("persistence", "path", "speed"), [(None, 3.85, 0.18), (False, 15.47, 1.15)]
)
def test_the_range_wall_follow(persistence, path, speed):
    log, m = _fly("wall-follow", persistence)
    assert m["path_length"] == pytest.approx(path, abs=0.01)
    if persistence is False:  # README: "1.15 m/s of the 1.5 asked, wall-distance RMS 0.49 m"
        assert round(m["wall_distance_rms"], 2) == 0.49
    after = log.t > 3.0
    assert float(np.linalg.norm(log.velocity[after, :2], axis=1).mean()) == pytest.approx(
        speed, abs=0.005
    )


@pytest.mark.parametrize(("persistence", "speed"), [(None, 0.49), (False, 1.7)])
def test_backing_away_from_the_wall(persistence, speed, fly_recording):
    """Full stick back from the wall of ``filter-wall`` (from 9 s): the up and down
    sensors' own patch samples, left in free space above and below the drone, hold them
    and brake the retreat (docs/safety.md)."""
    sc = load_scenario("filter-wall")
    if persistence is not None:
        sc = dataclasses.replace(sc, filter={**sc.filter, "persistence": persistence})
    log, seen = fly_recording(sc)
    m = metrics(log, sc)
    assert not m["collided"] and m["min_clearance"] >= sc.d_safe - 0.05
    back = [res for t, res in seen if 9.0 <= t <= 12.0]
    held = {name: sum(name in res.held_sensors for res in back) for name in ("up", "down")}
    mean = -float(log.velocity[log.t >= 9.0, 1].mean())
    if persistence is None:
        assert round(mean, 2) == speed
        assert len(back) == 60 and held == {"up": 49, "down": 51}
        assert sum("braking:down" in res.active for res in back) == 41
    else:
        assert round(mean, 1) == speed and held == {"up": 0, "down": 0}
