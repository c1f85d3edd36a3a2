"""The campaign's closest-approach columns: where the nearest surface was, and if seen."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from safefly.campaign.closest import closest_approach
from safefly.scenarios import load_scenario
from safefly.world import World
from safefly.world.primitives import Segment

P = np.array([10.0, 10.0, 10.0])


def at(p, yaw=0.0, pitch=0.0):
    """A one-sample 'log' at ``p`` (the function reads positions, angles, clearance)."""
    return SimpleNamespace(
        position=np.array([p]), euler=np.array([[0.0, pitch, yaw]]), clearance=np.array([0.5])
    )


def path(*points):
    """A 'log' through ``points``, level, heading +x; the last sample is the closest."""
    n = len(points)
    return SimpleNamespace(
        position=np.array(points, dtype=float),
        euler=np.zeros((n, 3)),
        clearance=np.linspace(2.0, 0.5, n),
    )


def with_pipe_at(elevation_deg, up_down):
    """filter-wall's tank with a thin pipe along y, 1 m from P at ``elevation_deg``."""
    sc = load_scenario("filter-wall")
    e = math.radians(elevation_deg)
    c = P + np.array([math.cos(e), 0.0, math.sin(e)])
    along = np.array([0.0, 3.0, 0.0])
    pipe = Segment(tuple(c - along), tuple(c + along), 0.01)
    world = World(sc.world.tank, (pipe,))
    return dataclasses.replace(
        sc, world=world, radar=dataclasses.replace(sc.radar, up_down=up_down)
    )


@pytest.mark.parametrize(
    ("elevation", "up_down", "in_view"),
    [
        (0.0, False, True),
        (10.0, False, True),
        (35.0, False, False),
        (35.0, True, False),
        (80.0, True, True),
        (80.0, False, False),
        (-40.0, True, False),
    ],
)
def test_elevation_and_view_of_the_nearest_surface(elevation, up_down, in_view):
    got = closest_approach(at(P), with_pipe_at(elevation, up_down))
    assert got.elevation_deg == pytest.approx(elevation, abs=1e-6)
    assert got.in_view is in_view


def test_the_body_attitude_counts():
    # pitched 20° nose down (positive pitch tips the x axis down), a pipe 10° above the
    # horizon ahead is 30° above the body's band: out of view without up/down sensors
    got = closest_approach(at(P, pitch=math.radians(20.0)), with_pipe_at(10.0, False))
    assert got.elevation_deg == pytest.approx(30.0, abs=1e-6)
    assert got.in_view is False


def test_the_range_at_which_the_nearest_point_was_in_view():
    # a pipe 1 m from P at 35° elevation: out of the ±15° band at P, inside it from
    # 3 m further back (its nearest point from P, 0.99 m away on the 1 cm pipe, is then
    # 8.4° above the horizon and 3.85 m away)
    sc = with_pipe_at(35.0, False)
    e = math.radians(35.0)
    q = P + 0.99 * np.array([math.cos(e), 0.0, math.sin(e)])
    back = P - np.array([3.0, 0.0, 0.0])
    got = closest_approach(path(back, P), sc)
    assert got.in_view is False
    assert got.seen_range == pytest.approx(float(np.linalg.norm(q - back)), abs=1e-9)
    # beyond the sensors' 5 m range from 5 m back: never seen
    far = P - np.array([5.0, 0.0, 0.0])
    assert math.isinf(closest_approach(path(far, P), sc).seen_range)
    # a single sample at P: out of view, so never seen
    assert closest_approach(at(P), sc).seen_range == math.inf
