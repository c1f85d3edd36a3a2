"""The bridge's network loop: receive, filter at ``rate``, send set-points, report."""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from safefly.errors import ConfigError
from safefly.mavlink.bridge import MAV_TYPE_ONBOARD_CONTROLLER, Bridge, BridgeConfig
from safefly.mavlink.link import Link

MAV_AUTOPILOT_INVALID = 8
COMPANION_COMPONENT = 191
"""``MAV_COMP_ID_ONBOARD_COMPUTER``."""
HEARTBEAT_PERIOD = 1.0
"""Seconds between our heartbeats."""
PILOT_POLL = 0.005
"""Longest wait on the vehicle link when a pilot link is polled too [s]."""


@dataclass(frozen=True)
class BridgeSummary:
    """What one bridge run did.

    Attributes
    ----------
    ticks : int
        Set-points sent.
    stops : int
        Ticks answered with a stop for missing data.
    statuses : dict
        Status → number of ticks.
    rejected : int
        Received messages that could not be decoded.
    wall_s : float
        Run time [s].
    """

    ticks: int
    stops: int
    statuses: dict[str, int]
    rejected: int
    wall_s: float


def run_bridge(
    url: str,
    config: BridgeConfig | None = None,
    duration: float | None = None,
    status_log: str | Path | None = None,
    system: int = 1,
    pilot_url: str | None = None,
    stop: threading.Event | None = None,
) -> BridgeSummary:
    """Run the bridge on ``url`` for ``duration`` [s] (None: until interrupted).

    The filter's compiled kernels are run once before the link opens
    (:meth:`~safefly.filter.core.SafetyFilter.warm_up`). Each tick (``config.rate``) it
    sends one ``SET_POSITION_TARGET_LOCAL_NED`` to the vehicle once its heartbeat is known,
    a ``STATUSTEXT`` whenever the status changes between filtering and a stop, and its own
    ``HEARTBEAT`` every second. With ``status_log`` every tick is appended as one JSON line
    (:meth:`BridgeCommand.as_dict`, ``t`` in seconds since the start). Ctrl-C, or setting
    ``stop`` (for a bridge run in a thread of another program), ends the run normally.

    With ``pilot_url`` the sticks come from a second link (a ground station's or joystick
    program's ``MANUAL_CONTROL``) and ``MANUAL_CONTROL`` on the vehicle link is ignored;
    nothing else is taken from that link, and nothing is sent on it.

    Raises
    ------
    ConfigError
        Bad ``duration``, the link cannot be opened, or ``status_log`` cannot be written.
    """
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"--duration: expected a positive number of seconds, got {duration}")
    bridge = Bridge(config)
    bridge.filter.warm_up()  # compile or load the kernels now, not on the first scan
    cfg = bridge.config
    link = Link(url, system, COMPANION_COMPONENT)
    pilot = Link(pilot_url, system, COMPANION_COMPONENT) if pilot_url is not None else None
    log: IO[str] | None = None
    if status_log is not None:
        try:
            Path(status_log).parent.mkdir(parents=True, exist_ok=True)
            log = open(status_log, "w", encoding="utf-8", buffering=1)
        except OSError as exc:
            raise ConfigError(f"--status-log {status_log}: cannot write: {exc.strerror}") from None
    period = 1.0 / cfg.rate
    t0 = time.monotonic()
    end = math.inf if duration is None else t0 + duration
    next_tick = t0 + period
    next_hb = t0
    statuses: dict[str, int] = {}
    ticks = stops = 0
    was_stopped: bool | None = None
    try:
        while True:
            now = time.monotonic()
            if now >= end or (stop is not None and stop.is_set()):
                break
            if now >= next_hb:
                link.heartbeat(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID)
                next_hb += HEARTBEAT_PERIOD
            if now >= next_tick:
                cmd = bridge.tick(now - t0)
                next_tick += period
                if next_tick < now:  # fell behind (a stall): do not burst old ticks
                    next_tick = now + period
                if bridge.vehicle is not None:
                    link.velocity_setpoint(cmd.velocity, cmd.yaw_rate, bridge.vehicle)
                ticks += 1
                stops += cmd.stopped
                statuses[cmd.status] = statuses.get(cmd.status, 0) + 1
                if was_stopped is None or cmd.stopped != was_stopped:
                    text = f"safefly: {'stop, ' + cmd.status if cmd.stopped else 'filtering'}"
                    link.statustext(text)
                    was_stopped = cmd.stopped
                if log is not None:
                    log.write(json.dumps(cmd.as_dict()) + "\n")
                continue
            wait = max(0.0, min(next_tick, next_hb, end) - time.monotonic())
            for msg in link.poll(wait if pilot is None else min(wait, PILOT_POLL)):
                if pilot is None or msg.get_type() != "MANUAL_CONTROL":
                    bridge.handle(msg, time.monotonic() - t0)
            if pilot is not None:
                for msg in pilot.poll(0.0):
                    if msg.get_type() == "MANUAL_CONTROL":
                        bridge.handle(msg, time.monotonic() - t0)
    except KeyboardInterrupt:
        pass
    finally:
        if log is not None:
            log.close()
        link.close()
        if pilot is not None:
            pilot.close()
    return BridgeSummary(ticks, stops, statuses, bridge.rejected, time.monotonic() - t0)
