"""Radar readings → linear velocity constraints (braking cones, target cones, limits)."""

from safefly.braking_law import BrakingLaw, stopping_speed
from safefly.constraints.base import Constraint, FilterTick
from safefly.constraints.braking import BrakingCone
from safefly.constraints.cone import PyramidGrid, sensor_frame
from safefly.constraints.limits import ReachableVelocity, SpeedBox
from safefly.constraints.readings import SensorReadings, check_scan, read_scan
from safefly.constraints.rows import RowBlock
from safefly.constraints.targets import TargetCones

__all__ = [
    "BrakingCone",
    "BrakingLaw",
    "Constraint",
    "FilterTick",
    "PyramidGrid",
    "ReachableVelocity",
    "RowBlock",
    "SensorReadings",
    "SpeedBox",
    "TargetCones",
    "check_scan",
    "read_scan",
    "sensor_frame",
    "stopping_speed",
]
