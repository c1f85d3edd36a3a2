"""Read a log, fit its axes, recommend filter values, and say so in text."""

from __future__ import annotations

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

    for name, value in (("--rate", rate), ("--v-max", v_max)):
        if not (value > 0 and value < float("inf")):
            raise InputError(f"{name}: expected a positive number, got {value}")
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
