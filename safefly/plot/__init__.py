"""Thesis-style figures (top view, 3D view, position/velocity vs time) as PNG files."""

from safefly.plot.figures import plot_run, plot_time_series, plot_top_view, run_figure

__all__ = ["plot_run", "plot_time_series", "plot_top_view", "run_figure"]
