"""``safefly run … --rerun OUT.rrd``: fly with the scans recorded, then export them."""

from __future__ import annotations

from typing import Any


def run_recorded(
    target: str, algorithm: str | None, duration: float | None
) -> tuple[Any, Any, dict, list]:
    """Fly ``target`` like ``safefly run`` and keep the scans.

    Returns
    -------
    tuple
        ``(scenario, log, metrics, scans)``, one scan (or None) per tick.
    """
    from safefly.algorithms import make_controller
    from safefly.replay.rerun import ScanRecorder
    from safefly.scenarios import load_scenario
    from safefly.scenarios.run import simulate
    from safefly.sim.metrics import metrics

    scenario = load_scenario(target)
    name = algorithm or scenario.algorithm
    recorder = ScanRecorder(make_controller(name, scenario))
    log = simulate(scenario, algorithm=name, controller=recorder, duration=duration)
    return scenario, log, metrics(log, scenario), recorder.scans


def export(path: str, scenario: Any, log: Any, scans: list) -> str:
    """Write the ``.rrd``; returns its path as text."""
    from safefly.replay.rerun import export_rerun

    return str(export_rerun(log, scenario, path, scans))
