"""MAVLink companion bridge: the safety filter between a pilot and a PX4 / ArduPilot vehicle.

* :mod:`~safefly.mavlink.frames` — NED/FRD ↔ safefly's z-up frames;
* :mod:`~safefly.mavlink.ranges` — ``OBSTACLE_DISTANCE`` / ``DISTANCE_SENSOR`` fields ↔
  :class:`~safefly.radar.scan.SensorSpec` geometry;
* :mod:`~safefly.mavlink.sticks` — ``MANUAL_CONTROL`` ↔ a velocity command;
* :mod:`~safefly.mavlink.bridge` — :class:`Bridge`: messages in, set-points out (no sockets);
* :mod:`~safefly.mavlink.link` and :mod:`~safefly.mavlink.runner` — pymavlink endpoint and
  the bridge's network loop (``safefly bridge``);
* :mod:`~safefly.mavlink.sitl` — the simulator behind MAVLink (``safefly sitl``; imports the
  simulation, so it is not imported here).

pymavlink is needed only for the link (``pip install 'safefly[mavlink]'``).
"""

from safefly.mavlink.bridge import Bridge, BridgeCommand, BridgeConfig, BridgeState
from safefly.mavlink.sticks import StickConfig, sticks_to_velocity, velocity_to_sticks

__all__ = [
    "Bridge",
    "BridgeCommand",
    "BridgeConfig",
    "BridgeState",
    "StickConfig",
    "sticks_to_velocity",
    "velocity_to_sticks",
]
