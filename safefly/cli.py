"""Command line: ``safefly run | list | demo | campaign | fuzz | bridge | sitl | calibrate``.

Every safefly error (missing file, unknown scenario or algorithm, bad TOML,
bad value) prints one line ``safefly: error: ...`` to stderr and exits with 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from safefly.errors import SafeflyError

EXIT_ERROR = 2


def _fmt(value: Any, unit: str = "", digits: int = 2) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, dict):
        return ", ".join(f"{k} {v:.0f}" for k, v in value.items()) + (f" {unit}" if unit else "")
    return f"{value:.{digits}f}" + (f" {unit}" if unit else "")


def summary(m: dict[str, Any]) -> str:
    """A short multi-line human summary of a metrics dict."""
    lines = [
        f"scenario {m['scenario']}  algorithm {m['algorithm']}  duration {m['duration']:.2f} s",
        f"  collided          {_fmt(m['collided'])}",
        f"  min clearance     {_fmt(m['min_clearance'], 'm', 3)}"
        f"   (d_safe {m['d_safe']:g} m, violation {_fmt(m['d_safe_violation'], 'm', 3)})",
        f"  time to goal      {_fmt(m['time_to_goal'], 's')}",
        f"  path length       {_fmt(m['path_length'], 'm')}",
        f"  mean intervention {_fmt(m['mean_intervention'], 'm/s', 3)}",
        f"  filter solve      {_fmt(m['filter_us'], 'µs')}",
        f"  wall distance rms {_fmt(m['wall_distance_rms'], 'm', 3)}",
        f"  sim wall time     {_fmt(m['sim_wall_s'], 's', 3)}"
        f"   ({_fmt(m['realtime_factor'], 'x real time', 0)})",
    ]
    return "\n".join(lines)


def _run_one(target: str, algorithm: str | None, duration: float | None) -> tuple[Any, Any, dict]:
    from safefly.scenarios import load_scenario
    from safefly.scenarios.run import simulate
    from safefly.sim.metrics import metrics

    scenario = load_scenario(target)
    log = simulate(scenario, algorithm=algorithm, duration=duration)
    return scenario, log, metrics(log, scenario)


def _write_json(path: str, data: dict[str, Any]) -> None:
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    except OSError as exc:
        raise SafeflyError(f"{path}: cannot write: {exc.strerror}") from None


def cmd_run(args: argparse.Namespace) -> int:
    """``safefly run FILE_OR_NAME``."""
    if args.duration is not None and not args.duration > 0:
        raise SafeflyError(
            f"--duration: expected a positive number of seconds, got {args.duration}"
        )
    if args.rerun:
        from safefly.replay import cli as replay

        scenario, log, m, scans = replay.run_recorded(args.scenario, args.algorithm, args.duration)
    else:
        scenario, log, m = _run_one(args.scenario, args.algorithm, args.duration)
    print(summary(m))
    if args.json:
        _write_json(args.json, m)
        print(f"metrics written to {args.json}")
    if args.log:
        log.save(args.log)
        print(f"flight log written to {args.log}")
    if args.plot:
        from safefly.plot import plot_run

        plot_run(log, scenario, args.plot)
        print(f"plot written to {args.plot}")
    if args.rerun:
        print(f"3D replay written to {replay.export(args.rerun, scenario, log, scans)}")
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    """``safefly list``."""
    from safefly.algorithms import algorithm_names
    from safefly.scenarios import describe_scenarios

    items = describe_scenarios()
    width = max((len(n) for n in items), default=0)
    print("scenarios:")
    for name, text in items.items():
        print(f"  {name:<{width}}  {text}")
    print("algorithms: " + ", ".join(algorithm_names()))
    return 0


DEMO_SCENARIOS = ("filter-wall", "filter-valve", "filter-wallfollow", "pid-step")
"""``safefly demo``: 7a (full stick into a wall and a valve), 7b (wall-follow), thesis y-step."""


def cmd_demo(args: argparse.Namespace) -> int:
    """``safefly demo``: the thesis' two demonstrations, metrics and plots in ``--out``."""
    out = Path(args.out)
    from safefly.plot import plot_run

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SafeflyError(f"{out}: cannot create directory: {exc.strerror}") from None
    for name in DEMO_SCENARIOS:
        scenario, log, m = _run_one(name, None, None)
        print(summary(m))
        png = plot_run(log, scenario, out / f"{name}.png")
        _write_json(str(out / f"{name}.json"), m)
        print(f"plot written to {png}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of ``safefly``."""
    parser = argparse.ArgumentParser(
        prog="safefly", description="Fly safefly scenarios in the closed-loop simulator."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="fly a scenario file or a built-in scenario")
    run.add_argument(
        "scenario", metavar="FILE_OR_NAME", help="scenario .toml file or built-in name"
    )
    run.add_argument("--algorithm", "-a", help="high-level controller (overrides the file)")
    run.add_argument("--json", metavar="OUT", help="write the metrics as JSON to OUT")
    run.add_argument("--plot", metavar="OUT.png", help="write the run's figure to OUT.png")
    run.add_argument("--log", metavar="OUT", help="write the flight log (.npz or .csv)")
    run.add_argument("--duration", type=float, metavar="S", help="simulated time [s]")
    run.add_argument("--rerun", metavar="OUT.rrd", help="write a 3D replay for rerun's viewer")
    run.set_defaults(func=cmd_run)
    lst = sub.add_parser("list", help="list the built-in scenarios and algorithms")
    lst.set_defaults(func=cmd_list)
    demo = sub.add_parser("demo", help="run the demo and write its plot")
    demo.add_argument("--out", default="out", metavar="DIR", help="output directory (default out)")
    demo.set_defaults(func=cmd_demo)
    from safefly.mavlink.cli import add_parsers as add_mavlink_parsers

    add_mavlink_parsers(sub)  # bridge, sitl
    from safefly.calibrate.cli import add_parser as add_calibrate_parser

    add_calibrate_parser(sub)
    from safefly.campaign.cli import register as register_campaign

    register_campaign(sub)  # campaign, fuzz
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 ok, 2 error)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse usage errors already printed
        return int(exc.code) if isinstance(exc.code, int) else EXIT_ERROR
    try:
        return int(args.func(args))
    except SafeflyError as exc:
        print(f"safefly: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except BrokenPipeError:  # output piped into e.g. `head`, which closed early
        sys.stdout = open(os.devnull, "w")  # the exit-time flush must not fail again
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
