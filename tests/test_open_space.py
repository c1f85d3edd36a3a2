"""Out of the way in open space: stick steps pass the filter unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from safefly.scenarios import load_scenario, simulate

# 1 m/s steps, 2 s each, along every axis and the horizontal diagonals, from the middle
# of a 30 m tank (nothing within the radar's 5 m during the whole flight)
STEPS = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
STEPS += [(0.7071, 0.7071, 0), (-0.7071, 0.7071, 0), (0, 0, 0)]

SCENARIO = """
name = "open-space-{mode}"
description = "1 m/s stick steps in open space"
duration = {duration}
algorithm = "safefly"

[tank]
size = [30.0, 30.0, 30.0]

[drone]
start = [15.0, 15.0, 15.0]
yaw = 0.0

[radar]
mode = "{mode}"
up_down = true

[filter]
d_safe = 1.0
hold_altitude = {hold}

[pilot]
commands = [ {commands} ]
"""


@pytest.mark.parametrize("mode", ["range", "targets"])
@pytest.mark.parametrize("hold", ["true", "false"])
def test_stick_steps_in_open_space_are_not_changed(mode: str, hold: str, tmp_path) -> None:
    cmds = ", ".join(
        f"{{ t = {2.0 * k:.1f}, v = [{x}, {y}, {z}] }}" for k, (x, y, z) in enumerate(STEPS)
    )
    path = tmp_path / "open.toml"
    text = SCENARIO.format(mode=mode, hold=hold, duration=2.0 * len(STEPS), commands=cmds)
    path.write_text(text)
    sc = load_scenario(str(path))
    log = simulate(sc)
    assert np.asarray(log.clearance).min() > 5.0  # really nothing in range
    intervention = np.asarray(log.intervention)
    assert intervention.mean() <= 0.005, intervention.mean()
    if hold == "false":
        assert intervention.max() <= 1e-9  # not one tick changed
    else:  # only the altitude hold's corrections of a few mm/s while flying level
        assert intervention.max() <= 0.01
