"""Read a log, fit its axes, recommend filter values, and say so in text."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from safefly.calibrate.recommend import Recommendation
from safefly.calibrate.response import AxisData, ResponseFit
from safefly.defaults import V_MAX
from safefly.errors import InputError


@dataclass(frozen=True)
class Calibration:
    """The outcome of :func:`calibrate`.

    Attributes
    ----------
    log : str
        The log's path.
    data : Mapping of str to AxisData
        Set-point and estimate per axis read from the log.
    fits : Mapping of str to ResponseFit
        The fitted axes.
    skipped : Mapping of str to str
        Why an axis was not fitted.
    recommendation : Recommendation or None
        The ``[filter]`` values (None when nothing was fitted).
    """

    log: str
    data: Mapping[str, AxisData]
    fits: Mapping[str, ResponseFit]
    skipped: Mapping[str, str]
    recommendation: Recommendation | None


def calibrate(
    path: str | Path,
    axes: tuple[str, ...] = ("x", "y", "z"),
    rate: float = 20.0,
    v_max: float = V_MAX,
) -> Calibration:
    """Read ``path``, fit each axis in ``axes`` whose set-point moves, recommend filter values.

    Parameters
    ----------
    path : str or Path
        The log (see :func:`~safefly.calibrate.logs.read_log`).
    axes : tuple of str
        Axes to fit.
    rate : float
        Filter rate the values are for [Hz].
    v_max : float
        Fastest approach to cover [m/s].

    Raises
    ------
    InputError
        Bad ``rate``/``v_max``, or the log cannot be read.
    """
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
    return Calibration(str(path), data, fits, skipped, rec)


def report(result: Calibration) -> str:
    """The text ``safefly calibrate`` prints."""
    lines = [f"log {result.log}"]
    lines.append(f"  {'axis':<5}{'delay':>9}{'tau':>9}  {'accel limit':<26}{'rmse':>9}{'n':>7}")
    for name, f in result.fits.items():
        acc = (
            f"{f.accel:.2f} m/s²"
            if f.accel is not None
            else f"not reached (≥ {f.accel_seen:.2f} seen)"
        )
        lines.append(
            f"  {name:<5}{f.delay:>7.3f} s{f.tau:>7.3f} s  {acc:<26}{f.rmse:>5.3f} m/s{f.n:>7}"
        )
    for name, why in result.skipped.items():
        lines.append(f"  {name:<5}not fitted: {why}")
    rec = result.recommendation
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
    if math.isfinite(rec.t_lag):
        lag = rec.as_lag_values()
        lines += [
            "or the lag-compensated law (docs/filter.md; check it in closed loop first):",
            "[filter]",
            f"a_brake = {lag['a_brake']:.2f}",
            f"t_delay = {lag['t_delay']:.2f}    # s, covers the stops",
            f"t_lag = {lag['t_lag']:.2f}      # s, damps the approach",
        ]
    return "\n".join(lines)
