"""The hybrid controller (thesis §2.2.3, §6.4): known map globally, radar filter locally.

Per tick, for a waypoint pilot:

1. the local map (:mod:`safefly.hybrid.local_map`) adds the radar readings the known map
   does not explain and forgets the ones a newer scan sees through;
2. every ``replan_period`` the straight path to the current waypoint is checked against the
   known map and the local map; when blocked, :class:`~safefly.hybrid.planner.GridPlanner`
   gives an intermediate waypoint around it (this is what undoes a head-on deadlock);
3. the reach-goal velocity toward that waypoint goes through the set-based NSB cascade
   :class:`~safefly.hybrid.global_hqp.GlobalHQP` (known primitives and the nearest local
   points are level-1 inequality tasks);
4. the result goes through the radar :class:`~safefly.filter.SafetyFilter`, which has the
   last word on anything the maps missed; the known map's rows are among its hard rows
   (:class:`~safefly.hybrid.map_rows.KnownMapRows`), so whatever it changes the command
   to keeps the mapped surfaces' limits too. With bearings (``targets`` mode) the filter gets
   the scan with the detections the known map explains removed
   (:func:`~safefly.hybrid.local_map.mask_known`): mapped surfaces are the cascade's job,
   exactly, and an unmapped object still shows as its own target behind or beside them.
   In ``range`` mode nothing is removed: a sector reports only its nearest surface, so a
   mapped wall can hide an unmapped valve just beyond it, and the filter must assume the
   worst (this is why ``range`` mode flies slowly along walls at inspection distance).

``HybridController(scenario, global_only=True)`` (registry name ``"safefly-global"``) is
step 3 alone on the known map: the pure NSB-as-HQP, no radar, no planner.

The controller is given the known map (``scenario.world.known_only()``) and, for the
local map, a predictor of the readings that map explains; the registry
(:mod:`safefly.algorithms`) builds both from a scenario.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from safefly.braking_law import BrakingLaw, lagged_range
from safefly.controller import Command, Observation, TickDiagnostics
from safefly.errors import ConfigError
from safefly.filter.config import FilterConfig
from safefly.filter.controller import (
    SafetyController,
    filter_config_for,
    scenario_filter_table,
)
from safefly.filter.core import SafetyFilter
from safefly.hybrid.global_hqp import GlobalHQP, GlobalHQPConfig
from safefly.hybrid.local_map import LocalMap, LocalMapConfig, mask_known
from safefly.hybrid.map_rows import KnownMapRows
from safefly.hybrid.planner import GridPlanner, PlannerConfig
from safefly.validation import check_numbers


@dataclass(frozen=True)
class HybridDiagnostics(TickDiagnostics):
    """:class:`HybridController`'s diagnostics of one tick (with a goal).

    ``status`` is ``"global:<cascade status>"`` when the radar filter did not run,
    else the filter's; ``solve_us`` is the cascade's time plus the filter's.

    Attributes
    ----------
    global_binding : tuple of str
        Names of the cascade's binding level-1 rows.
    replans : int
        Plans made since the last reset.
    target : ndarray, shape (3,), or None
        The waypoint flown to this tick (the goal or a point on the detour) [m].
    derived_ranges : bool
        The boolean scan reached the filter as the free-space memory's ranges.
    memory_us : float or None
        Time the free-space memory took [µs]; None when it did not run.
    """

    global_binding: tuple[str, ...] = ()
    replans: int = 0
    target: np.ndarray | None = None
    derived_ranges: bool = False
    memory_us: float | None = None


@dataclass(frozen=True)
class HybridOptions:
    """Options of :class:`HybridController` (the ``[filter.hybrid]`` table).

    Attributes
    ----------
    goal_gain : float
        Reach-goal gain Λ2 of ``v = sat(Λ2·(x_d − x), v_cruise)`` [1/s].
    v_cruise : float
        Speed of the reach-goal task [m/s].
    margin : float
        Extra clearance the planner keeps beyond ``d_safe`` [m].
    replan_period : float
        How often the straight path is re-checked and re-planned [s].
    ttl : float
        Lifetime of a local-map point not seen again [s].
    tolerance : float
        Local-map "unexplained reading" threshold [m].
    point_influence : float
        Local points farther than this give no cascade row [m].
    use_filter : bool
        Pass the result through the radar safety filter.
    use_planner : bool
        Re-plan around blocked straight paths.
    """

    goal_gain: float = 1.0
    v_cruise: float = 3.0
    margin: float = 0.6
    replan_period: float = 0.25
    ttl: float = 30.0
    tolerance: float = 0.3
    point_influence: float = 4.0
    use_filter: bool = True
    use_planner: bool = True

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            val = getattr(self, f.name)
            if f.type in ("bool", bool):
                if not isinstance(val, bool):
                    raise ConfigError(f"filter.hybrid.{f.name} must be true or false, got {val!r}")
                continue
            check_numbers(self, "filter.hybrid", positive=(f.name,))

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any] | None) -> HybridOptions:
        """Build from the raw ``[filter.hybrid]`` table; unknown keys raise ConfigError."""
        if table is None:
            return cls()
        if not isinstance(table, Mapping):
            raise ConfigError(f"filter.hybrid must be a table, got {table!r}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(table) - names)
        if unknown:
            raise ConfigError(
                f"filter.hybrid: unknown option(s) {', '.join(unknown)} (known: {sorted(names)})"
            )
        return cls(**dict(table))


class HybridController:
    """Known-map NSB cascade + local-map re-planner + radar safety filter.

    Parameters
    ----------
    scenario : Scenario
        Uses ``world.known_only()``, ``radar``, ``filter`` (scalars and ``[filter.hybrid]``)
        and ``radius``.
    global_only : bool
        Only the NSB cascade on the known map (no radar, no planner, no filter).
    predictor : object, optional
        What the radar would read on the known map, for the :class:`LocalMap` (its
        ``predictor``; in simulation a :class:`~safefly.radar.array.RadarArray` over
        the known world with no faults). Needed when the scenario has a radar and
        ``global_only`` is False.

    Raises
    ------
    ConfigError
        Bad ``[filter]`` or ``[filter.hybrid]`` values (named), or no ``predictor``
        where one is needed.
    """

    def __init__(
        self, scenario: Any, global_only: bool = False, predictor: object | None = None
    ) -> None:
        table = scenario_filter_table(scenario)
        self.filter_config = fc = FilterConfig.from_mapping(table)
        raw = getattr(scenario, "filter", None) or {}
        self.options = opt = HybridOptions.from_mapping(raw.get("hybrid"))
        self.global_only = bool(global_only)
        known = scenario.world.known_only()
        self.hqp = GlobalHQP(
            known,
            GlobalHQPConfig(d_safe=fc.d_safe, radius=fc.radius, v_max=fc.v_max, dt=fc.dt),
        )
        self.planner = GridPlanner(
            known, PlannerConfig(clearance=fc.d_safe + opt.margin, radius=fc.radius)
        )
        self.radar_config = getattr(scenario, "radar", None)
        self.local_map: LocalMap | None = None
        if self.radar_config is not None and not self.global_only:
            if predictor is None:
                raise ConfigError(
                    "hybrid: a scenario with a radar needs a predictor of the known map's "
                    "readings (safefly.algorithms builds one)"
                )
            self.local_map = LocalMap(
                predictor, known, LocalMapConfig(ttl=opt.ttl, tolerance=opt.tolerance)
            )
        mode = getattr(self.radar_config, "mode", "range")
        self.filter = (
            SafetyFilter(filter_config_for(fc, mode), constraints=[KnownMapRows(self.hqp)])
            if opt.use_filter and not self.global_only
            else None
        )
        # for ticks without a goal: the plain filter controller on the same [filter] scalars
        # it also owns the free-space memory for boolean scans (one memory, every tick)
        self._fallback = SafetyController(
            SimpleNamespace(
                filter=table, radar=self.radar_config, radius=table["radius"], world=scenario.world
            )
        )
        self.reset()

    def reset(self) -> None:
        """Forget the local map, the plan and the filter's smoothing state."""
        if self.local_map is not None:
            self.local_map.reset()
        if self.filter is not None:
            self.filter.reset()
        self._fallback.reset()
        self._goal: np.ndarray | None = None
        self._target: np.ndarray | None = None
        self._path: np.ndarray | None = None
        self._next_check = -math.inf
        self._next_improve = -math.inf
        self.replans = 0

    @property
    def memory(self) -> Any:
        """The free-space memory boolean scans go through (None until the first one)."""
        return self._fallback.memory

    # ---------------------------------------------------------------- pieces
    def _points(self) -> np.ndarray | None:
        return None if self.local_map is None else self.local_map.points()

    def _waypoint(
        self, t: float, p: np.ndarray, goal: np.ndarray, v: np.ndarray | None = None
    ) -> np.ndarray:
        """Current target: the goal, or a lookahead point on the current detour plan.

        A plan is kept while its remaining path stays clear (hysteresis: a symmetric
        obstacle must not make the drone flip between the two ways around); it is replaced
        when blocked, or every ``4·replan_period`` by a new plan at least 10 % shorter.
        """
        if self._goal is None or not np.array_equal(goal, self._goal):
            self._goal = goal.copy()
            self._path = None
            self._target = None
            self._next_check = -math.inf
            self._next_improve = -math.inf
        if self.global_only or not self.options.use_planner:
            return goal
        if t < self._next_check:
            return goal if self._target is None else self._target
        self._next_check = t + self.options.replan_period
        pts = self._points()
        planner = self.planner
        index = planner.index(pts)
        if not planner.blocked(p, goal, pts, index=index):
            self._path = None
            self._target = None
            return goal
        path = self._path
        if path is not None:
            rest = path[np.argmin(np.sum((path - p) ** 2, axis=1)) :]
            clear = rest.shape[0] > 0 and bool(
                np.all(
                    planner.clearance(rest[1:-1], pts, index=index)
                    >= planner.config.node_clearance - 1e-6
                )
            )
            if not clear:
                path = None
            elif t >= self._next_improve:
                self._next_improve = t + 4.0 * self.options.replan_period
                remaining = float(
                    np.linalg.norm(np.diff(np.vstack([p, rest]), axis=0), axis=1).sum()
                )
                plan = planner.plan(p, goal, pts, v, index=index)
                self.replans += 1
                if plan.ok and plan.length < 0.9 * remaining:
                    path = plan.path
        if path is None:
            plan = planner.plan(p, goal, pts, v, index=index)
            self.replans += 1
            self._next_improve = t + 4.0 * self.options.replan_period
            path = plan.path if plan.ok else None
        self._path = path
        self._target = None if path is None else planner.lookahead(p, path, pts, index=index)
        return goal if self._target is None else self._target

    def _goal_velocity(
        self,
        p: np.ndarray,
        v_now: np.ndarray,
        target: np.ndarray,
        goal: np.ndarray,
        ground: bool = False,
    ) -> np.ndarray:
        """The reach-goal velocity ``sat(Λ2·remaining, v_cruise)`` towards ``target`` [m/s].

        In the take-off or landing phase (``ground``: the floor's row and the radar filter
        are off) the speed is also at most the filter's braking law's stopping speed for
        the distance to the goal, with no stand-off and the filter's ``t_lag``
        (:func:`~safefly.braking_law.lagged_range` of the actual velocity ``v_now``
        towards it): the vehicle's lag then ends the descent at the landing height
        instead of below it.
        """
        err = target - p
        dist = float(np.linalg.norm(err))
        if dist < 1e-9:
            return np.zeros(3)
        remaining = dist + float(np.linalg.norm(goal - target))
        speed = min(self.options.v_cruise, self.options.goal_gain * remaining)
        if ground:
            fc = self.filter_config
            law = BrakingLaw.shared(0.0, 0.0, fc.a_brake, fc.t_delay)
            rate = float(v_now @ err) / dist
            speed = min(speed, law.speed_at(lagged_range(dist, rate, fc.t_lag)))
        return err * (speed / dist)

    def _ground_phase(self, p: np.ndarray, goal: np.ndarray) -> bool:
        """Take-off or landing: near the floor with a goal (nearly) straight above/below."""
        low = self.filter_config.d_safe + self.filter_config.radius + 0.5
        vertical = float(np.linalg.norm(goal[0:2] - p[0:2])) < 0.5
        return vertical and (float(p[2]) < low or float(goal[2]) < low)

    # ---------------------------------------------------------------- tick
    def update(self, obs: Observation) -> Command:
        """One tick: see the module docstring. Without a goal, acts as SafetyController."""
        if obs.pilot.goal is None:
            return self._fallback.update(obs)
        state = obs.state
        p = np.asarray(state.position, dtype=float)
        v_now = np.asarray(state.velocity, dtype=float)
        goal = np.asarray(obs.pilot.goal, dtype=float)
        scan_in, memory_us = (None, None) if self.global_only else self._fallback.radar_scan(obs)
        derived = memory_us is not None
        if self.local_map is not None and scan_in is not None:
            self.local_map.update(scan_in, p, bounds=derived)
        target = self._waypoint(obs.t, p, goal, v_now)
        ground = self._ground_phase(p, goal)
        v_goal = self._goal_velocity(p, v_now, target, goal, ground)
        pts = None
        if self.local_map is not None:
            pts = self.local_map.near(p, self.options.point_influence)
        step = self.hqp.solve(p, v_now, v_goal, pts, ignore_floor=ground)
        v = step.velocity
        status, solve_us = f"global:{step.status}", step.solve_us
        override, ttc, fault = False, None, False
        if self.filter is not None and scan_in is not None and not ground:
            scan = scan_in
            lm = self.local_map
            if scan.mode == "targets" and lm is not None:
                scan = mask_known(scan, lm, p)
            res = self.filter.filter(v, scan, state, blind="slide")
            v = res.velocity
            status, solve_us = res.status.value, step.solve_us + res.solve_us
            override, ttc, fault = res.override, res.ttc, res.sensor_fault
        elif self.filter is not None and obs.scan is None and self.radar_config is not None:
            v = np.zeros(3)
            status = "no_scan"
        diag = HybridDiagnostics(
            status=status,
            intervention=float(np.linalg.norm(v - v_goal)),
            solve_us=solve_us,
            override=override,
            ttc=ttc,
            sensor_fault=fault,
            global_binding=tuple(step.binding),
            replans=self.replans,
            target=target.copy(),
            derived_ranges=derived,
            memory_us=memory_us,
        )
        return Command(mode="velocity", target=v, diagnostics=diag)
