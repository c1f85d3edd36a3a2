"""``safefly calibrate LOG``: fit the velocity response, print ``[filter]`` values."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from safefly.errors import InputError


def calibrate(
    path: str | Path,
    axes: tuple[str, ...] = ("x", "y", "z"),
    rate: float = 20.0,
    v_max: float = 3.0,
) -> dict[str, Any]:
    """Read ``path``, fit each excited axis and recommend filter values.

    Returns
    -------
    dict
        ``{"log", "data", "fits", "skipped", "recommendation"}``: the axes' data and
        :class:`~safefly.calibrate.response.ResponseFit` by name, why an axis was skipped,
        and the :class:`~safefly.calibrate.recommend.Recommendation` (None if nothing fitted).
    """  # fmt: skip
    from safefly.calibrate.logs import read_log
    from safefly.calibrate.recommend import recommend
    from safefly.calibrate.response import fit_response

    data = read_log(path)
    fits, skipped = {}, {}
    for name in axes:
        if name not in data:
            skipped[name] = "not in the log"
            continue
        try:
            fits[name] = fit_response(data[name])
        except InputError as exc:
            skipped[name] = str(exc).split(": ", 1)[-1]
    rec = recommend(list(fits.values()), rate=rate, v_max=v_max) if fits else None
    return {"log": str(path), "data": data, "fits": fits, "skipped": skipped, "recommendation": rec}


def report(result: dict[str, Any]) -> str:
    """The text ``safefly calibrate`` prints."""
    lines = [f"log {result['log']}"]
    lines.append(f"  {'axis':<5}{'delay':>9}{'tau':>9}  {'accel limit':<26}{'rmse':>9}{'n':>7}")
    for name, f in result["fits"].items():
        acc = (
            f"{f.accel:.2f} m/s²"
            if f.accel is not None
            else f"not reached (≥ {f.accel_seen:.2f} seen)"
        )
        lines.append(
            f"  {name:<5}{f.delay:>7.3f} s{f.tau:>7.3f} s  {acc:<26}{f.rmse:>5.3f} m/s{f.n:>7}"
        )
    for name, why in result["skipped"].items():
        lines.append(f"  {name:<5}not fitted: {why}")
    rec = result["recommendation"]
    if rec is None:
        lines.append("no axis could be fitted: no recommendation")
        return "\n".join(lines)
    vals = rec.as_filter_values()
    basis = (
        "the fitted acceleration limit"
        if rec.a_basis == "limit"
        else "the largest acceleration in the log (its limit was never reached)"
    )
    lines += [
        f"recommended for a {rec.rate:g} Hz filter (slowest axis {rec.axis}):",
        "[filter]",
        f"a_brake = {vals['a_brake']:.2f}    # m/s², {basis}",
        f"t_delay = {vals['t_delay']:.2f}    # s, covers the stops and a damped approach "
        f"(approach alone needs {rec.approach_delay:.2f} s)",
    ]
    return "\n".join(lines)


def cmd_calibrate(args: argparse.Namespace) -> int:
    """``safefly calibrate LOG``."""
    axes = tuple(args.axis) if args.axis else ("x", "y", "z")
    result = calibrate(args.log, axes, rate=args.rate, v_max=args.v_max)
    print(report(result))
    if args.plot and result["fits"]:
        from safefly.calibrate.plot import plot_calibration

        print(f"plot written to {plot_calibration(result['data'], result['fits'], args.plot)}")
    if args.json:
        rec = result["recommendation"]
        out = {
            "log": result["log"],
            "fits": {
                k: {"delay": f.delay, "tau": f.tau, "accel": f.accel,
                    "accel_seen": f.accel_seen, "rmse": f.rmse, "n": f.n}
                for k, f in result["fits"].items()
            },
            "skipped": result["skipped"],
            "filter": None if rec is None else rec.as_filter_values(),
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
    p.add_argument("--v-max", type=float, default=3.0, help="fastest approach [m/s] (3)")
    p.add_argument("--plot", metavar="OUT.png", help="write fit vs data")
    p.add_argument("--json", metavar="OUT", help="write the fits and values as JSON")
    p.set_defaults(func=cmd_calibrate)
