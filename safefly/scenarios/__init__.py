"""Scenarios: the TOML scenario format (docs/scenarios.md) and the named built-in ones."""

from safefly.scenarios.library import describe_scenarios, load_scenario, scenario_names
from safefly.scenarios.loader import load_scenario_file, parse_scenario
from safefly.scenarios.model import DEFAULT_D_SAFE, Scenario

__all__ = [
    "DEFAULT_D_SAFE",
    "Scenario",
    "describe_scenarios",
    "load_scenario",
    "load_scenario_file",
    "parse_scenario",
    "scenario_names",
]
