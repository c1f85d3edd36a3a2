"""Fly a scenario: the wiring of a scenario, its controller and the simulator.

The simulator (:class:`~safefly.sim.loop.Simulator`) takes a controller object; this
module looks the controller up by name (:mod:`safefly.algorithms`) and loads
scenario files, so the layers below it need neither.
"""

from __future__ import annotations

from typing import Any

from safefly.algorithms import make_controller
from safefly.controller import HighLevelController
from safefly.scenarios.library import load_scenario
from safefly.scenarios.model import Scenario
from safefly.sim.log import FlightLog
from safefly.sim.loop import SimOptions, Simulator


def simulator(
    scenario: Scenario | str,
    algorithm: str | None = None,
    *,
    controller: HighLevelController | None = None,
    stack: Any = None,
) -> Simulator:
    """The :class:`~safefly.sim.loop.Simulator` of ``scenario`` and its controller.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario, or a file path / built-in name for :func:`load_scenario`.
    algorithm : str, optional
        Registry name of the controller (default ``scenario.algorithm``); with
        ``controller``, only the name logged.
    controller : HighLevelController, optional
        Fly this controller instance instead of the registry's.
    stack : LowLevelStack, optional
        Low-level stack to use (e.g. with other gains or rates).

    Raises
    ------
    ConfigError
        Unknown algorithm name (the message lists the known ones).
    ScenarioError
        The scenario file cannot be read or is invalid.
    """
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if controller is None:
        algorithm = algorithm or sc.algorithm
        controller = make_controller(algorithm, sc)
    return Simulator(sc, controller, algorithm=algorithm, stack=stack)


def simulate(
    scenario: Scenario | str,
    algorithm: str | None = None,
    *,
    controller: HighLevelController | None = None,
    duration: float | None = None,
    stop_on_collision: bool = False,
    stack: Any = None,
) -> FlightLog:
    """Fly ``scenario`` once with the controller :func:`simulator` picks.

    Parameters
    ----------
    scenario, algorithm, controller, stack
        As for :func:`simulator`.
    duration : float, optional
        Simulated time [s] overriding the scenario's.
    stop_on_collision : bool
        Stop at the first tick where the body clearance is negative.

    Returns
    -------
    FlightLog
        The run, sampled at the attitude rate.
    """
    sim = simulator(scenario, algorithm, controller=controller, stack=stack)
    return sim.run(SimOptions(duration=duration, stop_on_collision=stop_on_collision))
