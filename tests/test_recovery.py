"""Recovery inside the margin: a gentle retreat to d_safe, closed loop and per tick."""

from __future__ import annotations

import numpy as np
import pytest

from safefly.errors import ConfigError
from safefly.scenarios import load_scenario, simulate
from safefly.tasks.recovery import RecoveryConfig, recovery_row

D_SAFE = 1.0
RADIUS = 0.3  # the default quad's body radius

SCENARIO = """
name = "recovery-{mode}"
description = "start 0.2 m inside d_safe in front of the +y wall, stick pushing at it"
duration = 4.0
algorithm = "safefly"

[tank]
size = [20.0, 20.0, 20.0]

[drone]
start = [10.0, {y}, 10.0]
yaw = 90.0

[radar]
mode = "{mode}"
up_down = true

[filter]
d_safe = 1.0

[pilot]
commands = [ {{ t = 0.0, v = [0.0, 1.0, 0.0] }} ]
"""


@pytest.mark.parametrize(
    ("mode", "depth"),
    [
        ("targets", 0.2),
        # range: the side sectors, seeing the wall at their edge, must still read beyond
        # the margin, 1.3 / cos 30° > 1.3 − depth: up to 0.17 m (docs/filter.md)
        ("range", 0.15),
    ],
)
def test_started_inside_the_margin_it_backs_out_within_2_s(
    mode: str, depth: float, tmp_path
) -> None:
    y = 20.0 - RADIUS - (D_SAFE - depth)  # body depth m inside the margin
    path = tmp_path / f"recovery-{mode}.toml"
    path.write_text(SCENARIO.format(mode=mode, y=y))
    sc = load_scenario(str(path))
    log = simulate(sc)
    t = np.asarray(log.t)
    wall = 20.0 - np.asarray(log.position)[:, 1] - RADIUS  # true body clearance to the wall
    assert wall[0] == pytest.approx(D_SAFE - depth, abs=1e-6)
    assert wall[t >= 2.0].min() >= D_SAFE - 0.02  # back at the margin within 2 s ...
    assert wall.min() >= D_SAFE - depth - 0.05  # ... without first sinking deeper
    assert wall[t >= 2.0].max() <= D_SAFE + 0.15  # gentle: not thrown far back
    assert np.asarray(log.clearance).min() >= D_SAFE - depth - 0.05  # nothing else nearer


def test_recovery_row_direction_speed_and_dead_zone() -> None:
    cfg = RecoveryConfig(gain=1.5, max_speed=0.5, deadband=0.01)
    dirs = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0]])
    row = recovery_row(np.array([1.2, 1.25, np.inf]), dirs, 1.3, cfg)
    assert row is not None and row.name == "recovery"
    assert row.target == pytest.approx(1.5 * 0.1)  # the deepest reading sets the speed
    away = -(0.1 * dirs[0] + 0.05 * dirs[1])
    assert np.allclose(row.J, away / np.linalg.norm(away))
    assert recovery_row(np.array([1.295, np.inf, np.inf]), dirs, 1.3, cfg) is None  # dead zone
    assert recovery_row(np.array([0.1, np.inf, np.inf]), dirs, 1.3, cfg).target == 0.5  # cap
    # inside on opposite sides by as much: no direction to retreat in
    assert recovery_row(np.array([1.2, np.inf, 1.2]), dirs, 1.3, cfg) is None


def test_recovery_config_is_checked() -> None:
    with pytest.raises(ConfigError, match="gain"):
        RecoveryConfig(gain=0.0)
