"""Scenario loader and named scenarios."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from safefly.errors import ScenarioError
from safefly.scenarios import describe_scenarios, load_scenario, scenario_names
from safefly.sim.pilots import StickSpec, WallFollowSpec, WaypointSpec

BASE = """
name = "t"
duration = 5.0
algorithm = "pid"
[tank]
size = [20.0, 20.0, 20.0]
[drone]
start = [2.0, 2.0, 18.0]
yaw = 90.0
[radar]
enabled = false
[pilot]
waypoints = [[2.0, 18.0, 18.0]]
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_minimal_file_parses(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, BASE))
    assert sc.name == "t" and sc.duration == 5.0 and sc.algorithm == "pid"
    assert math.isclose(sc.start_yaw, math.pi / 2)
    np.testing.assert_allclose(sc.start, [2.0, 2.0, 18.0])
    assert isinstance(sc.pilot, WaypointSpec)
    assert sc.radar is None
    assert sc.d_safe == 1.0
    np.testing.assert_allclose(np.asarray(sc.world.tank.size), [20.0, 20.0, 20.0])


def test_obstacles_and_pilots(tmp_path: Path) -> None:
    text = (
        BASE.replace("[pilot]\nwaypoints = [[2.0, 18.0, 18.0]]", "")
        + """
[[obstacles]]
type = "cylinder"
center = [2.0, 10.0]
radius = 1.0
z = [0.0, 20.0]
known = false
[[obstacles]]
type = "segment"
a = [0.0, 5.0, 15.0]
b = [20.0, 5.0, 15.0]
radius = 0.005
[[obstacles]]
type = "box"
min = [8.0, 8.0, 0.0]
max = [12.0, 12.0, 4.0]
[filter]
d_safe = 2.0
[pilot]
commands = [ { t = 0.0, v = [0.0, 3.0, 0.0] }, { t = 12.0, v = [0.0, 0.0, 0.0] } ]
"""
    )
    sc = load_scenario(write(tmp_path, text))
    assert len(sc.world.obstacles) == 3
    assert sc.world.obstacles[0].known is False
    assert sc.d_safe == 2.0
    assert isinstance(sc.pilot, StickSpec)
    # distance from the start [2,2,18] to the wire at y=5, z=15: hypot(3, 3) - 0.005
    d = sc.world.obstacle_distances(np.array([[2.0, 2.0, 18.0]]))[0, 2]
    assert d == pytest.approx(math.hypot(3.0, 3.0) - 0.005, abs=1e-9)


def test_wall_follow_pilot(tmp_path: Path) -> None:
    text = BASE.replace(
        "waypoints = [[2.0, 18.0, 18.0]]",
        'wall_follow = { side = "right", distance = 2.0, speed = 1.5 }',
    )
    sc = load_scenario(write(tmp_path, text))
    assert sc.pilot == WallFollowSpec("right", 2.0, 1.5)


@pytest.mark.parametrize(
    ("old", "new", "key", "words"),
    [
        ("size = [20.0, 20.0, 20.0]", "size = [20.0, 20.0]", "tank.size", "3 numbers"),
        ("size = [20.0, 20.0, 20.0]", 'size = "big"', "tank.size", "3 numbers"),
        ("duration = 5.0", "duration = -1.0", "duration", "positive"),
        ("duration = 5.0", 'duration = "long"', "duration", "number"),
        ("duration = 5.0", "duraton = 5.0", "duraton", "unknown key"),
        ("yaw = 90.0", "yaw = 90.0\ncolour = 1", "drone.colour", "unknown key"),
        ("enabled = false", 'enabled = false\nmode = "sonar"', "radar.mode", "boolean"),
        ("enabled = false", "enabled = 1", "radar.enabled", "true or false"),
        (
            "waypoints = [[2.0, 18.0, 18.0]]",
            "waypoints = [[2.0, 18.0]]",
            "pilot.waypoints[0]",
            "3 numbers",
        ),
        ("waypoints = [[2.0, 18.0, 18.0]]", "", "pilot", "exactly one"),
        (
            "waypoints = [[2.0, 18.0, 18.0]]",
            'wall_follow = { side = "up", distance = 2.0, speed = 1.0 }',
            "pilot.wall_follow.side",
            "left",
        ),
        (
            "waypoints = [[2.0, 18.0, 18.0]]",
            "commands = [ { t = 0.0, v = [1.0, 0.0, 0.0], w = 1 } ]",
            "pilot.commands[0].w",
            "unknown key",
        ),
    ],
)
def test_bad_values_name_file_and_key(
    tmp_path: Path, old: str, new: str, key: str, words: str
) -> None:
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new), "bad.toml")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    msg = str(exc.value)
    assert str(path) in msg
    assert f"{key}:" in msg
    assert words in msg


def test_bad_obstacle(tmp_path: Path) -> None:
    text = (
        BASE
        + '[[obstacles]]\ntype = "cylinder"\ncenter = [1.0, 2.0]\nradius = 0.0\nz = [0.0, 1.0]\n'
    )
    with pytest.raises(
        ScenarioError, match=r"bad\.toml: obstacles\[0\]\.radius: expected a positive"
    ):
        load_scenario(write(tmp_path, text, "bad.toml"))
    text = BASE + '[[obstacles]]\ntype = "cone"\n'
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.type: expected one of"):
        load_scenario(write(tmp_path, text, "bad.toml"))


def test_missing_file_and_unknown_name(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match="pid-step"):  # lists the built-in ones
        load_scenario("no-such-scenario")


def test_toml_syntax_error(tmp_path: Path) -> None:
    path = write(tmp_path, "name = \n", "broken.toml")
    with pytest.raises(ScenarioError, match=r"broken\.toml: invalid TOML"):
        load_scenario(path)


def test_named_scenarios_all_load() -> None:
    names = scenario_names()
    assert {"pid-step", "pid-wall-override"} <= set(names)
    descriptions = describe_scenarios()
    for name in names:
        sc = load_scenario(name)
        assert sc.duration > 0
        assert descriptions[name]
    step = load_scenario("pid-step")
    assert step.algorithm == "pid"
    np.testing.assert_allclose(step.start, [2.0, 2.0, 18.0])
    np.testing.assert_allclose(step.pilot.waypoints[-1], [2.0, 18.0, 18.0])
    assert step.radar is not None
    over = load_scenario("pid-wall-override")
    assert over.d_safe == 2.0
    assert over.pilot.waypoints[-1][1] > over.world.tank.size[1]  # beyond the wall
