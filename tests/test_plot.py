"""Plots write real PNG files."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from safefly.plot import plot_run, plot_time_series, plot_top_view
from safefly.scenarios import load_scenario, simulate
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


def test_filter_run_figure_has_speed_panel_and_d_safe_band() -> None:
    import matplotlib.pyplot as plt
    import numpy as np

    from safefly.plot.figures import plot_top, run_figure

    sc = load_scenario("valve-push")
    log = simulate(sc, duration=2.0)
    fig = run_figure(log, sc)
    speed_ax = [ax for ax in fig.axes if ax.get_ylabel() == "speed [m/s]"]
    assert len(speed_ax) == 1
    lines = {ln.get_label(): ln for ln in speed_ax[0].get_lines()}
    pilot = lines["|v pilot|"].get_ydata()
    cmd = lines["|v safe| (command)"].get_ydata()
    np.testing.assert_allclose(pilot, 3.0)  # full stick
    np.testing.assert_allclose(cmd, np.linalg.norm(log.target, axis=1))
    plt.close(fig)
    # top view: the band around the valve has radius r + d_safe + body radius
    fig, ax = plt.subplots()
    plot_top(ax, log, sc)
    assert any(type(p).__name__ == "PathPatch" for p in ax.patches)  # the wall band
    want = 1.0 + sc.d_safe + log.radius
    radii = [p.get_radius() for p in ax.patches if hasattr(p, "get_radius")]
    assert any(abs(r - want) < 1e-9 for r in radii)
    plt.close(fig)
    # no band for a run without the filter (PID baseline)
    base = load_scenario("pid-stick-wall")
    fig, ax = plt.subplots()
    plot_top(ax, simulate(base, duration=0.2), base)
    assert not any(type(p).__name__ == "PathPatch" for p in ax.patches)
    plt.close(fig)
