"""Suite-wide settings and fixtures.

Hypothesis draws a fixed sequence of examples (derandomized), so a run is reproducible and
a failure found once is found again. The fixtures build radar scans through the
:class:`~safefly.radar.scan.RadarScan` constructors.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import pytest
from hypothesis import settings

from safefly.radar import RadarConfig, RadarScan, SensorSpec, sensor_specs

settings.register_profile("safefly", derandomize=True)
settings.load_profile("safefly")


@pytest.fixture(scope="session")
def ring() -> tuple[SensorSpec, ...]:
    """The thesis ring (six 60° sectors, ±15°, 5 m) with 20° up/down pyramids: 8 sensors."""
    return sensor_specs(RadarConfig(up_down=True, up_down_half_angle=math.radians(20)))


@pytest.fixture
def scan_of(ring: tuple[SensorSpec, ...]) -> Callable[..., RadarScan]:
    """``scan_of(values=None, mode="range", *, sensors=ring, targets=..., **kw)``.

    ``values`` are the ranges (``range``; ``targets``: optional, checked against the
    targets) or the detections (``boolean``), a sequence or a mapping of sensor names
    (``None``: nothing seen); ``kw`` go to :meth:`RadarScan.from_ranges`,
    :meth:`~RadarScan.from_boolean` or :meth:`~RadarScan.from_targets` (``t``,
    ``rotation``, ``stamps``, ``healthy``).
    """

    def build(
        values: Any = None, mode: str = "range", *, sensors: Any = None, **kw: Any
    ) -> RadarScan:
        specs = ring if sensors is None else sensors
        if mode == "targets":
            return RadarScan.from_targets(kw.pop("targets"), specs, ranges=values, **kw)
        values = {} if values is None else values
        if mode == "boolean":
            return RadarScan.from_boolean(values, specs, **kw)
        return RadarScan.from_ranges(values, specs, **kw)

    return build
