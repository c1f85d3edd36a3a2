"""Thesis-style figures of one run (figs. 5.1–5.2): PNG via the Agg backend.

Desired (reference-filter) state in blue, actual state in red.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from safefly.plot.world import draw_3d, draw_margin_top, draw_top
from safefly.sim.log import FlightLog

DESIRED = "blue"
ACTUAL = "red"
PILOT = "gray"
BAND = "orange"
_AXES = ("x", "y", "z")
MIN_SPAN = 1.0
"""Smallest y-range of a time-series axis, so numerical noise is not blown up."""


def uses_filter(log: FlightLog, scenario: Any) -> bool:
    """True when the run was flown by the safety filter (or a layer built on it)."""
    name = str(log.algorithm or getattr(scenario, "algorithm", ""))
    return name.startswith("safefly") or name in ("SafetyController", "HybridController")


def plot_top(ax: Any, log: FlightLog, scenario: Any) -> None:
    """Top view: tank, obstacles, desired (blue) and actual (red) path, start and goal.

    For filter runs the band the drone's centre must stay out of (``d_safe`` + body
    radius from every surface) is shaded orange.
    """
    draw_top(ax, scenario.world)
    if uses_filter(log, scenario):
        d_safe = float(scenario.d_safe)
        draw_margin_top(ax, scenario.world, d_safe + float(log.radius))
        ax.plot([], [], color=BAND, linewidth=6, alpha=0.4, label=f"d_safe {d_safe:g} m + body")
    p, r = np.asarray(log.position), np.asarray(log.ref_position)
    ax.plot(r[:, 0], r[:, 1], color=DESIRED, linewidth=1.5, label="desired")
    ax.plot(p[:, 0], p[:, 1], color=ACTUAL, linewidth=1.2, label="actual")
    ax.plot(p[0, 0], p[0, 1], "ko", markersize=4, label="start")
    goals = np.asarray(log.pilot_goal)
    finite = np.all(np.isfinite(goals), axis=1)
    if finite.any():
        g = np.unique(goals[finite], axis=0)
        ax.plot(g[:, 0], g[:, 1], "k*", markersize=8, label="pilot goal")
    ax.legend(loc="best", fontsize=7)
    ax.set_title("top view")


def plot_3d(ax: Any, log: FlightLog, scenario: Any) -> None:
    """3D view: tank edges, obstacles, desired (blue) and actual (red) path."""
    draw_3d(ax, scenario.world)
    p, r = np.asarray(log.position), np.asarray(log.ref_position)
    ax.plot(r[:, 0], r[:, 1], r[:, 2], color=DESIRED, linewidth=1.5)
    ax.plot(p[:, 0], p[:, 1], p[:, 2], color=ACTUAL, linewidth=1.2)
    ax.set_title("3D view")


def plot_series(
    axes: Any, t: np.ndarray, desired: np.ndarray, actual: np.ndarray, unit: str, name: str
) -> None:
    """Three stacked axes: desired (blue) vs actual (red) per component."""
    for i, ax in enumerate(axes):
        ax.plot(t, desired[:, i], color=DESIRED, linewidth=1.8, label="desired")
        ax.plot(t, actual[:, i], color=ACTUAL, linewidth=1.0, label="actual")
        ax.set_ylabel(f"{name}{_AXES[i]} [{unit}]")
        lo = float(np.nanmin([desired[:, i].min(), actual[:, i].min()]))
        hi = float(np.nanmax([desired[:, i].max(), actual[:, i].max()]))
        if np.isfinite(lo) and np.isfinite(hi) and hi - lo < MIN_SPAN:
            mid = 0.5 * (lo + hi)
            ax.set_ylim(mid - MIN_SPAN / 2, mid + MIN_SPAN / 2)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("t [s]")


def plot_positions(axes: Any, log: FlightLog) -> None:
    """Position vs time (thesis fig. 5.2b) on three axes."""
    plot_series(axes, log.t, np.asarray(log.ref_position), np.asarray(log.position), "m", "")


def plot_velocities(axes: Any, log: FlightLog) -> None:
    """Velocity vs time (thesis fig. 5.2c) on three axes."""
    plot_series(axes, log.t, np.asarray(log.ref_velocity), np.asarray(log.velocity), "m/s", "v")


def plot_clearance(ax: Any, log: FlightLog, d_safe: float) -> None:
    """Body clearance vs time with the d_safe line."""
    ax.plot(log.t, log.clearance, color=ACTUAL, linewidth=1.0, label="clearance")
    ax.axhline(d_safe, color="k", linestyle="--", linewidth=0.8, label=f"d_safe = {d_safe:g} m")
    ax.axhline(0.0, color="k", linewidth=0.8)
    ax.set_ylabel("clearance [m]")
    ax.set_xlabel("t [s]")
    ax.legend(loc="best", fontsize=7)
    ax.grid(True, alpha=0.3)


def plot_speeds(ax: Any, log: FlightLog) -> None:
    """Speed vs time: pilot request, the controller's (safe) velocity command, actual.

    Norms [m/s]; the command only where it is a velocity (velocity mode).
    """
    pilot = np.linalg.norm(np.asarray(log.pilot_velocity), axis=1)
    cmd = np.where(
        np.asarray(log.target_is_velocity), np.linalg.norm(np.asarray(log.target), axis=1), np.nan
    )
    ax.plot(log.t, pilot, color=PILOT, linewidth=2.2, alpha=0.8, label="|v pilot|")
    ax.plot(log.t, cmd, color=DESIRED, linewidth=1.4, label="|v safe| (command)")
    speed = np.linalg.norm(np.asarray(log.velocity), axis=1)
    ax.plot(log.t, speed, color=ACTUAL, linewidth=1.0, label="|v| actual")
    ax.set_ylabel("speed [m/s]")
    ax.set_xlabel("t [s]")
    ax.set_ylim(bottom=0.0)
    ax.legend(loc="best", fontsize=7)
    ax.grid(True, alpha=0.3)


def run_figure(log: FlightLog, scenario: Any) -> Figure:
    """The combined figure: top view, 3D view, positions, velocities, speeds, clearance."""
    fig = plt.figure(figsize=(16, 13))
    gs = fig.add_gridspec(5, 3, width_ratios=[1.3, 1, 1])
    plot_top(fig.add_subplot(gs[0:3, 0]), log, scenario)
    plot_3d(fig.add_subplot(gs[3:5, 0], projection="3d"), log, scenario)
    pos_axes = [fig.add_subplot(gs[i, 1]) for i in range(3)]
    vel_axes = [fig.add_subplot(gs[i, 2]) for i in range(3)]
    plot_positions(pos_axes, log)
    plot_velocities(vel_axes, log)
    pos_axes[0].set_title("position")
    vel_axes[0].set_title("velocity")
    plot_speeds(fig.add_subplot(gs[3, 1:3]), log)
    plot_clearance(fig.add_subplot(gs[4, 1:3]), log, float(scenario.d_safe))
    fig.suptitle(f"{log.scenario} — {log.algorithm}")
    fig.tight_layout()
    return fig


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_run(log: FlightLog, scenario: Any, path: str | Path) -> Path:
    """Write the combined figure of one run to a PNG ``path``; returns the path."""
    return _save(run_figure(log, scenario), path)


def plot_top_view(log: FlightLog, scenario: Any, path: str | Path) -> Path:
    """Write only the top view (thesis fig. 5.2a) to a PNG."""
    fig, ax = plt.subplots(figsize=(7, 7))
    plot_top(ax, log, scenario)
    return _save(fig, path)


def plot_time_series(log: FlightLog, path: str | Path) -> Path:
    """Write position and velocity vs time (thesis figs. 5.2b–c) to a PNG."""
    fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
    plot_positions(axes[:, 0], log)
    plot_velocities(axes[:, 1], log)
    fig.tight_layout()
    return _save(fig, path)
