"""safefly: a safety filter for inspection multirotors flying in confined steel structures."""

from safefly.errors import ConfigError, InputError, SafeflyError, ScenarioError, SolverError

__all__ = ["ConfigError", "InputError", "SafeflyError", "ScenarioError", "SolverError"]
__version__ = "0.1.0"
