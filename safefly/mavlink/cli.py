"""``safefly bridge`` and ``safefly sitl``: subcommands added to the main parser."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from safefly.errors import ConfigError

DEFAULT_SITL_URL = "udpout:127.0.0.1:14540"
"""Where ``safefly sitl`` sends by default (PX4 SITL's offboard port)."""
DEFAULT_BRIDGE_URL = "udpin:127.0.0.1:14540"
"""Where ``safefly bridge`` listens by default."""


def _positive(name: str, value: float | None) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ConfigError(f"--{name}: expected a positive number, got {value}")


def _filter_overrides(args: argparse.Namespace) -> dict[str, Any]:
    table = {}
    for key in ("d_safe", "radius", "a_brake", "t_delay", "v_max"):
        value = getattr(args, key)
        if value is not None:
            table[key] = value
    return table


def cmd_bridge(args: argparse.Namespace) -> int:
    """``safefly bridge --connect URL``."""
    from safefly.filter.config import FilterConfig
    from safefly.mavlink.bridge import BridgeConfig
    from safefly.mavlink.runner import run_bridge
    from safefly.mavlink.sticks import StickConfig

    _positive("duration", args.duration)
    _positive("rate", args.rate)
    fcfg = FilterConfig.from_mapping(_filter_overrides(args))
    cfg = BridgeConfig(
        rate=args.rate,
        pose_timeout=args.pose_timeout,
        scan_timeout=args.scan_timeout,
        origin=tuple(args.origin),
        sticks=StickConfig(speed=args.stick_speed, climb=args.stick_climb),
        filter=fcfg,
    )
    fc = cfg.filter
    print(
        f"safefly bridge on {args.connect}: filter at {cfg.rate:g} Hz, d_safe {fc.d_safe:g} m, "
        f"a_brake {fc.a_brake:g} m/s², t_delay {fc.t_delay:g} s"
    )
    s = run_bridge(
        args.connect,
        cfg,
        args.duration,
        args.status_log,
        system=args.system,
        pilot_url=args.pilot_connect,
    )
    counts = ", ".join(f"{k} {v}" for k, v in sorted(s.statuses.items())) or "none"
    print(f"{s.ticks} set-points in {s.wall_s:.1f} s ({counts}); {s.rejected} messages rejected")
    return 0


def cmd_sitl(args: argparse.Namespace) -> int:
    """``safefly sitl SCENARIO``."""
    from safefly.mavlink.sitl import SitlOptions, run_sitl
    from safefly.mavlink.sticks import StickConfig
    from safefly.scenarios import load_scenario

    scenario = load_scenario(args.scenario)
    duration = scenario.duration if args.duration is None else args.duration
    opts = SitlOptions(
        duration=duration,
        wait=args.wait,
        setpoint_timeout=args.setpoint_timeout,
        pilot=args.pilot,
        drop_link_at=args.drop_link_at,
        drop_scans_at=args.drop_scans_at,
        origin=tuple(args.origin),
        sticks=StickConfig(speed=args.stick_speed, climb=args.stick_climb),
    )
    print(f"safefly sitl {scenario.name} on {args.connect}: waiting for set-points")
    res = run_sitl(scenario, args.connect, opts)
    m = res.summary()
    print(
        f"flew {m['duration']:.2f} s: min clearance {m['min_clearance']:.3f} m "
        f"(d_safe {m['d_safe']:g} m), final clearance {m['final_clearance']:.3f} m, "
        f"final speed {m['final_speed']:.3f} m/s, collided {'yes' if m['collided'] else 'no'}"
    )
    if args.json:
        try:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(m, indent=2) + "\n", encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"{args.json}: cannot write: {exc.strerror}") from None
        print(f"summary written to {args.json}")
    if args.log:
        print(f"per-tick log written to {res.save(args.log)}")
    return 0


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--origin",
        type=float,
        nargs=3,
        default=(0.0, 0.0, 0.0),
        metavar=("X", "Y", "Z"),
        help="world position of the autopilot's NED origin [m] (default 0 0 0)",
    )
    p.add_argument("--stick-speed", type=float, default=3.0, help="m/s at full stick (3)")
    p.add_argument("--stick-climb", type=float, default=1.0, help="m/s at full throttle (1)")
    p.add_argument("--duration", type=float, metavar="S", help="run time [s]")


def add_parsers(sub: Any) -> None:
    """Add ``bridge`` and ``sitl`` to the ``safefly`` subparsers ``sub``."""
    br = sub.add_parser("bridge", help="run the safety filter as a MAVLink companion bridge")
    br.add_argument(
        "--connect",
        default=DEFAULT_BRIDGE_URL,
        metavar="URL",
        help=f"pymavlink connection string (default {DEFAULT_BRIDGE_URL})",
    )
    br.add_argument(
        "--pilot-connect",
        metavar="URL",
        help="take MANUAL_CONTROL from this second link only (a ground station's joystick)",
    )
    br.add_argument("--rate", type=float, default=20.0, help="filter/set-point rate [Hz] (20)")
    br.add_argument("--pose-timeout", type=float, default=0.5, help="stop after [s] (0.5)")
    br.add_argument("--scan-timeout", type=float, default=0.5, help="stop after [s] (0.5)")
    for key in ("d_safe", "radius", "a_brake", "t_delay", "v_max"):
        br.add_argument(f"--{key.replace('_', '-')}", dest=key, type=float, help="[filter] value")
    br.add_argument("--status-log", metavar="OUT.jsonl", help="write every tick as a JSON line")
    br.add_argument("--system", type=int, default=1, help="our MAVLink system id (1)")
    _common(br)
    br.set_defaults(func=cmd_bridge)

    si = sub.add_parser("sitl", help="fly a scenario behind a MAVLink endpoint")
    si.add_argument("scenario", metavar="FILE_OR_NAME", help="scenario .toml or built-in name")
    si.add_argument(
        "--connect",
        default=DEFAULT_SITL_URL,
        metavar="URL",
        help=f"pymavlink connection string (default {DEFAULT_SITL_URL})",
    )
    si.add_argument("--wait", type=float, default=30.0, help="wait for set-points [s] (30)")
    si.add_argument(
        "--setpoint-timeout", type=float, default=0.5, help="hold after [s] without (0.5)"
    )
    si.add_argument("--pilot", choices=("script", "none"), default="script")
    si.add_argument("--drop-link-at", type=float, metavar="S", help="stop sending at S [s]")
    si.add_argument("--drop-scans-at", type=float, metavar="S", help="stop ranges at S [s]")
    si.add_argument("--json", metavar="OUT", help="write the run's summary as JSON")
    si.add_argument("--log", metavar="OUT.npz", help="write the per-tick record")
    _common(si)
    si.set_defaults(func=cmd_sitl)
