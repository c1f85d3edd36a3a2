"""Plots write real PNG files."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from safefly.plot import plot_run, plot_time_series, plot_top_view
from safefly.scenarios import load_scenario
from safefly.sim.loop import simulate
from safefly.world import Box, Cylinder, Segment, Tank, World

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_plots_write_pngs(tmp_path: Path) -> None:
    base = load_scenario("pid-stick-wall")
    world = World(
        Tank((20.0, 20.0, 20.0)),
        (
            Cylinder((12.0, 14.0), 1.0, (0.0, 20.0)),
            Cylinder((6.0, 6.0), 0.5, (0.0, 12.0), known=False),
            Segment((0.0, 5.0, 15.0), (20.0, 5.0, 15.0), 0.05),
            Box((14.0, 2.0, 0.0), (18.0, 6.0, 4.0), known=False),
        ),
    )
    sc = dataclasses.replace(base, world=world)
    log = simulate(sc, duration=3.0)
    for fn, name in ((plot_top_view, "top.png"), (plot_run, "run.png")):
        out = fn(log, sc, tmp_path / name)
        data = out.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000
    out = plot_time_series(log, tmp_path / "sub" / "ts.png")
    assert out.read_bytes().startswith(PNG_MAGIC)
