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
from safefly.scenarios import simulator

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


@pytest.fixture
def fly_recording() -> Callable[..., tuple[Any, list[tuple[float, Any]]]]:
    """``fly_recording(scenario) -> (log, results)``: fly ``scenario`` closed loop and keep
    every :class:`~safefly.filter.FilterResult` of its controller's radar filter with the
    scan time, ``results = [(t, result), ...]``."""

    def fly(scenario: Any) -> tuple[Any, list[tuple[float, Any]]]:
        sim = simulator(scenario)
        filt = sim.controller.filter
        inner = filt.filter
        results: list[tuple[float, Any]] = []

        def recorded(cmd: Any, scan: RadarScan, *args: Any, **kw: Any) -> Any:
            res = inner(cmd, scan, *args, **kw)
            results.append((float(scan.t), res))
            return res

        filt.filter = recorded
        return sim.run(), results

    return fly
