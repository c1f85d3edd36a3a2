"""Prioritised behaviours (NSB tasks): wall distance, wall-follow with lane check, altitude hold."""

from safefly.tasks.altitude import HoldAltitude
from safefly.tasks.base import Task, TaskRow
from safefly.tasks.wall import WallDistance
from safefly.tasks.wallfollow import LaneConfig, WallFollow

__all__ = ["HoldAltitude", "LaneConfig", "Task", "TaskRow", "WallDistance", "WallFollow"]
