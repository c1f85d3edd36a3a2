"""Checking a radar scan and turning it into per-sensor stopping speeds.

Two kinds of bad data are told apart:

* **programmer errors** raise :class:`~safefly.errors.InputError` naming the field: a
  value that is not a :class:`RadarScan`, an unknown mode, fields of the wrong shape, a
  ``rotation`` that is not a rotation (:func:`~safefly.radar.scan.check_rotation`), a
  non-finite scan time, target arrays not of shape (k, 4);
* **sensor content in flight** never raises: a sensor that is dead (``healthy=False``),
  stale (``scan.t − stamp > stale_timeout``), stamped in the future or earlier than its
  previous reading, stamped NaN, or that reports a NaN or negative range or a non-finite
  target is *faulty*. A faulty sensor is blocked at the closest range the filter
  respects (``d_safe + radius``): stopping speed 0 over its cone, so the drone may still
  move away from it or sideways, never into it. :attr:`SensorReadings.reasons` says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.braking_law import BrakingLaw, stop_speed
from safefly.errors import InputError
from safefly.jit import jit, kernel_array
from safefly.radar.scan import RADAR_MODES, RadarScan, check_rotation

#: A stamp up to this far after ``scan.t`` is not "in the future" (clock rounding) [s].
FUTURE_TOL = 1e-6


@dataclass(frozen=True)
class ScanCheck:
    """A scan's shapes checked and each sensor's content judged (shape (n,) each).

    Attributes
    ----------
    rotation : ndarray, shape (3, 3)
        ``scan.rotation`` as a checked float array.
    ranges : ndarray
        ``scan.ranges`` as floats [m] (``nan`` in boolean mode).
    ages : ndarray
        ``scan.t − stamps`` [s].
    fault : ndarray of bool
        The sensor's reading cannot be used this tick.
    reasons : tuple of str
        Per sensor ``""`` or why it is faulty (``"dead"``, ``"stale"``, ``"future stamp"``,
        ``"stamp went back"``, ``"nan stamp"``, ``"bad range"``, ``"bad target"``).
    """

    rotation: np.ndarray
    ranges: np.ndarray
    ages: np.ndarray
    fault: np.ndarray
    reasons: tuple[str, ...]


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
        Sensor is faulty (see the module doc); blocked at ``d_safe + radius``.
    use_targets : ndarray of bool
        ``targets`` mode: the sensor has target rows.
    folded : ndarray of bool
        ``targets`` mode: the sensor reported more targets than it has row slots; the
        targets beyond the slots are covered by its sector cone at the nearest of their
        ranges.
    reasons : tuple of str
        Per sensor ``""`` or why it is faulty.
    law : BrakingLaw
        The law the stopping speeds come from.
    """

    mode: str
    ranges: np.ndarray
    widen_range: np.ndarray
    stop: np.ndarray
    fault: np.ndarray
    use_targets: np.ndarray
    folded: np.ndarray
    reasons: tuple[str, ...]
    law: BrakingLaw


def _shape(arr: object) -> tuple[int, ...]:
    return arr.shape if isinstance(arr, np.ndarray) else np.shape(arr)


def check_scan(
    scan: RadarScan,
    stale_timeout: float = math.inf,
    prev_stamps: np.ndarray | None = None,
) -> ScanCheck:
    """Check ``scan``'s shapes (raising) and judge each sensor's content (never raising).

    Parameters
    ----------
    scan : RadarScan
        The scan (n sensors).
    stale_timeout : float
        Readings older than this are stale [s].
    prev_stamps : ndarray, shape (n,), optional
        The stamps of the previous scan of the same array: a stamp earlier than its
        previous one is a fault.

    Returns
    -------
    ScanCheck

    Raises
    ------
    InputError
        Programmer errors only (see the module doc).
    """
    if not isinstance(scan, RadarScan):
        raise InputError(f"radar scan must be a RadarScan, got {type(scan).__name__}")
    mode = scan.mode
    if mode not in RADAR_MODES:
        raise InputError(f"unknown radar mode {mode!r}; expected one of {RADAR_MODES}")
    n = len(scan.sensors)
    if n == 0:
        raise InputError("radar scan has no sensors")
    want = (n,)
    for name in ("detected", "ranges", "stamps", "healthy"):
        shape = _shape(getattr(scan, name))
        if shape != want:
            raise InputError(
                f"radar scan field {name!r} has shape {shape}, expected ({n},) "
                f"(one entry per sensor)"
            )
    rotation = check_rotation(scan.rotation)
    try:
        t = float(scan.t)
    except (TypeError, ValueError) as exc:
        raise InputError(f"radar scan time t must be a number, got {scan.t!r}") from exc
    if not math.isfinite(t):
        raise InputError(f"radar scan time t = {scan.t} is not finite")
    try:
        stamps = np.asarray(scan.stamps, dtype=float)
        ranges = np.asarray(scan.ranges, dtype=float)
        healthy = np.asarray(scan.healthy, dtype=bool)
    except (TypeError, ValueError) as exc:
        raise InputError(f"radar scan stamps, ranges and healthy must be numeric: {exc}") from exc
    if mode == "targets" and len(scan.targets) != n:
        raise InputError(
            f"targets mode: scan.targets has {len(scan.targets)} entries, expected {n}"
        )
    prev = _NO_STAMPS if prev_stamps is None else kernel_array(prev_stamps)
    ages = np.empty(n)
    codes = np.zeros(n, dtype=np.int64)
    bad = _judge_sensors(
        t,
        kernel_array(stamps),
        kernel_array(ranges),
        kernel_array(healthy, np.bool_),
        prev if len(prev) == n else _NO_STAMPS,
        float(stale_timeout),
        mode != "boolean",
        ages,
        codes,
    )
    reasons = [FAULT_REASONS[c] for c in codes.tolist()] if bad else [""] * n
    if mode == "targets" and not _all_targets_good(scan.targets):
        for i, tg in enumerate(scan.targets):
            if not reasons[i] and _bad_targets(tg, scan.sensors[i].name):
                reasons[i] = "bad target"
    fault = np.array([bool(r) for r in reasons]) if any(reasons) else np.zeros(n, dtype=bool)
    return ScanCheck(rotation, ranges, ages, fault, tuple(reasons))


#: Why a sensor is faulty, by the code :func:`_judge_sensors` gives it (0: it is not).
FAULT_REASONS = ("", "dead", "nan stamp", "future stamp", "stamp went back", "stale", "bad range")
_NO_STAMPS = np.zeros(0)


@jit
def _judge_sensors(
    t: float,
    stamps: np.ndarray,
    ranges: np.ndarray,
    healthy: np.ndarray,
    prev: np.ndarray,
    stale_timeout: float,
    check_ranges: bool,
    ages: np.ndarray,
    codes: np.ndarray,
) -> bool:
    """Each sensor's fault, compiled: ``ages = t − stamps`` and ``codes`` (n,) the index
    into :data:`FAULT_REASONS` of the first that applies (dead, a NaN stamp, a stamp more
    than :data:`FUTURE_TOL` after ``t``, earlier than ``prev`` (when ``prev`` has one entry
    per sensor), older than ``stale_timeout``, with ``check_ranges`` a NaN or negative
    range); returns whether any sensor is faulty."""
    n = len(stamps)
    compare = len(prev) == n
    bad = False
    for i in range(n):
        st = stamps[i]
        a = t - st
        ages[i] = a
        if not healthy[i]:
            c = 1
        elif st != st:
            c = 2
        elif a < -FUTURE_TOL:
            c = 3
        elif compare and st < prev[i]:
            c = 4
        elif a > stale_timeout:
            c = 5
        elif check_ranges and not ranges[i] >= 0.0:
            c = 6
        else:
            c = 0
        codes[i] = c
        bad = bad or c > 0
    return bad


#: :func:`_plausible_targets` takes values below this in magnitude, so that no sum of a
#: scan's targets overflows.
_TARGET_BOUND = 1e290


def _all_targets_good(targets: tuple) -> bool:
    """True when every sensor's targets are a float64 (k, 4) ndarray that
    :func:`_bad_targets` passes (one compiled pass over all of them; False: look per
    sensor)."""
    arrays = []
    for tg in targets:
        if type(tg) is not np.ndarray:
            return False
        if tg.size:
            if tg.ndim != 2 or tg.shape[1] != 4 or tg.dtype != np.float64:
                return False
            arrays.append(tg)
    if not arrays:
        return True
    arr = np.concatenate(arrays) if len(arrays) > 1 else kernel_array(arrays[0])
    return _plausible_targets(arr, _TARGET_BOUND)


@jit
def _plausible_targets(arr: np.ndarray, bound: float) -> bool:
    """True when every row ``[range, ux, uy, uz]`` of ``arr`` (k, 4) has ``0 ≤ range`` and
    every value below ``bound`` in magnitude (so no sum of them overflows), and a direction
    of squared length ≥ 2e-18: twice :func:`_bad_targets`' limit, so that its summation
    order cannot turn the verdict."""
    for k in range(arr.shape[0]):
        r, x, y, z = arr[k, 0], arr[k, 1], arr[k, 2], arr[k, 3]
        if not (0.0 <= r < bound and abs(x) < bound and abs(y) < bound and abs(z) < bound):
            return False  # NaN fails too
        if not x * x + y * y + z * z >= 2e-18:
            return False
    return True


def _bad_targets(tg: object, name: str) -> bool:
    """True for non-finite values, negative ranges or zero directions (sensor content).

    Raises
    ------
    InputError
        The array is not of shape (k, 4) (a programmer error).
    """
    arr = np.asarray(tg, dtype=float)
    if arr.size == 0:
        return False
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise InputError(
            f"targets of sensor {name!r} have shape {arr.shape}, expected (k, 4) "
            "[range, ux, uy, uz]"
        )
    if not math.isfinite(float(arr.sum())) or float(arr[:, 0].min()) < 0.0:
        return True
    return bool((np.einsum("kc,kc->k", arr[:, 1:], arr[:, 1:]) < 1e-18).any())


def read_scan(
    scan: RadarScan,
    d_safe: float,
    radius: float,
    a_brake: float,
    t_delay: float,
    stale_timeout: float,
    *,
    max_targets: int | None = None,
    checked: ScanCheck | None = None,
    ranges: np.ndarray | None = None,
    sector: np.ndarray | None = None,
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
    max_targets : int, optional
        ``targets`` mode: row slots per sensor; targets beyond them fold into the sector
        cone (:attr:`SensorReadings.folded`). None: no limit.
    checked : ScanCheck, optional
        :func:`check_scan` of this scan, when the caller already has it.
    ranges : ndarray, shape (n,), optional
        Ranges to use instead of ``checked.ranges`` (e.g. a detection memory's) [m].
    sector : ndarray of bool, shape (n,), optional
        ``targets`` mode: sensors whose sector cone is kept besides their target rows.

    Returns
    -------
    SensorReadings

    Raises
    ------
    InputError
        Programmer errors (see :func:`check_scan`).
    """
    chk = check_scan(scan, stale_timeout) if checked is None else checked
    rng = chk.ranges if ranges is None else ranges
    n = len(scan.sensors)
    mode = scan.mode
    law = BrakingLaw.shared(d_safe, radius, a_brake, t_delay)
    fault = chk.fault
    eff, stop = np.empty(n), np.empty(n)
    detected = kernel_array(scan.detected, np.bool_) if mode == "boolean" else fault
    _effective(
        kernel_array(rng),
        kernel_array(fault, np.bool_),
        detected,
        mode == "boolean",
        law.standoff,
        2.0 * law.a_brake,
        law.a_brake * law.t_delay,
        eff,
        stop,
    )
    if mode == "targets":
        fault_l = fault.tolist()
        counts = [0 if f else len(tg) for tg, f in zip(scan.targets, fault_l, strict=True)]
        keep_l = [False] * n if sector is None else np.asarray(sector, dtype=bool).tolist()
        folded_l = [False] * n
        if max_targets is not None:
            for i, c in enumerate(counts):
                if c > max_targets:  # the nearest beyond the slots bounds all of them
                    far = np.sort(np.asarray(scan.targets[i], dtype=float)[:, 0])[max_targets]
                    if not keep_l[i] or far < eff[i]:
                        eff[i] = float(far)
                        stop[i] = law.speed_at(float(far))
                    folded_l[i] = True
        for i, c in enumerate(counts):
            if c and not keep_l[i] and not folded_l[i]:
                stop[i] = math.inf
        use_targets = np.array(counts, dtype=bool)
        folded = np.array(folded_l, dtype=bool)
    else:
        use_targets, folded = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    return SensorReadings(mode, eff, eff, stop, fault, use_targets, folded, chk.reasons, law)


@jit
def _effective(
    ranges: np.ndarray,
    fault: np.ndarray,
    detected: np.ndarray,
    boolean: bool,
    standoff: float,
    two_a: float,
    at: float,
    eff: np.ndarray,
    stop: np.ndarray,
) -> None:
    """Each sensor's effective range ``eff`` [m] and stopping speed ``stop`` [m/s] (n,),
    compiled. A faulty sensor, a NaN range, or with ``boolean`` a detection: blocked at
    ``standoff`` (speed 0); a boolean sensor with nothing detected: ``inf``; else the range
    and :meth:`~safefly.braking_law.BrakingLaw.speeds_at` of it."""
    for i in range(len(eff)):
        if boolean:
            blocked = detected[i] or fault[i]
            eff[i] = standoff if blocked else np.inf
            stop[i] = 0.0 if blocked else np.inf
            continue
        r = ranges[i]
        d = standoff if fault[i] or not r >= 0.0 else r
        eff[i] = d
        stop[i] = stop_speed(d, standoff, two_a, at)
