"""safefly: a safety filter for inspection multirotors flying in confined steel structures."""

from safefly.braking_law import BrakingLaw
from safefly.errors import ConfigError, InputError, SafeflyError, ScenarioError, SolverError
from safefly.filter import FilterConfig, FilterResult, FilterStatus, SafetyFilter
from safefly.radar.config import RadarConfig
from safefly.radar.scan import RadarScan, SensorSpec
from safefly.state import VehicleState

__all__ = [
    "BrakingLaw",
    "ConfigError",
    "FilterConfig",
    "FilterResult",
    "FilterStatus",
    "InputError",
    "RadarConfig",
    "RadarScan",
    "SafeflyError",
    "SafetyFilter",
    "ScenarioError",
    "SensorSpec",
    "SolverError",
    "VehicleState",
]
__version__ = "0.1.0"
