"""The tank world: exact primitives (tank, cylinders, segments, boxes) and distance queries."""

from safefly.world.primitives import Box, Cylinder, Obstacle, Segment, Tank
from safefly.world.world import PackedWorld, World

__all__ = ["Box", "Cylinder", "Obstacle", "PackedWorld", "Segment", "Tank", "World"]
