"""The latest range messages → one :class:`~safefly.radar.scan.RadarScan` per filter tick."""

from __future__ import annotations

import math

import numpy as np

from safefly.mavlink.frames import world_yaw
from safefly.mavlink.ranges import DistanceReading, ObstacleBins, bin_sensors, group_ranges
from safefly.radar.scan import RadarScan, SensorSpec


class ScanAssembler:
    """Keeps the newest ``OBSTACLE_DISTANCE`` and ``DISTANCE_SENSOR`` readings and builds scans.

    Sensors: one per ``OBSTACLE_DISTANCE`` bin group (see
    :func:`~safefly.mavlink.ranges.bin_sensors`), then one per ``DISTANCE_SENSOR``
    ``(id, orientation)`` in the order first heard. A group with an unknown bin, or an
    invalid distance reading, is an unhealthy sensor; each sensor's stamp is the time its
    message arrived, so a sensor that stops talking goes stale in the filter
    (``stale_timeout``). The sensor tuple is rebuilt only when the geometry changes (for
    world-frame bins: when the heading changes), so the filter keeps its set-up.

    Parameters
    ----------
    half_height : float
        Vertical half-angle given to every ``OBSTACLE_DISTANCE`` bin [rad].
    min_sector : float
        Narrowest filter sensor made of bins [rad].
    """

    def __init__(self, half_height: float, min_sector: float) -> None:
        self.half_height = float(half_height)
        self.min_sector = float(min_sector)
        self._bins: ObstacleBins | None = None
        self._bins_t = -math.inf
        self._ds: dict[tuple[int, int], tuple[DistanceReading, float]] = {}
        self._key: tuple | None = None
        self._sensors: tuple[SensorSpec, ...] = ()
        self.last_update = -math.inf
        """Arrival time of the newest range message [s] (``-inf`` before the first)."""

    def reset(self) -> None:
        """Forget every reading."""
        self.__init__(self.half_height, self.min_sector)  # type: ignore[misc]

    def add_bins(self, bins: ObstacleBins, now: float) -> None:
        """Take an ``OBSTACLE_DISTANCE`` reading that arrived at ``now`` [s]."""
        self._bins, self._bins_t = bins, float(now)
        self.last_update = max(self.last_update, float(now))

    def add_distance(self, reading: DistanceReading, now: float) -> None:
        """Take a ``DISTANCE_SENSOR`` reading that arrived at ``now`` [s]."""
        self._ds[reading.key] = (reading, float(now))
        self.last_update = max(self.last_update, float(now))

    def _geometry(self, shift: float) -> tuple[SensorSpec, ...]:
        b = self._bins
        bin_key = (
            None
            if b is None
            else (b.azimuth.tobytes(), b.width, b.max_range, round(shift, 9), b.world_frame)
        )
        ds_key = tuple(
            (k, r.half_width, r.half_height, r.max_range) for k, (r, _) in self._ds.items()
        )
        key = (bin_key, ds_key)
        if key != self._key:
            specs: list[SensorSpec] = []
            if b is not None:
                specs.extend(bin_sensors(b, shift, self.half_height, self.min_sector))
            for r, _ in self._ds.values():
                specs.append(
                    SensorSpec(r.name, r.boresight, r.half_width, r.half_height, r.max_range)
                )
            self._key, self._sensors = key, tuple(specs)
        return self._sensors

    def scan(self, now: float, rotation: np.ndarray) -> RadarScan | None:
        """A ``range`` scan at ``now`` [s] with body-to-world ``rotation`` (3, 3); None before
        any range message."""
        b = self._bins
        if b is None and not self._ds:
            return None
        shift = -world_yaw(rotation) if (b is not None and b.world_frame) else 0.0
        sensors = self._geometry(shift)
        ranges, healthy, stamps = [], [], []
        if b is not None:
            rng, ok = group_ranges(b, self.min_sector)
            ranges.extend(rng.tolist())
            healthy.extend(ok.tolist())
            stamps.extend([self._bins_t] * rng.size)
        for r, t in self._ds.values():
            ranges.append(r.range)
            healthy.append(not math.isnan(r.range))
            stamps.append(t)
        rng_a = np.array(ranges, dtype=float)
        ok_a = np.array(healthy, dtype=bool)
        return RadarScan(
            t=float(now),
            mode="range",
            sensors=sensors,
            rotation=np.asarray(rotation, dtype=float),
            detected=np.isfinite(rng_a) | ~ok_a,
            ranges=rng_a,
            stamps=np.array(stamps, dtype=float),
            healthy=ok_a,
        )
