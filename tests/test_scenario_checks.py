"""Scenario files that cannot lie: impossible geometry is an error naming the file and key."""

from __future__ import annotations

from pathlib import Path

import pytest

from safefly.errors import ScenarioError
from safefly.scenarios import load_scenario, scenario_names

BASE = """
name = "t"
duration = 5.0
[tank]
size = [20.0, 20.0, 20.0]
[[obstacles]]
type = "cylinder"
name = "valve"
center = [10.0, 12.0]
radius = 1.0
z = [0.0, 20.0]
[drone]
start = [10.0, 2.0, 10.0]
[filter]
d_safe = 1.0
[pilot]
commands = [ { t = 0.0, v = [0.0, 3.0, 0.0] } ]
"""


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "tank.toml"
    p.write_text(text, encoding="utf-8")
    return p


@pytest.mark.parametrize(
    ("old", "new", "key", "words"),
    [
        ("start = [10.0, 2.0, 10.0]", "start = [30.0, 2.0, 2.0]", "drone.start", "outside"),
        ("start = [10.0, 2.0, 10.0]", "start = [10.0, 12.5, 10.0]", "drone.start", "inside"),
        # 2.0 - 1.0 (valve) - 0.3 (body) = 0.7 m < d_safe
        ("start = [10.0, 2.0, 10.0]", "start = [10.0, 10.0, 10.0]", "drone.start", "d_safe"),
        ("start = [10.0, 2.0, 10.0]", "start = [10.0, 0.1, 10.0]", "drone.start", "tank wall"),
        ("center = [10.0, 12.0]", "center = [10.0, 21.5]", "obstacles[0]", "entirely outside"),
        ("z = [0.0, 20.0]", "z = [20.5, 21.0]", "obstacles[0]", "entirely outside"),
        (
            "commands = [ { t = 0.0, v = [0.0, 3.0, 0.0] } ]",
            "waypoints = [[10.0, 2.0, 10.0], [2.0, 18.0, 22.0]]",
            "pilot.waypoints[1]",
            "outside",
        ),
        (
            "commands = [ { t = 0.0, v = [0.0, 3.0, 0.0] } ]",
            "commands = [ { t = 0.0, v = [0.0, 3.0, 0.0] } ]\nallow_outside = true",
            "pilot.allow_outside",
            "only allowed with waypoints",
        ),
        ("[drone]\n", '[drone]\npreset = "bumblebee"\n', "drone.preset", "preset"),
    ],
)
def test_impossible_geometry_names_file_and_key(tmp_path, old, new, key, words):
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: {key}: "), msg
    assert words in msg


def test_segment_and_box_outside_the_tank(tmp_path):
    seg = BASE + '[[obstacles]]\ntype = "segment"\na = [21.0, 5.0, 15.0]\nb = [25.0, 9.0, 15.0]\n'
    seg += "radius = 0.5\n"
    with pytest.raises(ScenarioError, match=r"tank\.toml: obstacles\[1\]: lies entirely outside"):
        load_scenario(write(tmp_path, seg))
    box = BASE + '[[obstacles]]\ntype = "box"\nmin = [-3.0, 5.0, 0.0]\nmax = [-1.0, 6.0, 1.0]\n'
    with pytest.raises(ScenarioError, match=r"tank\.toml: obstacles\[1\]: lies entirely outside"):
        load_scenario(write(tmp_path, box))


def test_a_segment_reaches_in_by_an_end_its_middle_or_its_radius() -> None:
    """``reaches_into`` for segments: an end inside; both ends outside and the middle
    through the tank; passing a corner outside, in by its radius or not."""
    import numpy as np

    from safefly.scenarios.checks import reaches_into
    from safefly.world import Segment

    size = np.array([20.0, 20.0, 20.0])
    assert reaches_into(Segment((10.0, 10.0, 10.0), (25.0, 10.0, 10.0), 0.1), size)
    assert reaches_into(Segment((-5.0, 10.0, 10.0), (25.0, 10.0, 10.0), 0.1), size)
    # the line x + y = -1 in the plane z = 5 passes the corner (0, 0) at 1/sqrt(2) m
    assert reaches_into(Segment((-6.0, 5.0, 5.0), (5.0, -6.0, 5.0), 0.72), size)
    assert not reaches_into(Segment((-6.0, 5.0, 5.0), (5.0, -6.0, 5.0), 0.70), size)


def test_legal_edge_cases_load(tmp_path):
    # on the floor (take-off), a wall-to-wall wire, a pipe through a wall, a box and a
    # column half in a wall, a goal beyond the wall when asked for
    text = BASE.replace("start = [10.0, 2.0, 10.0]", "start = [10.0, 2.0, 0.3]")
    text += '[[obstacles]]\ntype = "segment"\na = [0.0, 5.0, 15.0]\nb = [20.0, 5.0, 15.0]\n'
    text += "radius = 0.0025\n"
    text += '[[obstacles]]\ntype = "segment"\na = [-2.0, 8.0, 15.0]\nb = [22.0, 8.0, 15.0]\n'
    text += "radius = 0.2\n"
    text += '[[obstacles]]\ntype = "box"\nmin = [-1.0, 15.0, 0.0]\nmax = [1.0, 16.0, 25.0]\n'
    text += '[[obstacles]]\ntype = "cylinder"\ncenter = [20.3, 15.0]\nradius = 0.5\n'
    text += "z = [-1.0, 21.0]\n"
    assert len(load_scenario(write(tmp_path, text)).world.obstacles) == 5
    wp = BASE.replace(
        "commands = [ { t = 0.0, v = [0.0, 3.0, 0.0] } ]",
        "waypoints = [[10.0, 25.0, 10.0]]\nallow_outside = true",
    )
    assert load_scenario(write(tmp_path, wp)).pilot.waypoints[0][1] == 25.0


def test_every_builtin_scenario_passes_the_checks():
    for name in scenario_names():
        load_scenario(name)
