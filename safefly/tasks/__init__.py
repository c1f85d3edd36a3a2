"""Level-2 behaviours (NSB tasks): wall distance and altitude hold."""

from safefly.tasks.altitude import HoldAltitude
from safefly.tasks.base import Task, TaskRow
from safefly.tasks.wall import WallDistance

__all__ = ["HoldAltitude", "Task", "TaskRow", "WallDistance"]
