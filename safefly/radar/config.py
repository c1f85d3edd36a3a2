"""Radar array configuration, fault configuration and the sensor layout."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.errors import ConfigError
from safefly.radar.scan import RADAR_MODES, SensorSpec


def _finite(
    value: object,
    what: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{what} must be a number, got {value!r}") from exc
    if not math.isfinite(out):
        raise ConfigError(f"{what} must be finite, got {value!r}")
    if low is not None and (out < low or (low_open and out == low)):
        raise ConfigError(f"{what} must be {'>' if low_open else '>='} {low}, got {out}")
    if high is not None and (out > high or (high_open and out == high)):
        raise ConfigError(f"{what} must be {'<' if high_open else '<='} {high}, got {out}")
    return out


@dataclass(frozen=True)
class RadarConfig:
    """Geometry and output level of the radar array.

    Attributes
    ----------
    mode : {"boolean", "range", "targets"}
        Output level (see :mod:`safefly.radar.scan`).
    n_sectors : int
        Number of horizontal sectors (>= 3); sector ``k`` looks along body
        azimuth ``k·2π/n_sectors`` (k = 0 forward, counter-clockwise from above)
        and covers ``±π/n_sectors`` (±30° for the thesis' six).
    half_height : float
        Vertical half-angle of the horizontal sectors [rad], in (0, π/2) (default 15°).
    max_range : float
        Detection range [m] (default 5.0).
    rate : float
        Scan rate [Hz] (default 20.0); informative for the simulator.
    up_down : bool
        Add an up- and a down-looking sensor.
    up_down_half_angle : float
        Half-angle of the up/down pyramids about their vertical boresight [rad]
        (default 30°).
    max_targets : int
        ``targets`` mode: at most this many detections per sensor (>= 1).
    """

    mode: str = "range"
    n_sectors: int = 6
    half_height: float = math.radians(15.0)
    max_range: float = 5.0
    rate: float = 20.0
    up_down: bool = False
    up_down_half_angle: float = math.radians(30.0)
    max_targets: int = 3

    def __post_init__(self) -> None:
        if self.mode not in RADAR_MODES:
            raise ConfigError(f"RadarConfig.mode must be one of {RADAR_MODES}, got {self.mode!r}")
        if isinstance(self.n_sectors, bool) or not isinstance(self.n_sectors, int | np.integer):
            raise ConfigError(f"RadarConfig.n_sectors must be an int, got {self.n_sectors!r}")
        if self.n_sectors < 3:
            raise ConfigError(f"RadarConfig.n_sectors must be >= 3, got {self.n_sectors}")
        half = math.pi / 2
        for name in ("half_height", "up_down_half_angle"):
            object.__setattr__(
                self,
                name,
                _finite(
                    getattr(self, name),
                    f"RadarConfig.{name}",
                    low=0.0,
                    high=half,
                    low_open=True,
                    high_open=True,
                ),
            )
        object.__setattr__(
            self,
            "max_range",
            _finite(self.max_range, "RadarConfig.max_range", low=0.0, low_open=True),
        )
        object.__setattr__(
            self, "rate", _finite(self.rate, "RadarConfig.rate", low=0.0, low_open=True)
        )
        if not isinstance(self.up_down, bool):
            raise ConfigError(f"RadarConfig.up_down must be a bool, got {self.up_down!r}")
        if isinstance(self.max_targets, bool) or not isinstance(self.max_targets, int | np.integer):
            raise ConfigError(f"RadarConfig.max_targets must be an int, got {self.max_targets!r}")
        if self.max_targets < 1:
            raise ConfigError(f"RadarConfig.max_targets must be >= 1, got {self.max_targets}")

    @property
    def n_sensors(self) -> int:
        """Total number of sensors (sectors plus up/down)."""
        return self.n_sectors + (2 if self.up_down else 0)


@dataclass(frozen=True)
class RadarFaults:
    """Seeded noise and fault models of the radar array (defaults: a perfect sensor).

    Attributes
    ----------
    noise_std : float
        Gaussian range noise, standard deviation [m].
    angle_std : float
        ``targets`` mode: angular noise of each detection's direction,
        standard deviation per axis [rad].
    p_miss : float
        Probability that a sensor misses a real detection in one scan.
    p_false : float
        Probability that a sensor reports a spurious return in one scan
        (uniform range in ``(0, max_range]``, random direction in its FOV).
    p_outlier : float
        Probability that a detected range jumps by ``±outlier_magnitude``.
    outlier_magnitude : float
        Size of an outlier jump [m].
    dead : tuple of int
        Indices of dead sensors (healthy False, nothing detected, range nan).
    stale : tuple of int
        Indices of sensors whose reading freezes once ``t >= stale_after``.
    stale_after : float
        Time the stale sensors freeze [s].
    p_burst : float
        Probability per sensor and scan that a burst of missed detections starts.
    burst_len : int
        Scans a miss burst lasts (>= 1): the sensor reports nothing while it lasts.
    p_dropout : float
        Probability per scan that a dropout starts: the sensor (or, with
        ``dropout_all``, the whole array) delivers no new frame for ``dropout_s``; its
        last reading and stamp are repeated, so the scan shows it stale.
    dropout_s : float
        Length of a dropout [s] (> 0).
    dropout_all : bool
        A dropout takes the whole array (True) or one random sensor (False).
    seed : int
        Seed of the array's random generator.
    """

    noise_std: float = 0.0
    angle_std: float = 0.0
    p_miss: float = 0.0
    p_false: float = 0.0
    p_outlier: float = 0.0
    outlier_magnitude: float = 1.0
    dead: tuple[int, ...] = ()
    stale: tuple[int, ...] = ()
    stale_after: float = 0.0
    p_burst: float = 0.0
    burst_len: int = 1
    p_dropout: float = 0.0
    dropout_s: float = 1.0
    dropout_all: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("noise_std", "angle_std", "outlier_magnitude", "stale_after"):
            object.__setattr__(
                self, name, _finite(getattr(self, name), f"RadarFaults.{name}", low=0.0)
            )
        for name in ("p_miss", "p_false", "p_outlier", "p_burst", "p_dropout"):
            object.__setattr__(
                self, name, _finite(getattr(self, name), f"RadarFaults.{name}", low=0.0, high=1.0)
            )
        for name in ("dead", "stale"):
            raw = getattr(self, name)
            try:
                items = tuple(raw)
            except TypeError as exc:
                raise ConfigError(f"RadarFaults.{name} must be a tuple of ints") from exc
            for i in items:
                if isinstance(i, bool) or not isinstance(i, int | np.integer) or i < 0:
                    raise ConfigError(f"RadarFaults.{name} must hold ints >= 0, got {i!r}")
            object.__setattr__(self, name, tuple(int(i) for i in items))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer):
            raise ConfigError(f"RadarFaults.seed must be an int, got {self.seed!r}")
        bl = self.burst_len
        if isinstance(bl, bool) or not isinstance(bl, int | np.integer) or bl < 1:
            raise ConfigError(f"RadarFaults.burst_len must be an int >= 1, got {bl!r}")
        object.__setattr__(
            self,
            "dropout_s",
            _finite(self.dropout_s, "RadarFaults.dropout_s", low=0.0, low_open=True),
        )
        if not isinstance(self.dropout_all, bool):
            raise ConfigError(f"RadarFaults.dropout_all must be a bool, got {self.dropout_all!r}")

    def check(self, n_sensors: int) -> None:
        """Raise :class:`ConfigError` if a dead/stale index is not a sensor of the array."""
        for name in ("dead", "stale"):
            bad = [i for i in getattr(self, name) if i >= n_sensors]
            if bad:
                raise ConfigError(
                    f"RadarFaults.{name} has sensor indices {bad} but the array has "
                    f"{n_sensors} sensors (0..{n_sensors - 1})"
                )


def sensor_specs(config: RadarConfig) -> tuple[SensorSpec, ...]:
    """The sensors of the array: ``s1`` … ``sN`` around, then ``up`` and ``down``.

    Sector ``k`` (name ``s{k+1}``) has boresight at body azimuth ``k·2π/N``.
    """
    half_width = math.pi / config.n_sectors
    specs = []
    for k in range(config.n_sectors):
        az = 2.0 * math.pi * k / config.n_sectors
        bore = np.array([math.cos(az), math.sin(az), 0.0])
        bore.setflags(write=False)
        specs.append(
            SensorSpec(f"s{k + 1}", bore, half_width, config.half_height, config.max_range)
        )
    if config.up_down:
        for name, z in (("up", 1.0), ("down", -1.0)):
            bore = np.array([0.0, 0.0, z])
            bore.setflags(write=False)
            ang = config.up_down_half_angle
            specs.append(SensorSpec(name, bore, ang, ang, config.max_range))
    return tuple(specs)
