"""The companion bridge's logic: MAVLink messages in, one safe velocity set-point per tick out.

:class:`Bridge` is free of sockets and clocks: :meth:`Bridge.handle` takes each received
message with its arrival time, :meth:`Bridge.tick` returns the set-point to send. The
network loop is :func:`safefly.mavlink.link.run_bridge`.

Safe on link trouble: a tick whose newest heartbeat, pose (``LOCAL_POSITION_NED`` +
``ATTITUDE``, or ``ODOMETRY``) or range message (``OBSTACLE_DISTANCE`` /
``DISTANCE_SENSOR``) is older than its timeout answers a stop (zero velocity) with the
reason as status, and never a command computed from the old data. Sensors that go quiet
one at a time are the filter's business (stale → blocked, ``stale_timeout``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from safefly.errors import ConfigError, SafeflyError
from safefly.filter.config import FilterConfig
from safefly.filter.core import SafetyFilter
from safefly.mavlink.assembler import ScanAssembler
from safefly.mavlink.frames import euler_ned_to_rotation, flip, quaternion_to_rotation, world_yaw
from safefly.mavlink.ranges import (
    MAV_FRAME_BODY_FRD,
    decode_distance_sensor,
    decode_obstacle_distance,
)
from safefly.mavlink.sticks import StickConfig, sticks_to_velocity
from safefly.tasks.altitude import AltitudeLatch

MAV_TYPE_GCS = 6
MAV_TYPE_ONBOARD_CONTROLLER = 18
_MAV_FRAME_LOCAL_FRD = 20


@dataclass(frozen=True)
class BridgeConfig:
    """Settings of the bridge.

    Attributes
    ----------
    rate : float
        Filter and set-point rate [Hz] (default 20).
    pose_timeout : float
        Stop when the newest pose is older than this [s] (default 0.5).
    scan_timeout : float
        Stop when the newest range message is older than this [s] (default 0.5).
    heartbeat_timeout : float
        Stop when the vehicle's newest ``HEARTBEAT`` is older than this [s] (default 3.0;
        heartbeats come at 1 Hz).
    pilot_timeout : float
        Sticks older than this read as centred [s] (default 0.5).
    origin : tuple of 3 floats
        World position of the autopilot's NED origin [m] (see :mod:`safefly.mavlink.frames`).
    bin_half_height : float
        Vertical half-angle of each ``OBSTACLE_DISTANCE`` bin [rad] (default 15°).
    min_sector : float
        Adjacent bins are merged into filter sensors at least this wide [rad] (default 30°).
    distance_half_angle : float
        Field-of-view half-angle of a ``DISTANCE_SENSOR`` that reports none [rad] (default 15°).
    sticks : StickConfig
        ``MANUAL_CONTROL`` scaling.
    filter : FilterConfig
        The safety filter's parameters (``d_safe``, ``a_brake``, ``t_delay``, …); its ``dt``
        is set to ``1/rate``.
    """

    rate: float = 20.0
    pose_timeout: float = 0.5
    scan_timeout: float = 0.5
    heartbeat_timeout: float = 3.0
    pilot_timeout: float = 0.5
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bin_half_height: float = math.radians(15.0)
    min_sector: float = math.radians(30.0)
    distance_half_angle: float = math.radians(15.0)
    sticks: StickConfig = field(default_factory=StickConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)

    def __post_init__(self) -> None:
        for name in ("rate", "pose_timeout", "scan_timeout", "heartbeat_timeout", "pilot_timeout"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"BridgeConfig.{name} must be a positive number, got {v!r}")
        for name in ("bin_half_height", "min_sector", "distance_half_angle"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0 < v < math.pi):
                raise ConfigError(f"BridgeConfig.{name} must be an angle in (0, π) rad, got {v!r}")
        o = np.asarray(self.origin, dtype=float)
        if o.shape != (3,) or not np.isfinite(o).all():
            raise ConfigError(f"BridgeConfig.origin must be 3 finite numbers, got {self.origin!r}")
        object.__setattr__(self, "origin", tuple(float(c) for c in o))
        if self.filter.dt != 1.0 / self.rate:
            object.__setattr__(self, "filter", self.filter.replace(dt=1.0 / self.rate))


@dataclass(frozen=True)
class BridgeState:
    """The vehicle's pose as the bridge knows it (world frame).

    Attributes
    ----------
    t : float
        Arrival time of the older of the pose's messages [s].
    position : ndarray, shape (3,)
        World position [m].
    velocity : ndarray, shape (3,)
        World velocity [m/s].
    rotation : ndarray, shape (3, 3)
        Body-to-world rotation.
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    rotation: np.ndarray

    @property
    def yaw(self) -> float:
        """World heading [rad]."""
        return world_yaw(self.rotation)


@dataclass(frozen=True)
class BridgeCommand:
    """What the bridge sends this tick.

    Attributes
    ----------
    t : float
        Tick time [s].
    velocity : ndarray, shape (3,)
        World velocity set-point [m/s] (zero on a stop).
    yaw_rate : float
        Yaw rate [rad/s], counter-clockwise positive.
    status : str
        The filter's status (``nominal``, ``constrained``, ``fallback_*``) or why the bridge
        stops: ``no_heartbeat``, ``no_pose``, ``no_scan``, ``filter_error``.
    pilot : ndarray, shape (3,)
        The pilot's velocity from the sticks [m/s].
    sensor_fault : bool
        The filter saw a dead or stale sensor.
    """

    t: float
    velocity: np.ndarray
    yaw_rate: float
    status: str
    pilot: np.ndarray
    sensor_fault: bool = False

    @property
    def stopped(self) -> bool:
        """The bridge answered a stop because of missing data."""
        return self.status in STOP_STATUSES

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (one line of ``--status-log``)."""
        return {
            "t": self.t,
            "status": self.status,
            "velocity": [float(c) for c in self.velocity],
            "yaw_rate": self.yaw_rate,
            "pilot": [float(c) for c in self.pilot],
            "sensor_fault": self.sensor_fault,
        }


STOP_STATUSES = ("no_heartbeat", "no_pose", "no_scan", "filter_error")
"""Statuses of a stop caused by missing or unusable data."""


class Bridge:
    """Filter the pilot's sticks against the vehicle's range sensors (see the module doc).

    Parameters
    ----------
    config : BridgeConfig, optional
        Settings (defaults: :class:`BridgeConfig`).
    """

    def __init__(self, config: BridgeConfig | None = None) -> None:
        self.config = config if config is not None else BridgeConfig()
        cfg = self.config
        self.filter = SafetyFilter(cfg.filter)
        fc = cfg.filter
        self.latch = AltitudeLatch(fc.hold_deadband, fc.hold_gain, fc.hold_rate)
        self.scans = ScanAssembler(cfg.bin_half_height, cfg.min_sector)
        self.vehicle: tuple[int, int] | None = None
        """``(system, component)`` of the vehicle, from its first heartbeat."""
        self.rejected = 0
        """Messages that could not be decoded (ignored)."""
        self._hb_t = -math.inf
        self._pos: tuple[float, np.ndarray, np.ndarray] | None = None
        self._att: tuple[float, np.ndarray] | None = None
        self._sticks: tuple[float, tuple[float, float, float, float]] | None = None

    # ------------------------------------------------------------------ input

    def handle(self, msg: Any, now: float) -> None:
        """Take one received pymavlink message that arrived at ``now`` [s].

        Unknown types are ignored; a message that cannot be decoded is counted in
        :attr:`rejected` and ignored (flight data never raises).
        """
        kind = msg.get_type()
        try:
            handler = _HANDLERS.get(kind)
            if handler is not None:
                handler(self, msg, float(now))
        except (SafeflyError, ValueError, TypeError, AttributeError):
            self.rejected += 1

    def _heartbeat(self, msg: Any, now: float) -> None:
        if msg.type in (MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER):
            return  # a ground station or another companion, not the vehicle
        self._hb_t = now
        if self.vehicle is None:
            self.vehicle = (msg.get_srcSystem(), msg.get_srcComponent())

    def _local_position(self, msg: Any, now: float) -> None:
        p = flip([msg.x, msg.y, msg.z]) + np.asarray(self.config.origin)
        v = flip([msg.vx, msg.vy, msg.vz])
        self._pos = (now, p, v)

    def _attitude(self, msg: Any, now: float) -> None:
        r = euler_ned_to_rotation(float(msg.roll), float(msg.pitch), float(msg.yaw))
        if not np.isfinite(r).all():
            raise ValueError("attitude not finite")
        self._att = (now, r)

    def _odometry(self, msg: Any, now: float) -> None:
        if msg.frame_id not in (1, _MAV_FRAME_LOCAL_FRD):
            raise ValueError(f"ODOMETRY frame_id {msg.frame_id} not supported")
        r = quaternion_to_rotation(msg.q)
        p = flip([msg.x, msg.y, msg.z]) + np.asarray(self.config.origin)
        v = flip([msg.vx, msg.vy, msg.vz])
        if msg.child_frame_id == MAV_FRAME_BODY_FRD:
            v = r @ v  # body-frame velocity (flipped to FLU) → world
        if not (np.isfinite(p).all() and np.isfinite(v).all()):
            raise ValueError("odometry not finite")
        self._pos = (now, p, v)
        self._att = (now, r)

    def _obstacle(self, msg: Any, now: float) -> None:
        bins = decode_obstacle_distance(
            msg.distances,
            msg.increment,
            msg.increment_f,
            msg.angle_offset,
            msg.min_distance,
            msg.max_distance,
            msg.frame,
        )
        self.scans.add_bins(bins, now)

    def _distance(self, msg: Any, now: float) -> None:
        reading = decode_distance_sensor(
            msg.id,
            msg.orientation,
            msg.current_distance,
            msg.max_distance,
            msg.horizontal_fov,
            msg.vertical_fov,
            msg.signal_quality,
            self.config.distance_half_angle,
        )
        if reading is not None:
            self.scans.add_distance(reading, now)

    def _manual(self, msg: Any, now: float) -> None:
        self._sticks = (now, (float(msg.x), float(msg.y), float(msg.z), float(msg.r)))

    # ------------------------------------------------------------------ output

    def state(self) -> BridgeState | None:
        """The newest pose, or None before both position and attitude arrived."""
        if self._pos is None or self._att is None:
            return None
        tp, p, v = self._pos
        ta, r = self._att
        return BridgeState(min(tp, ta), p, v, r)

    def _stop(self, now: float, status: str, pilot: np.ndarray) -> BridgeCommand:
        self.filter.reset()
        self.latch.reset()
        return BridgeCommand(now, np.zeros(3), 0.0, status, pilot)

    def tick(self, now: float) -> BridgeCommand:
        """The set-point for the tick at ``now`` [s] (see the module doc)."""
        cfg = self.config
        zero = np.zeros(3)
        if now - self._hb_t > cfg.heartbeat_timeout:
            return self._stop(now, "no_heartbeat", zero)
        st = self.state()
        if st is None or now - st.t > cfg.pose_timeout:
            return self._stop(now, "no_pose", zero)
        if now - self.scans.last_update > cfg.scan_timeout:
            return self._stop(now, "no_scan", zero)
        if self._sticks is not None and now - self._sticks[0] <= cfg.pilot_timeout:
            x, y, z, r = self._sticks[1]
            v_pilot, yaw_rate = sticks_to_velocity(x, y, z, r, st.yaw, cfg.sticks)
        else:
            v_pilot, yaw_rate = zero, 0.0
        scan = self.scans.scan(now, st.rotation)
        if scan is None:  # unreachable: last_update is finite only after a reading
            return self._stop(now, "no_scan", v_pilot)
        try:
            hold = None
            if cfg.filter.hold_altitude and cfg.filter.max_tasks >= 1:
                hold = self.latch.row(float(v_pilot[2]), st)  # type: ignore[arg-type]
            res = self.filter.filter(v_pilot, scan, st, [hold] if hold is not None else [])  # type: ignore[arg-type]
        except SafeflyError:
            return self._stop(now, "filter_error", v_pilot)
        return BridgeCommand(
            now, res.velocity, yaw_rate, res.status.value, v_pilot, res.sensor_fault
        )


_HANDLERS = {
    "HEARTBEAT": Bridge._heartbeat,
    "LOCAL_POSITION_NED": Bridge._local_position,
    "ATTITUDE": Bridge._attitude,
    "ODOMETRY": Bridge._odometry,
    "OBSTACLE_DISTANCE": Bridge._obstacle,
    "DISTANCE_SENSOR": Bridge._distance,
    "MANUAL_CONTROL": Bridge._manual,
}
