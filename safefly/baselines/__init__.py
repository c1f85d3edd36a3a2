"""The thesis' own high-level algorithms, kept for comparison with the safety filter."""

from safefly.baselines.pid import PidController, make_pid

__all__ = ["PidController", "make_pid"]
