"""Range messages (``OBSTACLE_DISTANCE``, ``DISTANCE_SENSOR``) as plain values and sensors.

No pymavlink here: these functions take and return the messages' fields, so the mapping
onto safefly's :class:`~safefly.radar.scan.SensorSpec` geometry is testable on its own.

``OBSTACLE_DISTANCE`` (72 ``uint16`` bins, centimetres): bin ``i`` is centred on the
clockwise angle ``angle_offset + i·increment`` [deg] from forward (``MAV_FRAME_BODY_FRD``)
or from north (``MAV_FRAME_GLOBAL``, ``MAV_FRAME_LOCAL_NED``) and is ``|increment|`` wide;
``increment_f`` (float) replaces ``increment`` (integer) when non-zero, and a negative
``increment_f`` runs counter-clockwise. Only the first ``min(72, ⌊360/|increment|⌋)``
bins describe directions. Per bin: ``max_distance + 1`` (or more) = nothing seen (range
``inf``), ``UINT16_MAX`` = unknown (a *fault*: the filter treats it as blocked), any other
value is the range in cm (values below ``min_distance`` are kept: something is close).

``DISTANCE_SENSOR``: one range along ``orientation`` (``MAV_SENSOR_ORIENTATION``: the
rotation of the sensor's axis from body forward, yaw clockwise in FRD, so ``YAW_90`` looks
right and ``YAW_270`` left; ``PITCH_90`` up, ``PITCH_270`` down); ``current_distance``
above ``max_distance`` = nothing seen; ``signal_quality == 1`` (invalid) = fault.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.errors import InputError
from safefly.radar.scan import SensorSpec

UINT16_MAX = 65535
"""``OBSTACLE_DISTANCE`` bin value: unknown / not used."""
N_BINS = 72
"""Bins in one ``OBSTACLE_DISTANCE`` message."""
MAV_FRAME_GLOBAL = 0
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
WORLD_FRAMES = (MAV_FRAME_GLOBAL, MAV_FRAME_LOCAL_NED)
"""Frames whose bin angles are measured from north."""
ROTATION_PITCH_180 = 12
ROTATION_PITCH_90 = 24
ROTATION_PITCH_270 = 25
SIGNAL_INVALID = 1


@dataclass(frozen=True)
class ObstacleBins:
    """The directions and readings of one ``OBSTACLE_DISTANCE`` message.

    Attributes
    ----------
    azimuth : ndarray, shape (n,)
        Centre of each used bin, counter-clockwise from body x (``body``) or world x
        (``world``) [rad], in (−π, π].
    width : float
        Angular width of every bin [rad].
    ranges : ndarray, shape (n,)
        Range [m]; ``inf`` = nothing seen, ``nan`` = unknown.
    min_range, max_range : float
        The sensor's ``min_distance`` and ``max_distance`` [m].
    world_frame : bool
        Angles are from north (world x) rather than from the vehicle's forward axis.
    """

    azimuth: np.ndarray
    width: float
    ranges: np.ndarray
    min_range: float
    max_range: float
    world_frame: bool

    @property
    def known(self) -> np.ndarray:
        """Bins with a reading (nothing seen counts as a reading), shape (n,)."""
        return ~np.isnan(self.ranges)


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def bin_increment(increment: int, increment_f: float) -> float:
    """The bin increment [deg, clockwise positive] (``increment_f`` wins when non-zero)."""
    inc = float(increment_f) if increment_f else float(increment)
    if not math.isfinite(inc) or inc == 0.0:
        raise InputError(f"OBSTACLE_DISTANCE increment must be non-zero, got {inc!r}")
    return inc


def used_bins(increment_deg: float) -> int:
    """How many of the 72 bins describe directions for this increment."""
    return max(1, min(N_BINS, math.floor(360.0 / abs(increment_deg) + 1e-9)))


def decode_obstacle_distance(
    distances: object,
    increment: int,
    increment_f: float,
    angle_offset: float,
    min_distance: int,
    max_distance: int,
    frame: int,
) -> ObstacleBins:
    """:class:`ObstacleBins` from the fields of an ``OBSTACLE_DISTANCE`` message.

    Raises
    ------
    InputError
        Zero increment, not 72 distances, or an unsupported ``frame``.
    """
    d = np.asarray(distances, dtype=float).reshape(-1)
    if d.size != N_BINS:
        raise InputError(f"OBSTACLE_DISTANCE distances: expected {N_BINS} bins, got {d.size}")
    if frame not in (*WORLD_FRAMES, MAV_FRAME_BODY_FRD):
        raise InputError(
            f"OBSTACLE_DISTANCE frame {frame}: supported are MAV_FRAME_GLOBAL (0), "
            "MAV_FRAME_LOCAL_NED (1) and MAV_FRAME_BODY_FRD (12)"
        )
    inc = bin_increment(increment, increment_f)
    n = used_bins(inc)
    d = d[:n]
    cw = np.radians(float(angle_offset) + inc * np.arange(n))
    ranges = d / 100.0
    ranges[d > max_distance] = np.inf
    ranges[d >= UINT16_MAX] = np.nan
    return ObstacleBins(
        azimuth=_wrap(-cw),
        width=math.radians(abs(inc)),
        ranges=ranges,
        min_range=float(min_distance) / 100.0,
        max_range=float(max_distance) / 100.0,
        world_frame=frame in WORLD_FRAMES,
    )


def encode_ranges(ranges: np.ndarray, max_distance: int) -> list[int]:
    """72 ``OBSTACLE_DISTANCE`` bin values [cm] for ``ranges`` [m] (n ≤ 72).

    A range is rounded *down* to whole cm (the reported obstacle is never farther than the
    true one); ``inf`` or beyond ``max_distance`` → ``max_distance + 1``; ``nan`` (unknown)
    and the unused tail → ``UINT16_MAX``.
    """
    r = np.asarray(ranges, dtype=float).reshape(-1)
    if r.size > N_BINS:
        raise InputError(f"OBSTACLE_DISTANCE holds at most {N_BINS} bins, got {r.size}")
    out = [UINT16_MAX] * N_BINS
    for i, value in enumerate(r.tolist()):
        if math.isnan(value):
            continue
        cm = math.floor(value * 100.0 + 1e-9) if math.isfinite(value) else max_distance + 1
        out[i] = max(0, min(cm, max_distance + 1))
    return out


@dataclass(frozen=True)
class DistanceReading:
    """One ``DISTANCE_SENSOR`` message as a value.

    Attributes
    ----------
    key : tuple of int
        ``(id, orientation)``: which sensor.
    boresight : ndarray, shape (3,)
        Sensor axis in safefly's body frame (x forward, y left, z up).
    half_width, half_height : float
        Half-angles of its field of view [rad].
    range : float
        Reading [m]; ``inf`` = nothing seen, ``nan`` = invalid.
    max_range : float
        ``max_distance`` [m].
    """

    key: tuple[int, int]
    boresight: np.ndarray
    half_width: float
    half_height: float
    range: float
    max_range: float

    @property
    def name(self) -> str:
        """Sensor name: ``up``/``down`` for id 0 looking up/down, else ``ds<id>-<orientation>``."""
        sid, ori = self.key
        if sid == 0 and ori in (ROTATION_PITCH_90, ROTATION_PITCH_270):
            return "up" if ori == ROTATION_PITCH_90 else "down"
        return f"ds{sid}-{ori}"


def orientation_boresight(orientation: int) -> np.ndarray | None:
    """Body-frame axis (x fwd, y left, z up) of a ``MAV_SENSOR_ORIENTATION``; None if unsupported.

    Supported: ``NONE`` … ``YAW_315`` (0–7, yaw ``k·45°`` clockwise), ``PITCH_180`` (12,
    back), ``PITCH_90`` (24, up), ``PITCH_270`` (25, down).
    """
    if 0 <= orientation <= 7:
        a = math.radians(45.0 * orientation)
        return np.array([math.cos(a), -math.sin(a), 0.0])
    return {
        ROTATION_PITCH_180: np.array([-1.0, 0.0, 0.0]),
        ROTATION_PITCH_90: np.array([0.0, 0.0, 1.0]),
        ROTATION_PITCH_270: np.array([0.0, 0.0, -1.0]),
    }.get(orientation)


def decode_distance_sensor(
    sensor_id: int,
    orientation: int,
    current_distance: int,
    max_distance: int,
    horizontal_fov: float,
    vertical_fov: float,
    signal_quality: int,
    default_half_angle: float,
) -> DistanceReading | None:
    """:class:`DistanceReading` from ``DISTANCE_SENSOR`` fields; None for an unsupported
    orientation. A field of view of 0 (unknown) uses ``default_half_angle`` [rad]."""
    axis = orientation_boresight(int(orientation))
    if axis is None:
        return None
    if signal_quality == SIGNAL_INVALID:
        rng = math.nan
    elif current_distance > max_distance:
        rng = math.inf
    else:
        rng = current_distance / 100.0
    hw = horizontal_fov / 2.0 if horizontal_fov > 0 else default_half_angle
    hh = vertical_fov / 2.0 if vertical_fov > 0 else default_half_angle
    return DistanceReading(
        (int(sensor_id), int(orientation)), axis, float(hw), float(hh), rng, max_distance / 100.0
    )


def bin_groups(n_bins: int, width: float, min_sector: float) -> list[range]:
    """Consecutive bins merged into one filter sensor each, so that a sensor spans at least
    ``min_sector`` [rad] (the last group may be narrower)."""
    per = max(1, math.ceil(min_sector / width - 1e-9))
    return [range(i, min(i + per, n_bins)) for i in range(0, n_bins, per)]


def bin_sensors(
    bins: ObstacleBins, azimuth_shift: float, half_height: float, min_sector: float
) -> tuple[SensorSpec, ...]:
    """One :class:`SensorSpec` per bin group (:func:`bin_groups`), body frame.

    Parameters
    ----------
    bins : ObstacleBins
        The decoded message.
    azimuth_shift : float
        Added to every bin azimuth [rad]: 0 for body-frame bins, ``−yaw`` for world-frame
        bins (turns them into the body frame).
    half_height : float
        Vertical half-angle of every bin [rad] (the message has none).
    min_sector : float
        Narrowest filter sensor [rad].
    """
    out = []
    n = bins.azimuth.size
    for k, grp in enumerate(bin_groups(n, bins.width, min_sector)):
        first, count = grp.start, len(grp)
        # consecutive bins: centre of the group = first centre + half the group's span
        step = float(_wrap(np.array(bins.azimuth[1] - bins.azimuth[0]))) if n > 1 else 0.0
        az = float(bins.azimuth[first]) + step * (count - 1) / 2.0 + azimuth_shift
        bore = np.array([math.cos(az), math.sin(az), 0.0])
        out.append(SensorSpec(f"b{k}", bore, bins.width * count / 2.0, half_height, bins.max_range))
    return tuple(out)


def group_ranges(bins: ObstacleBins, min_sector: float) -> tuple[np.ndarray, np.ndarray]:
    """Per bin group (:func:`bin_groups`): the nearest range [m] and whether every bin is known."""
    groups = bin_groups(bins.azimuth.size, bins.width, min_sector)
    r = bins.ranges
    rng = np.empty(len(groups))
    ok = np.empty(len(groups), dtype=bool)
    for k, grp in enumerate(groups):
        part = r[grp.start : grp.stop]
        known = ~np.isnan(part)
        ok[k] = bool(known.all())
        rng[k] = float(part[known].min()) if ok[k] else math.nan
    return rng, ok
