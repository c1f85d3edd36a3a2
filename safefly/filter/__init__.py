"""The safety filter: :class:`SafetyFilter` and its config and result values."""

from safefly.filter.config import FilterConfig
from safefly.filter.core import SafetyFilter
from safefly.filter.result import FilterResult, FilterStatus

__all__ = ["FilterConfig", "FilterResult", "FilterStatus", "SafetyFilter"]
