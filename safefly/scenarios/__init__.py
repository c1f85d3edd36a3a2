"""Scenarios: the TOML scenario format (docs/scenarios.md), the named built-in ones, and
:func:`simulate`, which flies one with its controller."""

from safefly.scenarios.library import describe_scenarios, load_scenario, scenario_names
from safefly.scenarios.loader import load_scenario_file, parse_scenario
from safefly.scenarios.model import DEFAULT_D_SAFE, Scenario
from safefly.scenarios.run import simulate, simulator

__all__ = [
    "DEFAULT_D_SAFE",
    "Scenario",
    "describe_scenarios",
    "load_scenario",
    "load_scenario_file",
    "parse_scenario",
    "scenario_names",
    "simulate",
    "simulator",
]
