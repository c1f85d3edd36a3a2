"""The filter as a :class:`~safefly.controller.HighLevelController`: request → safe command."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from safefly.constraints.base import Constraint
from safefly.controller import Command, Observation, TickDiagnostics
from safefly.defaults import RADIUS
from safefly.errors import ConfigError
from safefly.filter.config import FilterConfig
from safefly.filter.core import SafetyFilter
from safefly.radar.free_space import FreeSpaceConfig, FreeSpaceMemory
from safefly.radar.scan import RadarScan
from safefly.tasks.altitude import AltitudeLatch
from safefly.tasks.base import Task, TaskRow
from safefly.tasks.wall import WallDistance
from safefly.tasks.wallfollow import LaneConfig, WallFollow

WALL_FOLLOW_TASK_SLOTS = 3
"""Task slots a wall-follow needs (band, progress, exact distance)."""


@dataclass(frozen=True)
class SafetyDiagnostics(TickDiagnostics):
    """:class:`SafetyController`'s diagnostics of one tick.

    Attributes
    ----------
    derived_ranges : bool
        The boolean scan reached the filter as the free-space memory's ranges.
    memory_us : float or None
        Time the free-space memory took [µs]; None when it did not run.
    hold_z : float
        Altitude held by the altitude-hold task [m]; NaN when none is held.
    hold_soft_dropped : bool
        The hold's level could not be met exactly and was solved with free slack.
    """

    derived_ranges: bool = False
    memory_us: float | None = None
    hold_z: float = math.nan
    hold_soft_dropped: bool = False


def scenario_filter_table(scenario: Any) -> dict[str, Any]:
    """The scenario's ``[filter]`` scalars for :class:`FilterConfig`, radius from its vehicle.

    Sub-tables (``[filter.hybrid]``, ``[filter.reactive]``, …) belong to other
    controllers and are left out.

    Raises
    ------
    ConfigError
        ``[filter]`` is not a table.
    """
    raw = getattr(scenario, "filter", None) or {}
    if not isinstance(raw, Mapping):
        raise ConfigError(f"[filter] must be a table, got {type(raw).__name__}")
    table = {k: v for k, v in raw.items() if not isinstance(v, Mapping)}
    if "radius" not in table:
        table["radius"] = float(getattr(scenario, "radius", RADIUS))
    return table


def filter_config_for(config: FilterConfig, radar_mode: str) -> FilterConfig:
    """The filter's configuration for scans of ``radar_mode``.

    With ``boolean_memory`` on, ``boolean`` scans reach the filter as the free-space
    memory's conservative ranges, which already remember: the detection memory is for
    measured ranges and targets, so it is off for them.
    """
    if radar_mode == "boolean" and config.boolean_memory:
        return config.replace(persistence=False)
    return config


class SafetyController:
    """Pilot velocity (or a goal) → safe velocity command, once per high-level tick.

    Reads only ``scenario.filter`` (raw ``[filter]`` mapping), ``scenario.radar.mode``,
    ``scenario.radius`` (the vehicle's body radius, used unless ``[filter]`` sets
    ``radius``; 0.3 m when absent) and ``scenario.world.tank.size``; every other field
    defaults as in :class:`FilterConfig`, whose braking values were measured on the
    simulated vehicle.

    With ``[filter] boolean_memory = true`` (default) and a known tank, ``boolean`` scans
    go through a :class:`~safefly.radar.free_space.FreeSpaceMemory` first and reach the
    filter as conservative ``range`` scans (``SafetyDiagnostics.derived_ranges``).

    With ``[filter] hold_altitude = true`` (default) a stick pilot (no goal, no
    wall-follow) whose vertical stick is inside ``hold_deadband`` gets a level-2
    :class:`~safefly.tasks.altitude.HoldAltitude` of the altitude latched by an
    :class:`~safefly.tasks.altitude.AltitudeLatch` (``SafetyDiagnostics.hold_z``, NaN when
    nothing is held): the braking rows of a pitched body no longer make it climb or sink.
    It is level 2, so safety still wins; wall-follow runs get no hold (their three task
    slots stay theirs), and ``max_tasks = 0`` disables it.

    Parameters
    ----------
    scenario : object
        Loaded scenario with the attributes above.
    goal_gain : float
        Gain of the saturated P-law ``v = sat(k·(goal − p), v_max)`` for waypoint pilots [1/s].
    wall_gain : float
        Gain of the wall-distance task [1/s].
    constraints : sequence of Constraint
        User constraints for the filter (:class:`~safefly.constraints.Constraint`).

    Raises
    ------
    ConfigError
        Bad ``[filter]`` table (names the key).
    """

    def __init__(
        self,
        scenario: Any,
        goal_gain: float = 1.0,
        wall_gain: float = 0.8,
        constraints: Sequence[Constraint] = (),
    ) -> None:
        table = scenario_filter_table(scenario)
        # a wall-follow needs band, progress and distance rows (see WallFollow)
        table.setdefault("max_tasks", WALL_FOLLOW_TASK_SLOTS)
        self.config = FilterConfig.from_mapping(table)
        radar = getattr(scenario, "radar", None)
        self.radar_mode = getattr(radar, "mode", "range")
        self.goal_gain, self.wall_gain = float(goal_gain), float(wall_gain)
        self.filter = SafetyFilter(
            filter_config_for(self.config, self.radar_mode), constraints=constraints
        )
        self._wall: WallFollow | None = None
        tank = getattr(getattr(scenario, "world", None), "tank", None)
        self._tank_size = None if tank is None else tuple(tank.size)
        self.memory: FreeSpaceMemory | None = None
        cfg = self.config
        self.latch = AltitudeLatch(cfg.hold_deadband, cfg.hold_gain, cfg.hold_rate)

    def reset(self) -> None:
        """Forget the filter's smoothing state, the altitude latch and the free-space memory."""
        self.filter.reset()
        self._wall = None
        self.latch.reset()
        if self.memory is not None:
            self.memory.reset()

    def radar_scan(self, obs: Observation) -> tuple[RadarScan | None, float | None]:
        """The scan the filter should see this tick, and the free-space memory's time.

        A ``boolean`` scan becomes the memory's derived ``range`` scan (position from
        ``obs.state``, rotation from the scan) when ``boolean_memory`` is on and the tank
        is known; the second value is then the memory's time [µs], else None (the scan
        is returned as is).
        """
        scan = obs.scan
        if scan is None or scan.mode != "boolean" or not self.config.boolean_memory:
            return scan, None
        if self._tank_size is None:
            return scan, None
        if self.memory is None:
            cfg = self.config
            mem_cfg = FreeSpaceConfig(
                stale_timeout=cfg.stale_timeout, floor=cfg.d_safe + cfg.radius
            )
            self.memory = FreeSpaceMemory(self._tank_size, mem_cfg)
        t0 = time.perf_counter()
        derived = self.memory.update(scan, obs.state.position)
        memory_us = (time.perf_counter() - t0) * 1e6
        return derived.scan, memory_us

    def _pilot_velocity(self, obs: Observation) -> np.ndarray:
        pilot = obs.pilot
        if pilot.goal is not None:
            err = np.asarray(pilot.goal, dtype=float) - np.asarray(obs.state.position, dtype=float)
            v = self.goal_gain * err
            speed = float(np.linalg.norm(v))
            if speed > self.config.v_max:
                v *= self.config.v_max / speed
            return v
        if pilot.velocity is not None:
            return np.asarray(pilot.velocity, dtype=float)
        return np.zeros(3)

    def _hold(self, obs: Observation, v_pilot: np.ndarray) -> TaskRow | None:
        """This tick's altitude-hold row for a stick pilot, or None (see the class doc).

        Only for a stick pilot without goal and wall-follow, with ``hold_altitude`` on
        and a task slot free; otherwise the latch is forgotten, so switching back to
        the stick latches the altitude of that moment.
        """
        cfg = self.config
        pilot = obs.pilot
        if (
            not cfg.hold_altitude
            or cfg.max_tasks < 1
            or pilot.goal is not None
            or pilot.wall_side is not None
        ):
            self.latch.reset()
            return None
        return self.latch.row(float(v_pilot[2]), obs.state)

    def _tasks(self, obs: Observation, v_pilot: np.ndarray) -> list[Task]:
        side, dist = obs.pilot.wall_side, obs.pilot.wall_distance
        if side is None or dist is None:
            return []
        cfg = self.config
        if cfg.max_tasks < WALL_FOLLOW_TASK_SLOTS:  # [filter] max_tasks set low: one row
            return [WallDistance(side, dist, self.wall_gain, cfg.v_max, cfg.radius)]
        w = self._wall
        if w is None or w.side != side or w.distance != dist:
            lane = LaneConfig(d_safe=cfg.d_safe)
            w = WallFollow(side, dist, self.wall_gain, cfg.v_max, cfg.radius, lane)
            self._wall = w
        return [w.command(v_pilot)]

    def _wall_heading(self, obs: Observation, v_pilot: np.ndarray) -> float | None:
        """Heading [rad] held during a wall-follow: along the pilot's horizontal velocity.

        The wall task's side ("left"/"right") is relative to the heading, so the drone
        must not turn towards its (deviating) direction of travel while following a
        wall; None (face the direction of travel) otherwise.
        """
        if obs.pilot.wall_side is None or float(np.hypot(v_pilot[0], v_pilot[1])) < 1e-6:
            return None
        return float(np.arctan2(v_pilot[1], v_pilot[0]))

    def update(self, obs: Observation) -> Command:
        """Filter this tick's request; with no scan yet, command a stop."""
        v_pilot = self._pilot_velocity(obs)
        if obs.scan is None:
            diag = SafetyDiagnostics(
                status="no_scan",
                intervention=float(np.linalg.norm(v_pilot)),
                solve_us=0.0,
                override=True,
            )
            return Command(mode="velocity", target=np.zeros(3), diagnostics=diag)
        scan, memory_us = self.radar_scan(obs)
        hold = self._hold(obs, v_pilot)
        tasks: list[Task | TaskRow] = self._tasks(obs, v_pilot) if hold is None else [hold]
        # a stick pilot points at things; a goal's straight line is a plan (see filter())
        blind = "stop" if obs.pilot.goal is None else "slide"
        res = self.filter.filter(v_pilot, scan, obs.state, tasks, blind=blind)
        hold_z = math.nan if hold is None or self.latch.z is None else float(self.latch.z)
        return Command(
            mode="velocity",
            target=res.velocity,
            yaw=self._wall_heading(obs, v_pilot),
            diagnostics=SafetyDiagnostics(
                status=res.status.value,
                intervention=res.intervention,
                solve_us=res.solve_us,
                override=res.override,
                ttc=res.ttc,
                sensor_fault=res.sensor_fault,
                derived_ranges=memory_us is not None,
                memory_us=memory_us,
                hold_z=hold_z,
                hold_soft_dropped=any(lv.name == "tasks:soft" for lv in res.levels),
            ),
        )
