"""4th-order saturated reference filter (thesis §4.3.2, eq. 4.4–4.6)."""

from safefly.reference.config import ReferenceConfig, ReferenceGains
from safefly.reference.filter import (
    MODES,
    REFERENCE_SIZE,
    ReferenceFilter,
    mode_flag,
    reference_derivative_sym,
    reference_step_sym,
)

__all__ = [
    "MODES",
    "REFERENCE_SIZE",
    "ReferenceConfig",
    "ReferenceFilter",
    "ReferenceGains",
    "mode_flag",
    "reference_derivative_sym",
    "reference_step_sym",
]
