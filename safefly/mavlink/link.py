"""A MAVLink endpoint (pymavlink; UDP, TCP or serial): receive, and send the subset safefly speaks.

Every outgoing message is encoded by pymavlink; frames convert through
:mod:`safefly.mavlink.frames`. Receiving never blocks longer than asked and never raises
on bad bytes (pymavlink drops them).
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np

from safefly.errors import ConfigError
from safefly.mavlink.frames import flip, rotation_to_euler_ned, world_to_ned
from safefly.mavlink.ranges import MAV_FRAME_BODY_FRD, N_BINS, encode_ranges

MAV_FRAME_LOCAL_NED = 1
VELOCITY_YAW_RATE_MASK = 0b0000_0101_1100_0111
"""``SET_POSITION_TARGET_LOCAL_NED.type_mask``: ignore position (bits 0–2), acceleration
(6–8) and yaw (10); use velocity and yaw rate (= 1479)."""
MAV_SENSOR_RADAR = 3
MAX_RECV_PER_POLL = 1000
"""Messages read at most per :meth:`Link.poll` (bounds one loop iteration)."""


def _mavutil() -> Any:
    try:
        from pymavlink import mavutil
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ConfigError(
            "the MAVLink bridge needs pymavlink: pip install 'safefly[mavlink]'"
        ) from exc
    return mavutil


class Link:
    """One MAVLink 2 connection.

    Parameters
    ----------
    url : str
        pymavlink connection string: ``udpin:HOST:PORT`` (listen), ``udpout:HOST:PORT``
        (send first), ``tcp:HOST:PORT``, or a serial device such as ``/dev/ttyAMA0,921600``.
    system : int
        Our MAVLink system id.
    component : int
        Our component id (191 = onboard computer, 1 = autopilot).

    Raises
    ------
    ConfigError
        pymavlink missing, or the connection cannot be opened (names the URL).
    """

    def __init__(self, url: str, system: int, component: int) -> None:
        # pymavlink picks its wire version from this variable; OBSTACLE_DISTANCE's
        # increment_f, angle_offset and frame exist only in MAVLink 2
        os.environ.setdefault("MAVLINK20", "1")
        mavutil = _mavutil()
        try:
            self.conn = mavutil.mavlink_connection(
                url, source_system=system, source_component=component, dialect="common"
            )
        except (OSError, ValueError) as exc:
            raise ConfigError(f"--connect {url}: cannot open: {exc}") from None
        self.mav = self.conn.mav
        self.url = url
        self._t0 = time.monotonic()

    def close(self) -> None:
        """Close the connection."""
        self.conn.close()

    def boot_ms(self) -> int:
        """Milliseconds since this link opened (the ``time_boot_ms`` we send)."""
        return int((time.monotonic() - self._t0) * 1000.0) & 0xFFFFFFFF

    def poll(self, timeout: float) -> list[Any]:
        """Messages received within ``timeout`` [s] (waits only until the first one, then
        drains what is queued, at most :data:`MAX_RECV_PER_POLL`)."""
        out: list[Any] = []
        msg = self.conn.recv_match(blocking=timeout > 0, timeout=max(timeout, 0.0))
        while msg is not None and len(out) < MAX_RECV_PER_POLL:
            if msg.get_type() != "BAD_DATA":
                out.append(msg)
            msg = self.conn.recv_match(blocking=False)
        return out

    def _send(self, msg: Any) -> None:
        try:
            self.mav.send(msg)
        except OSError:
            pass  # udpin before the peer is known, or a transient network error

    # ------------------------------------------------------------------ both sides

    def heartbeat(
        self,
        mav_type: int,
        autopilot: int,
        base_mode: int = 0,
        custom_mode: int = 0,
        system_status: int = 4,
    ) -> None:
        """Send ``HEARTBEAT`` (``system_status`` 4 = active)."""
        self._send(
            self.mav.heartbeat_encode(mav_type, autopilot, base_mode, custom_mode, system_status)
        )

    def statustext(self, text: str, severity: int = 4) -> None:
        """Send ``STATUSTEXT`` (``severity`` 4 = warning; text cut to 50 characters)."""
        self._send(self.mav.statustext_encode(severity, text.encode()[:50]))

    # ------------------------------------------------------------------ companion side

    def velocity_setpoint(
        self, velocity: np.ndarray, yaw_rate: float, target: tuple[int, int]
    ) -> None:
        """Send ``SET_POSITION_TARGET_LOCAL_NED``: world velocity [m/s] → NED, yaw rate [rad/s]
        (counter-clockwise positive) → NED (clockwise), type mask :data:`VELOCITY_YAW_RATE_MASK`."""
        vn = flip(velocity)
        self._send(
            self.mav.set_position_target_local_ned_encode(
                self.boot_ms(),
                target[0],
                target[1],
                MAV_FRAME_LOCAL_NED,
                VELOCITY_YAW_RATE_MASK,
                0.0,
                0.0,
                0.0,
                float(vn[0]),
                float(vn[1]),
                float(vn[2]),
                0.0,
                0.0,
                0.0,
                0.0,
                -float(yaw_rate),
            )
        )

    # ------------------------------------------------------------------ vehicle side

    def pose(
        self,
        position: np.ndarray,
        velocity: np.ndarray,
        rotation: np.ndarray,
        omega: np.ndarray,
        origin: np.ndarray,
    ) -> None:
        """Send ``LOCAL_POSITION_NED`` and ``ATTITUDE`` of a world pose (body rates [rad/s])."""
        ms = self.boot_ms()
        p = world_to_ned(position, origin)
        v = flip(velocity)
        w = flip(omega)
        self._send(
            self.mav.local_position_ned_encode(ms, *(float(c) for c in p), *(float(c) for c in v))
        )
        roll, pitch, yaw = rotation_to_euler_ned(rotation)
        self._send(self.mav.attitude_encode(ms, roll, pitch, yaw, *(float(c) for c in w)))

    def obstacle_distance(
        self,
        ranges: np.ndarray,
        increment_deg: float,
        angle_offset_deg: float,
        min_range: float,
        max_range: float,
        frame: int = MAV_FRAME_BODY_FRD,
    ) -> None:
        """Send ``OBSTACLE_DISTANCE``: ``ranges`` [m] (n ≤ 72; ``inf`` none, ``nan`` unknown)
        on bins ``increment_deg`` wide from ``angle_offset_deg`` (clockwise)."""
        max_cm = math.floor(max_range * 100.0)
        dist = encode_ranges(ranges, max_cm)
        assert len(dist) == N_BINS
        inc_int = round(increment_deg) if float(increment_deg).is_integer() else 0
        self._send(
            self.mav.obstacle_distance_encode(
                int(time.monotonic() * 1e6),
                MAV_SENSOR_RADAR,
                dist,
                max(0, min(inc_int, 255)),
                math.ceil(min_range * 100.0),
                max_cm,
                float(increment_deg),
                float(angle_offset_deg),
                frame,
            )
        )

    def distance_sensor(
        self,
        sensor_id: int,
        orientation: int,
        range_m: float,
        min_range: float,
        max_range: float,
        fov: float,
        valid: bool = True,
    ) -> None:
        """Send ``DISTANCE_SENSOR`` (``range_m`` [m], ``inf`` = nothing seen; ``fov`` [rad])."""
        max_cm = math.floor(max_range * 100.0)
        if not valid or math.isnan(range_m):
            cur, quality = 0, 1
        elif math.isinf(range_m) or range_m * 100.0 > max_cm:
            cur, quality = max_cm + 1, 100
        else:
            cur, quality = max(0, math.floor(range_m * 100.0 + 1e-9)), 100
        self._send(
            self.mav.distance_sensor_encode(
                self.boot_ms(),
                math.ceil(min_range * 100.0),
                max_cm,
                cur,
                MAV_SENSOR_RADAR,
                sensor_id,
                orientation,
                255,
                float(fov),
                float(fov),
                (0.0, 0.0, 0.0, 0.0),
                quality,
            )
        )

    def manual_control(self, x: int, y: int, z: int, r: int, target: int = 1) -> None:
        """Send ``MANUAL_CONTROL`` (axes as in :mod:`safefly.mavlink.sticks`)."""
        self._send(self.mav.manual_control_encode(target, x, y, z, r, 0))
