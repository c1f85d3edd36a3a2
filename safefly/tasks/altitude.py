"""Hold an altitude: ``v_z = k·(z* − z)``."""

from __future__ import annotations

import numpy as np

from safefly.errors import ConfigError, InputError
from safefly.radar.scan import RadarScan
from safefly.state import VehicleState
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
    over_soft : bool
        Its row outranks the soft reachable-velocity rows (:class:`TaskRow` ``over_soft``).
    """

    name = "hold_altitude"

    def __init__(
        self, z: float, gain: float = 1.0, v_max: float = 1.0, over_soft: bool = False
    ) -> None:
        if not np.isfinite(z):
            raise ConfigError(f"altitude must be finite [m], got {z!r}")
        if gain <= 0 or v_max <= 0:
            raise ConfigError(f"altitude gain and v_max must be > 0, got {gain}, {v_max}")
        self.z, self.gain, self.v_max = float(z), float(gain), float(v_max)
        self.over_soft = bool(over_soft)

    def row(self, scan: RadarScan | None, state: VehicleState | None) -> TaskRow:
        """Row from the state's altitude.

        Raises
        ------
        InputError
            Without a state (the altitude is unknown).
        """
        if state is None:
            raise InputError("HoldAltitude needs the vehicle state (state=None given)")
        rate = self.gain * (self.z - float(state.position[2]))
        rate = min(max(rate, -self.v_max), self.v_max)  # np.clip's answer, without its cost
        return TaskRow(self.name, _EZ, rate, over_soft=self.over_soft)


class AltitudeLatch:
    """Stick-pilot altitude hold: latch the altitude the vertical stick was left at.

    Three phases, advanced once per tick by :meth:`row`:

    * **pilot climbs/descends** (``|v_pilot,z| > deadband``): nothing is latched, no row;
    * **settling** (stick just released, drone still moving vertically,
      ``|v_z| > deadband``): row ``v_z = 0`` (stop climbing, hold nothing yet), so the
      drone comes to rest where the release leaves it, without overshooting and coming
      back;
    * **holding**: the altitude is latched once the drone's climb rate is inside the
      deadband (at the first tick: the start altitude) and held by
      :class:`HoldAltitude` (``v_z = sat(k·(z* − z), rate)``) until the stick leaves
      the deadband again.

    Parameters
    ----------
    deadband : float
        Vertical stick (and, for latching, drone) speeds up to this count as "no
        climb" [m/s], ≥ 0.
    gain : float
        Hold gain ``k`` [1/s], > 0.
    rate : float
        Largest climb rate the hold commands [m/s], > 0.

    Raises
    ------
    ConfigError
        A non-finite or out-of-range parameter (named).
    """

    name = "hold_altitude"

    def __init__(self, deadband: float, gain: float = 1.0, rate: float = 1.0) -> None:
        if not np.isfinite(deadband) or deadband < 0:
            raise ConfigError(f"altitude deadband must be finite and >= 0 [m/s], got {deadband!r}")
        HoldAltitude(0.0, gain, rate)  # validates gain and rate
        self.deadband, self.gain, self.rate = float(deadband), float(gain), float(rate)
        self.z: float | None = None
        self._hold: HoldAltitude | None = None

    def reset(self) -> None:
        """Forget the latched altitude (the next tick starts a new latch)."""
        self.z = None
        self._hold = None

    def row(self, v_pilot_z: float, state: VehicleState) -> TaskRow | None:
        """Advance one tick; the hold row, or None while the pilot climbs/descends.

        Parameters
        ----------
        v_pilot_z : float
            Pilot's vertical stick velocity [m/s].
        state : VehicleState
            Current state (altitude ``position[2]`` [m], climb rate ``velocity[2]``
            [m/s]).

        Raises
        ------
        InputError
            A non-finite stick value or state altitude/climb rate.
        """
        z, v_z = float(state.position[2]), float(state.velocity[2])
        if not (np.isfinite(v_pilot_z) and np.isfinite(z) and np.isfinite(v_z)):
            raise InputError(
                f"altitude latch needs finite v_pilot_z, z, v_z, got {v_pilot_z}, {z}, {v_z}"
            )
        if abs(v_pilot_z) > self.deadband:
            self.reset()
            return None
        if self._hold is None:
            if abs(v_z) > self.deadband:
                return TaskRow(self.name, _EZ, 0.0, over_soft=True)
            self._hold = HoldAltitude(z, self.gain, self.rate, over_soft=True)
            self.z = z
        return self._hold.row(None, state)
