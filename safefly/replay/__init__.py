"""3D flight replays: a run as a rerun recording (``.rrd``), see :mod:`safefly.replay.rerun`."""

from safefly.replay.rerun import ENTITIES, ScanRecorder, export_rerun, sensor_pyramid

__all__ = ["ENTITIES", "ScanRecorder", "export_rerun", "sensor_pyramid"]
