"""Low-level control: position PD, attitude PD and the one-call-per-tick stack."""

from safefly.control.gains import POSITION_FORMS, AttitudeGains, Gains, PositionGains, Rates
from safefly.control.stack import LowLevelStack, TickResult

__all__ = [
    "POSITION_FORMS",
    "AttitudeGains",
    "Gains",
    "LowLevelStack",
    "PositionGains",
    "Rates",
    "TickResult",
]
