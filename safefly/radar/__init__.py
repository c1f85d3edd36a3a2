"""Radar: the scan value, array layout and free-space memory (onboard), and the radar
simulation with exact sector geometry, faults and time to collision.

The simulation (:class:`RadarArray`, which needs the world) loads on first use, so the
onboard filter does not import it.
"""

from importlib import import_module
from typing import Any

from safefly.radar.config import RadarConfig, RadarFaults, sensor_specs
from safefly.radar.free_space import DerivedScan, FreeSpaceConfig, FreeSpaceMemory
from safefly.radar.scan import RADAR_MODES, RadarScan, SensorSpec
from safefly.radar.ttc import TTCEstimator, time_to_collision


def __getattr__(name: str) -> Any:
    if name == "RadarArray":
        return import_module("safefly.radar.array").RadarArray
    raise AttributeError(f"module 'safefly.radar' has no attribute {name!r}")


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
