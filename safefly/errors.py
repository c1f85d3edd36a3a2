"""Exception types of safefly.

Every error safefly raises on bad input derives from :class:`SafeflyError`, so an
integrator can catch one type. Sensor faults *in flight* are never raised: the
filter falls back to a safe command and flags the fault in its result.
"""

from __future__ import annotations


class SafeflyError(Exception):
    """Base class of every error raised by safefly."""


class ConfigError(SafeflyError, ValueError):
    """A configuration value (parameters, gains, filter or radar settings) is invalid."""


class InputError(SafeflyError, ValueError):
    """A run-time input (pilot command, radar scan, state) has the wrong shape or value."""


class ScenarioError(SafeflyError):
    """A scenario file or name could not be loaded; the message names the file and key."""


class SolverError(SafeflyError):
    """A QP backend is unknown, not installed, or failed in a way that cannot fall back."""


class CampaignError(SafeflyError):
    """A campaign spec file, output directory or run is invalid; the message names the file/key."""
