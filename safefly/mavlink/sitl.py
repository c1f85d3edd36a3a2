"""``safefly sitl``: the project's simulator behind a MAVLink endpoint.

The vehicle side of :mod:`safefly.mavlink.bridge`, speaking the same subset as a PX4 or
ArduPilot vehicle with range sensors: every tick (the scenario's high-level rate, 20 Hz)
it sends ``LOCAL_POSITION_NED`` + ``ATTITUDE``, one ``OBSTACLE_DISTANCE`` with the
simulated radar's horizontal sectors as bins (``MAV_FRAME_BODY_FRD``, one bin per sector,
``increment = 360/n`` degrees, bin 0 forward), a ``DISTANCE_SENSOR`` per up/down sensor
(id 0, ``PITCH_90`` / ``PITCH_270``) and, from a scripted pilot, ``MANUAL_CONTROL``;
``HEARTBEAT`` once a second. It flies the velocity set-points it receives
(``SET_POSITION_TARGET_LOCAL_NED`` with the velocity bits used) with the simulated
low-level stack, in real time.

Like an autopilot in offboard mode it engages on the first set-point (until then it
hovers) and holds position (zero velocity) when set-points stop for
``setpoint_timeout``. Fault injection: ``drop_link_at`` stops everything it sends,
``drop_scans_at`` only the range messages (seconds after engagement).

This module is part of the top layer and imports the simulation.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from safefly.errors import ConfigError
from safefly.filter.config import FilterConfig
from safefly.mavlink.frames import flip, world_yaw
from safefly.mavlink.link import Link
from safefly.mavlink.ranges import ROTATION_PITCH_90, ROTATION_PITCH_270
from safefly.mavlink.sticks import StickConfig, velocity_to_sticks
from safefly.radar.scan import RadarScan, SensorSpec
from safefly.state import rotation_zxy

MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_PX4 = 12
VEHICLE_COMPONENT = 1
_IGNORE_VELOCITY = 0b111000
_IGNORE_YAW_RATE = 1 << 11


@dataclass(frozen=True)
class SitlOptions:
    """How ``safefly sitl`` runs.

    Attributes
    ----------
    duration : float
        Simulated time after engagement [s].
    wait : float
        Longest wait for the first set-point [s] (default 30).
    setpoint_timeout : float
        Hold (zero velocity) when the newest set-point is older than this [s] (default 0.5).
    pilot : {"script", "none"}
        ``script``: send the scenario's ``[pilot] commands`` as ``MANUAL_CONTROL``;
        ``none``: send no sticks (a live pilot talks to the bridge).
    drop_link_at, drop_scans_at : float or None
        Seconds after engagement from which nothing / no range message is sent.
    origin : tuple of 3 floats
        World position of the NED origin [m].
    sticks : StickConfig
        Scaling the scripted pilot uses (the bridge must use the same).
    """

    duration: float
    wait: float = 30.0
    setpoint_timeout: float = 0.5
    pilot: str = "script"
    drop_link_at: float | None = None
    drop_scans_at: float | None = None
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sticks: StickConfig = field(default_factory=StickConfig)

    def __post_init__(self) -> None:
        for name in ("duration", "wait", "setpoint_timeout"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(
                    f"--{name.replace('_', '-')}: expected a positive number, got {v}"
                )
        if self.pilot not in ("script", "none"):
            raise ConfigError(f"--pilot: expected script or none, got {self.pilot!r}")


@dataclass(frozen=True)
class SitlResult:
    """Per-tick record of a sitl run (``K`` ticks after engagement) and its summary.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Time since engagement at the end of each tick [s].
    position, velocity : ndarray, shape (K, 3)
        True world position [m] and velocity [m/s] at the end of each tick.
    clearance : ndarray, shape (K,)
        Smallest true body clearance to the world during the tick [m].
    setpoint : ndarray, shape (K, 3)
        World velocity flown during the tick [m/s] (zero while holding).
    holding : ndarray of bool, shape (K,)
        The set-points had timed out (offboard-loss hold).
    statustext : tuple of (float, str)
        ``STATUSTEXT`` received: (time since engagement [s], text).
    d_safe, radius : float
        The scenario's ``d_safe`` and body radius [m].
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    clearance: np.ndarray
    setpoint: np.ndarray
    holding: np.ndarray
    statustext: tuple[tuple[float, str], ...]
    d_safe: float
    radius: float

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary: min/final clearance [m], final speed [m/s], collided, …"""
        speed = np.linalg.norm(self.velocity, axis=1)
        return {
            "duration": float(self.t[-1]) if self.t.size else 0.0,
            "ticks": int(self.t.size),
            "collided": bool(self.clearance.min() < 0.0) if self.t.size else False,
            "min_clearance": float(self.clearance.min()) if self.t.size else None,
            "final_clearance": float(self.clearance[-1]) if self.t.size else None,
            "final_speed": float(speed[-1]) if self.t.size else None,
            "max_speed": float(speed.max()) if self.t.size else None,
            "d_safe": self.d_safe,
            "holding_ticks": int(self.holding.sum()),
            "statustext": [[t, s] for t, s in self.statustext],
        }

    def save(self, path: str | Path) -> Path:
        """Write the per-tick arrays and the summary to ``path`` (``.npz``)."""
        p = Path(path)
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            np.savez(
                p,
                t=self.t,
                position=self.position,
                velocity=self.velocity,
                clearance=self.clearance,
                setpoint=self.setpoint,
                holding=self.holding,
                summary=json.dumps(self.summary()),
            )
        except OSError as exc:
            raise ConfigError(f"{path}: cannot write: {exc.strerror}") from None
        return p


def sector_order(sensors: tuple[SensorSpec, ...]) -> tuple[list[int], list[int]]:
    """Indices of the horizontal sectors in bin order (clockwise from forward), and of the
    vertical (up/down) sensors.

    Raises
    ------
    ConfigError
        The horizontal sectors are not evenly spaced starting at forward.
    """
    horiz, vert = [], []
    for i, s in enumerate(sensors):
        (vert if abs(float(s.boresight[2])) > 0.5 else horiz).append(i)
    cw = {
        i: -math.degrees(math.atan2(sensors[i].boresight[1], sensors[i].boresight[0])) % 360.0
        for i in horiz
    }
    order = sorted(horiz, key=lambda i: cw[i])
    n = len(order)
    for k, i in enumerate(order):
        if abs((cw[i] - 360.0 * k / n + 180.0) % 360.0 - 180.0) > 1e-6:
            raise ConfigError(
                "sitl: the radar's horizontal sectors are not evenly spaced from forward"
            )
    return order, vert


def send_scan(link: Link, scan: RadarScan) -> None:
    """Send one simulated scan as ``OBSTACLE_DISTANCE`` (horizontal sectors, body frame, one
    bin per sector) and one ``DISTANCE_SENSOR`` per up/down sensor; unhealthy sensors go out
    as unknown bins / invalid readings."""
    horiz, vert = sector_order(scan.sensors)
    rng = np.where(scan.healthy, scan.ranges, np.nan)
    if horiz:
        max_range = max(scan.sensors[i].max_range for i in horiz)
        link.obstacle_distance(rng[horiz], 360.0 / len(horiz), 0.0, 0.0, max_range)
    for i in vert:
        s = scan.sensors[i]
        ori = ROTATION_PITCH_90 if s.boresight[2] > 0 else ROTATION_PITCH_270
        link.distance_sensor(
            0, ori, float(rng[i]), 0.0, s.max_range, 2.0 * s.half_width, bool(scan.healthy[i])
        )


def run_sitl(scenario: Any, url: str, options: SitlOptions, system: int = 1) -> SitlResult:
    """Fly ``scenario`` behind the MAVLink endpoint ``url`` (see the module doc).

    Raises
    ------
    ConfigError
        The scenario has no radar or a ``boolean`` one, a non-stick pilot with
        ``pilot = "script"``, or no set-point arrived within ``options.wait``.
    """
    from safefly.control.stack import LowLevelStack
    from safefly.model.params import QuadParams
    from safefly.radar import RadarArray
    from safefly.sim.pilots import StickSpec, make_pilot

    sc = scenario
    if sc.radar is None or sc.radar.mode == "boolean":
        raise ConfigError(
            f"sitl: scenario {sc.name!r} needs a range or targets radar "
            "(OBSTACLE_DISTANCE carries ranges)"
        )
    if options.pilot == "script" and not isinstance(sc.pilot, StickSpec):
        raise ConfigError(f"sitl: scenario {sc.name!r}: --pilot script needs [pilot] commands")
    stack = LowLevelStack(params=QuadParams.preset(sc.quad))
    radar = RadarArray(sc.radar, sc.radar_faults, sc.world)
    pilot = make_pilot(sc.pilot, sc.start_yaw)
    radius = float(stack.params.radius)
    d_safe = float((sc.filter or {}).get("d_safe", FilterConfig.d_safe))
    dt = float(stack.rates.position_dt)
    sensors = radar.scan(0.0, np.asarray(sc.start, dtype=float), np.eye(3)).sensors
    sector_order(sensors)  # fail early on a layout OBSTACLE_DISTANCE cannot carry
    origin = np.asarray(options.origin, dtype=float)

    link = Link(url, system, VEHICLE_COMPONENT)
    x = np.asarray(sc.initial_state, dtype=float).copy()
    xr = np.asarray(stack.initial_reference(x), dtype=float)
    yaw_sp = float(sc.start_yaw)
    sp_v = np.zeros(3)
    sp_yaw_rate: float | None = None
    sp_t = -math.inf
    engaged_at: float | None = None
    texts: list[tuple[float, str]] = []
    rec: dict[str, list] = {k: [] for k in ("t", "p", "v", "c", "sp", "hold")}
    t_sim = 0.0
    wall0 = time.monotonic()
    next_hb = 0.0
    k = 0
    try:
        while True:
            since = None if engaged_at is None else t_sim - engaged_at
            if since is not None and since >= options.duration - 1e-9:
                break
            if since is None and t_sim > options.wait:
                raise ConfigError(
                    "sitl: no velocity set-point from the companion within "
                    f"--wait {options.wait:g} s"
                )
            rot = rotation_zxy(x[6:9])
            link_up = since is None or options.drop_link_at is None or since < options.drop_link_at
            scans_up = link_up and (
                since is None or options.drop_scans_at is None or since < options.drop_scans_at
            )
            if link_up:
                if t_sim >= next_hb:
                    link.heartbeat(MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, base_mode=128 | 1)
                    next_hb += 1.0
                link.pose(x[0:3], x[3:6], rot, x[9:12], origin)
            if scans_up:
                send_scan(link, radar.scan(t_sim, x[0:3], rot))
            if link_up and options.pilot == "script":
                req = pilot(0.0 if since is None else since, x[0:3])
                v_req = np.zeros(3) if req.velocity is None else np.asarray(req.velocity)
                link.manual_control(
                    *velocity_to_sticks(v_req, req.yaw_rate, world_yaw(rot), options.sticks)
                )
            # wait (receiving) until this tick's end in wall time
            tick_end = wall0 + (k + 1) * dt
            late = time.monotonic() - tick_end
            if late > dt:  # stalled (a loaded machine): slip the clock rather than burst
                wall0 += late
                tick_end += late
            while True:
                remaining = tick_end - time.monotonic()
                for msg in link.poll(max(remaining, 0.0)):
                    kind = msg.get_type()
                    if kind == "SET_POSITION_TARGET_LOCAL_NED" and not (
                        msg.type_mask & _IGNORE_VELOCITY
                    ):
                        v = flip([msg.vx, msg.vy, msg.vz])
                        if np.isfinite(v).all():
                            sp_v, sp_t = v, t_sim
                            sp_yaw_rate = (
                                None if msg.type_mask & _IGNORE_YAW_RATE else -float(msg.yaw_rate)
                            )
                            if engaged_at is None:
                                engaged_at = t_sim
                    elif kind == "STATUSTEXT":
                        since_t = 0.0 if engaged_at is None else t_sim - engaged_at
                        texts.append((since_t, str(msg.text)))
                if remaining <= 0.0:
                    break
            holding = t_sim - sp_t > options.setpoint_timeout
            v_cmd = np.zeros(3) if (holding or engaged_at is None) else sp_v
            if not holding and sp_yaw_rate is not None:
                yaw_sp += sp_yaw_rate * dt
            res = stack.tick(x, xr, "velocity", v_cmd, yaw_sp)
            x, xr = res.x, res.xr
            t_sim = (k + 1) * dt
            k += 1
            if engaged_at is not None:
                xs = np.asarray(res.xs)
                clear = float(np.min(sc.world.distance(xs[0:3].T))) - radius
                rec["t"].append(t_sim - engaged_at)
                rec["p"].append(x[0:3].copy())
                rec["v"].append(x[3:6].copy())
                rec["c"].append(clear)
                rec["sp"].append(np.array(v_cmd, dtype=float))
                rec["hold"].append(bool(holding))
    finally:
        link.close()
    return SitlResult(
        t=np.asarray(rec["t"], dtype=float),
        position=np.asarray(rec["p"], dtype=float).reshape(-1, 3),
        velocity=np.asarray(rec["v"], dtype=float).reshape(-1, 3),
        clearance=np.asarray(rec["c"], dtype=float),
        setpoint=np.asarray(rec["sp"], dtype=float).reshape(-1, 3),
        holding=np.asarray(rec["hold"], dtype=bool),
        statustext=tuple(texts),
        d_safe=d_safe,
        radius=radius,
    )
