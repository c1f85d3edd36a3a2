"""``safefly calibrate LOG``: fit the velocity response, print ``[filter]`` values."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from safefly.calibrate.pipeline import calibrate, report
from safefly.defaults import V_MAX
from safefly.errors import InputError


def cmd_calibrate(args: argparse.Namespace) -> int:
    """``safefly calibrate LOG``."""
    axes = tuple(args.axis) if args.axis else ("x", "y", "z")
    result = calibrate(args.log, axes, rate=args.rate, v_max=args.v_max)
    print(report(result))
    if args.plot and result.fits:
        from safefly.calibrate.plot import plot_calibration

        print(f"plot written to {plot_calibration(result.data, result.fits, args.plot)}")
    if args.json:
        rec = result.recommendation
        out = {
            "log": result.log,
            "fits": {
                k: {"delay": f.delay, "tau": f.tau, "accel": f.accel,
                    "accel_seen": f.accel_seen, "rmse": f.rmse, "n": f.n}
                for k, f in result.fits.items()
            },
            "skipped": dict(result.skipped),
            "filter": None if rec is None else rec.as_filter_values(),
            "filter_lag": rec.as_lag_values() if rec and math.isfinite(rec.t_lag) else None,
        }  # fmt: skip
        try:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
        except OSError as exc:
            raise InputError(f"{args.json}: cannot write: {exc.strerror}") from None
        print(f"results written to {args.json}")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``calibrate`` to the ``safefly`` subparsers ``sub``."""
    p = sub.add_parser(
        "calibrate", help="fit the velocity response from a flight log, print [filter] values"
    )
    p.add_argument("log", metavar="LOG", help="PX4 .ulg, ArduPilot .bin/.log, safefly .npz/.csv")
    p.add_argument("--axis", action="append", choices=("x", "y", "z"), help="axes (default all)")
    p.add_argument("--rate", type=float, default=20.0, help="filter rate [Hz] (20)")
    p.add_argument("--v-max", type=float, default=V_MAX, help=f"fastest approach [m/s] ({V_MAX:g})")
    p.add_argument("--plot", metavar="OUT.png", help="write fit vs data")
    p.add_argument("--json", metavar="OUT", help="write the fits and values as JSON")
    p.set_defaults(func=cmd_calibrate)
