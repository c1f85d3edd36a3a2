"""The radar scan value: what one tick of the radar array hands to the filter.

Geometry of a sensor (a *sector*): a convex pyramid with its apex at the drone's
centre, bounded by two azimuth half-planes at ``±half_width`` around the
boresight and two elevation planes at ``±half_height`` measured in the vertical
plane through the boresight. For the up/down sensors the same pyramid is built
around a vertical boresight (``half_width`` and ``half_height`` then both act as
half-angles about the boresight). All directions are in the **body** frame; the
scan carries the body-to-world rotation at which it was taken so consumers can
rotate sectors into the world frame.

Output levels (``mode``):

* ``"boolean"`` – ``detected[i]`` only; ``ranges`` is all ``nan``;
* ``"range"``   – ``ranges[i]`` is the distance [m] from the drone's centre to
  the nearest surface inside sector ``i`` (``inf`` if none within ``max_range``);
* ``"targets"`` – as ``"range"`` plus ``targets[i]``: an array (k, 4) of
  detections ``[range, ux, uy, uz]`` (range in m, unit direction in body frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from safefly.errors import InputError

RADAR_MODES = ("boolean", "range", "targets")


@dataclass(frozen=True)
class SensorSpec:
    """One radar sensor of the array.

    Attributes
    ----------
    name : str
        E.g. ``"s1"`` … ``"s6"``, ``"up"``, ``"down"``.
    boresight : ndarray, shape (3,)
        Unit vector of the sensor axis in the body frame.
    half_width : float
        Azimuthal half-angle [rad] (30° for the six 60° sectors).
    half_height : float
        Elevation half-angle [rad] (default 15°).
    max_range : float
        Detection range [m] (default 5.0).

    Raises
    ------
    InputError
        A boresight that is not 3 finite numbers of positive length, half-angles
        outside ``(0, π/2)`` or a non-positive or non-finite ``max_range``. The
        boresight is stored as a read-only unit vector, so a spec cannot change in place.
    """

    name: str
    boresight: np.ndarray
    half_width: float
    half_height: float
    max_range: float

    def __post_init__(self) -> None:
        try:
            b = np.array(self.boresight, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise InputError(f"sensor {self.name!r}: boresight must be 3 numbers") from exc
        norm = float(np.linalg.norm(b)) if b.shape == (3,) else math.nan
        if not (math.isfinite(norm) and norm > 1e-9):
            raise InputError(
                f"sensor {self.name!r}: boresight must be 3 finite numbers of non-zero "
                f"length, got {self.boresight!r}"
            )
        b /= norm
        b.setflags(write=False)
        object.__setattr__(self, "boresight", b)
        for key in ("half_width", "half_height", "max_range"):
            val = getattr(self, key)
            try:
                val = float(val)
            except (TypeError, ValueError) as exc:
                raise InputError(f"sensor {self.name!r}: {key} must be a number") from exc
            high = math.inf if key == "max_range" else math.pi / 2
            if not (0.0 < val < high):
                raise InputError(f"sensor {self.name!r}: {key} must be in (0, {high:g}), got {val}")
            object.__setattr__(self, key, val)


@dataclass(frozen=True)
class RadarScan:
    """One scan of the whole array.

    Attributes
    ----------
    t : float
        Time the scan was assembled [s].
    mode : str
        One of :data:`RADAR_MODES`.
    sensors : tuple of SensorSpec
        The array geometry, length ``n``.
    rotation : ndarray, shape (3, 3)
        Body-to-world rotation at scan time.
    detected : ndarray of bool, shape (n,)
        Something is inside sensor ``i`` within its range.
    ranges : ndarray, shape (n,)
        Nearest range per sensor [m]; ``inf`` = nothing seen, ``nan`` = not measured
        (boolean mode).
    stamps : ndarray, shape (n,)
        Time each sensor's reading was taken [s] (older than ``t`` when stale).
    healthy : ndarray of bool, shape (n,)
        ``False`` for a sensor that reported a fault (dead sector).
    targets : tuple of ndarray
        ``targets`` mode only: per sensor an array (k, 4) ``[range, ux, uy, uz]``
        (body frame); empty tuple otherwise.
    """

    t: float
    mode: str
    sensors: tuple[SensorSpec, ...]
    rotation: np.ndarray
    detected: np.ndarray
    ranges: np.ndarray
    stamps: np.ndarray
    healthy: np.ndarray
    targets: tuple[np.ndarray, ...] = field(default_factory=tuple)

    @property
    def n(self) -> int:
        """Number of sensors."""
        return len(self.sensors)

    def ages(self) -> np.ndarray:
        """Age of each sensor's reading at scan time [s], shape (n,)."""
        return self.t - self.stamps
