"""Hierarchical least squares: a cascade of small QPs with frozen slacks."""

from safefly.hqp.cascade import Cascade, CascadeResult, LevelInfo

__all__ = ["Cascade", "CascadeResult", "LevelInfo"]
