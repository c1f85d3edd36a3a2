"""The :class:`Scenario` value: everything one closed-loop run needs."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from safefly.defaults import D_SAFE
from safefly.sim.pilots import PilotSpec

DEFAULT_D_SAFE = D_SAFE
"""Clearance the filter keeps when the scenario does not say [m] (docs/guide.md)."""


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario file (docs/scenarios.md).

    Attributes
    ----------
    name : str
        Human-readable name.
    description : str
        One-line description (shown by ``safefly list``).
    duration : float
        Simulated time [s].
    algorithm : str
        Name of the high-level controller in :mod:`safefly.algorithms`.
    world : safefly.world.World
        Tank and obstacles.
    start : ndarray, shape (3,)
        Initial position [m] (hovering, at rest).
    start_yaw : float
        Initial heading [rad] (the file gives degrees).
    radar : safefly.radar.RadarConfig or None
        Radar array configuration; None = radar off.
    radar_faults : safefly.radar.RadarFaults or None
        Noise and fault model (None when the radar is off).
    filter : Mapping
        The raw ``[filter]`` table, validated by the controller's factory.
    pilot : StickSpec or WaypointSpec or WallFollowSpec
        What the pilot or mission asks for.
    quad : str
        Vehicle preset name for ``QuadParams.preset``.
    source : str
        File the scenario came from (or ``builtin:<name>``).
    """

    name: str
    description: str
    duration: float
    algorithm: str
    world: Any
    start: np.ndarray
    start_yaw: float
    radar: Any
    radar_faults: Any
    filter: Mapping[str, Any]
    pilot: PilotSpec
    quad: str
    source: str

    @property
    def d_safe(self) -> float:
        """The clearance to keep [m]: ``filter.d_safe`` or the default 1.0 m."""
        value = self.filter.get("d_safe", DEFAULT_D_SAFE)
        return float(value)

    @property
    def radius(self) -> float:
        """Body radius of the vehicle preset ``quad`` [m] (the controllers' default radius)."""
        from safefly.model.params import QuadParams

        return float(QuadParams.preset(self.quad).radius)

    @property
    def initial_state(self) -> np.ndarray:
        """Flat 12-state (hover at ``start`` facing ``start_yaw``), shape (12,)."""
        x = np.zeros(12)
        x[0:3] = self.start
        x[8] = self.start_yaw
        return x
