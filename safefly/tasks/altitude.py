"""Hold an altitude: ``v_z = k·(z* − z)``."""

from __future__ import annotations

import numpy as np

from safefly.errors import ConfigError, InputError
from safefly.model.state import VehicleState
from safefly.radar.scan import RadarScan
from safefly.tasks.base import TaskRow

_EZ = np.array([0.0, 0.0, 1.0])


class HoldAltitude:
    """Altitude task using the state's position.

    Parameters
    ----------
    z : float
        Altitude to hold, world z [m].
    gain : float
        Proportional gain [1/s].
    v_max : float
        Saturation of the commanded climb rate [m/s].
    """

    name = "hold_altitude"

    def __init__(self, z: float, gain: float = 1.0, v_max: float = 1.0) -> None:
        if not np.isfinite(z):
            raise ConfigError(f"altitude must be finite [m], got {z!r}")
        if gain <= 0 or v_max <= 0:
            raise ConfigError(f"altitude gain and v_max must be > 0, got {gain}, {v_max}")
        self.z, self.gain, self.v_max = float(z), float(gain), float(v_max)

    def row(self, scan: RadarScan | None, state: VehicleState | None) -> TaskRow:
        """Row from the state's altitude.

        Raises
        ------
        InputError
            Without a state (the altitude is unknown).
        """
        if state is None:
            raise InputError("HoldAltitude needs the vehicle state (state=None given)")
        rate = float(
            np.clip(self.gain * (self.z - float(state.position[2])), -self.v_max, self.v_max)
        )
        return TaskRow(self.name, _EZ, rate)
