"""Checking a radar scan and turning it into per-sensor stopping speeds.

This is where sensor faults are handled *in flight*: a dead (``healthy=False``) or stale
(``scan.t − stamp > stale_timeout``) sensor is treated as blocked at the closest range the
filter respects (``d_safe + radius``): stopping speed 0 over its cone, so the drone may
still move away from it or sideways, never into it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.errors import InputError
from safefly.radar.scan import RADAR_MODES, RadarScan


@dataclass(frozen=True)
class SensorReadings:
    """What the constraint builders need from one scan, per sensor (shape (n,) each).

    Attributes
    ----------
    mode : str
        Scan output level.
    ranges : ndarray
        Range used for the sector cone [m]; ``inf`` = no sector row.
    widen_range : ndarray
        Range used to widen the cone by ``asin(radius / d)`` [m].
    stop : ndarray
        Stopping speed of the sector cone [m/s] (``inf`` = unconstrained).
    fault : ndarray of bool
        Sensor is dead or stale.
    use_targets : ndarray of bool
        ``targets`` mode: the sensor's rows come from its target list.
    """

    mode: str
    ranges: np.ndarray
    widen_range: np.ndarray
    stop: np.ndarray
    fault: np.ndarray
    use_targets: np.ndarray


def check_scan(scan: RadarScan) -> None:
    """Raise :class:`InputError` naming what is wrong with ``scan``'s shapes or values."""
    _check_scan(scan)


def _shape(arr: object) -> tuple[int, ...]:
    return arr.shape if isinstance(arr, np.ndarray) else np.shape(arr)


def _check_scan(scan: RadarScan) -> tuple[np.ndarray, np.ndarray]:
    """:func:`check_scan`; returns ``(ranges, ages)`` as float arrays, shape (n,) each."""
    if not isinstance(scan, RadarScan):
        raise InputError(f"radar scan must be a RadarScan, got {type(scan).__name__}")
    mode = scan.mode
    if mode not in RADAR_MODES:
        raise InputError(f"unknown radar mode {mode!r}; expected one of {RADAR_MODES}")
    n = len(scan.sensors)
    if n == 0:
        raise InputError("radar scan has no sensors")
    want = (n,)
    if (
        _shape(scan.detected) != want
        or _shape(scan.ranges) != want
        or _shape(scan.stamps) != want
        or _shape(scan.healthy) != want
    ):
        for name in ("detected", "ranges", "stamps", "healthy"):
            shape = _shape(getattr(scan, name))
            if shape != want:
                raise InputError(
                    f"radar scan field {name!r} has shape {shape}, expected ({n},) "
                    f"(one entry per sensor)"
                )
    R = scan.rotation
    if _shape(R) != (3, 3):
        raise InputError(f"radar scan rotation must be a finite (3, 3) matrix, got {np.shape(R)}")
    # A sum is finite iff every entry is (entries near 1e308 count as not finite).
    if not math.isfinite(sum(np.asarray(R, dtype=float).ravel().tolist())):
        raise InputError(f"radar scan rotation must be a finite (3, 3) matrix, got {np.shape(R)}")
    if not math.isfinite(scan.t):
        raise InputError(f"radar scan time t = {scan.t} is not finite")
    ages = scan.t - np.asarray(scan.stamps, dtype=float)
    if math.isnan(ages.sum()) and np.isnan(ages).any():  # cheap test first (+inf - inf)
        raise InputError("radar scan stamps contain NaN")
    ranges = np.asarray(scan.ranges, dtype=float)
    low = min(ranges.tolist())
    if low < 0 or (low != low and (ranges < 0).any()):  # min() may stop at a NaN
        bad = [scan.sensors[i].name for i in np.flatnonzero(ranges < 0)]
        raise InputError(f"negative radar range for sensor(s) {bad}")
    if mode == "targets":
        _check_targets(scan, n)
    return ranges, ages


def _check_targets(scan: RadarScan, n: int) -> None:
    if len(scan.targets) != n:
        raise InputError(
            f"targets mode: scan.targets has {len(scan.targets)} entries, expected {n}"
        )
    for i, tg in enumerate(scan.targets):
        tg = np.asarray(tg, dtype=float)
        if tg.size == 0:
            continue
        if tg.ndim != 2 or tg.shape[1] != 4:
            raise InputError(
                f"targets of sensor {scan.sensors[i].name!r} have shape {tg.shape}, "
                "expected (k, 4) [range, ux, uy, uz]"
            )
        if not np.all(np.isfinite(tg)) or np.any(tg[:, 0] < 0):
            raise InputError(
                f"targets of sensor {scan.sensors[i].name!r} contain NaN/inf or a negative range"
            )
        if np.any(np.linalg.norm(tg[:, 1:], axis=1) < 1e-9):
            raise InputError(f"targets of sensor {scan.sensors[i].name!r}: zero direction")


def read_scan(
    scan: RadarScan,
    d_safe: float,
    radius: float,
    a_brake: float,
    t_delay: float,
    stale_timeout: float,
) -> SensorReadings:
    """Validate ``scan`` and compute each sensor's effective reading.

    Parameters
    ----------
    scan : RadarScan
        The scan (n sensors).
    d_safe, radius : float
        Clearance to keep and body radius [m].
    a_brake : float
        Trusted deceleration [m/s²].
    t_delay : float
        Reaction delay [s].
    stale_timeout : float
        Readings older than this are stale [s].

    Returns
    -------
    SensorReadings

    Raises
    ------
    InputError
        Inconsistent array lengths, negative ranges, unknown mode, or a NaN range in
        ``range``/``targets`` mode for a healthy, fresh sensor.
    """
    ranges, ages = _check_scan(scan)
    n = len(scan.sensors)
    mode = scan.mode
    # Per-sensor work on Python floats: for n ≈ 8 this is several times cheaper than a
    # dozen numpy calls on tiny arrays (same formulas as :func:`stopping_speed`).
    age_l = ages.tolist()
    healthy_l = np.asarray(scan.healthy, dtype=bool).tolist()
    fault_l = [not h or a > stale_timeout for h, a in zip(healthy_l, age_l, strict=True)]
    d_block = d_safe + radius
    at = a_brake * t_delay
    at2, two_a = at * at, 2.0 * a_brake
    if mode == "boolean":
        det_l = np.asarray(scan.detected, dtype=bool).tolist()
        blocked = [d or f for d, f in zip(det_l, fault_l, strict=True)]
        eff_l = [d_block if b else math.inf for b in blocked]
        stop_l = [0.0 if b else math.inf for b in blocked]
    else:
        eff_l, stop_l, nan_bad = [], [], []
        for i, (r, f) in enumerate(zip(ranges.tolist(), fault_l, strict=True)):
            if f:
                eff_l.append(d_block)
                stop_l.append(0.0)
                continue
            if r != r:
                nan_bad.append(scan.sensors[i].name)
            eff_l.append(r)
            room = r - d_block
            stop_l.append(max(math.sqrt(at2 + two_a * room) - at, 0.0) if room > 0 else 0.0)
        if nan_bad:
            raise InputError(f"NaN range in {mode!r} mode for healthy, fresh sensor(s) {nan_bad}")
    fault = np.array(fault_l, dtype=bool)
    eff = np.array(eff_l)
    stop = np.array(stop_l)
    if mode == "targets":
        has = np.array([np.asarray(tg).size > 0 for tg in scan.targets], dtype=bool)
        use_targets = has & ~fault
        if use_targets.any():
            stop = np.where(use_targets, np.inf, stop)
    else:
        use_targets = np.zeros(n, dtype=bool)
    return SensorReadings(mode, eff, eff, stop, fault, use_targets)
