"""Radar array model: exact sector geometry, output levels, faults and time to collision."""

from safefly.radar.array import RadarArray
from safefly.radar.config import RadarConfig, RadarFaults, sensor_specs
from safefly.radar.free_space import DerivedScan, FreeSpaceConfig, FreeSpaceMemory
from safefly.radar.scan import RADAR_MODES, RadarScan, SensorSpec
from safefly.radar.ttc import TTCEstimator, time_to_collision

__all__ = [
    "RADAR_MODES",
    "DerivedScan",
    "FreeSpaceConfig",
    "FreeSpaceMemory",
    "RadarArray",
    "RadarConfig",
    "RadarFaults",
    "RadarScan",
    "SensorSpec",
    "TTCEstimator",
    "sensor_specs",
    "time_to_collision",
]
