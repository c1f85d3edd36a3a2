"""Thesis velocity obstacle (§4.6, eq. 4.20–4.28) from radar detections, planar.

Faithful to the thesis, including its weaknesses: the cone is a plain
collision cone (no braking distance), imminent-collision filtering with a
time horizon (eq. 4.25) *allows* slow velocities straight at an obstacle, the
one-step choice only looks at the reachable set around the current velocity
(eq. 4.27), and cones are built only from detections in front of the drone
(``view``, default ±60° about the heading), so an obstacle beside or behind it is
forgotten at once and the drone turns back toward the goal across its threshold
(thesis §6.3; the four-obstacle close call of §5.4.2).

Obstacle reconstruction
-----------------------
The thesis assumes circular obstacles whose position the radar measures. We
build one circle per detection, in the horizontal plane:

* ``targets`` mode: per target ``[r, u]`` (range, body-frame unit direction),
  world direction ``d = R u``; its horizontal part ``d_h`` gives the surface
  point at horizontal range ``r‖d_h‖``; the circle's centre lies a further
  ``assumed_radius`` beyond it along ``d_h / ‖d_h‖``;
* ``range`` mode: the same with the sensor's boresight as ``u`` and the
  sector's nearest range as ``r`` (the obstacle may really be up to 30° off
  the boresight: a known weakness of range-only data);
* ``boolean`` mode carries no range and is refused.

Only detections whose bearing lies within ``±view`` of the heading are kept (or,
with ``view_by="sector"``, those of sensors whose whole sector lies within it).
Each circle is then enlarged by the drone radius and a margin (the thesis'
threshold; default ``d_safe``) to give the configured obstacle ``B̂`` of §4.6.1.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from safefly.baselines._common import (
    drone_radius,
    filter_value,
    heading,
    positive,
    reference_velocity,
    saturate,
    table_options,
)
from safefly.controller import Command, Observation, TickDiagnostics
from safefly.defaults import V_MAX
from safefly.errors import ConfigError, InputError
from safefly.radar.scan import RadarScan

RV_CENTERS = ("command", "measured")
VIEW_BY = ("bearing", "sector")
VIEW_DEFAULT = float(np.deg2rad(60.0))
"""Default ``view`` [rad]: the thesis' front sectors 1 and 6 (fig. 4.1, split at the nose;
§4.5.1 "sector 1 and 6 will face towards the desired path") span ±60° about the heading,
and its VO steers toward the goal "when no obstacle occurs in front of the drone" (§6.3)."""


@dataclass(frozen=True)
class Circle:
    """A configured (enlarged) circular obstacle in the horizontal plane.

    Attributes
    ----------
    center : ndarray, shape (2,)
        World ``(x, y)`` [m].
    radius : float
        Enlarged radius [m].
    """

    center: np.ndarray
    radius: float


def circles_from_scan(
    scan: RadarScan,
    position: np.ndarray,
    assumed_radius: float,
    inflate: float,
    view: float = np.pi,
    view_by: str = "bearing",
) -> list[Circle]:
    """Reconstruct circular obstacles from one radar scan (see module notes).

    Parameters
    ----------
    scan : RadarScan
        ``range`` or ``targets`` mode.
    position : ndarray, shape (3,)
        Drone position (world) [m].
    assumed_radius : float
        Radius given to every detected obstacle [m].
    inflate : float
        Added to each radius: drone radius plus margin [m].
    view : float
        Half-angle [rad] around the drone's heading (the body x axis at scan time,
        projected on the horizontal plane) within which detections make circles;
        ``π`` (default) keeps every detection.
    view_by : {"bearing", "sector"}
        ``"bearing"``: keep a detection whose horizontal world bearing (the
        direction of its circle's centre) is within ``±view`` of the heading;
        ``"sector"``: keep every detection of a sensor whose whole azimuth sector
        (boresight azimuth ± ``half_width``, body frame) lies within ``±view``.

    Returns
    -------
    list of Circle
        One per kept detection with a horizontal direction (up/down returns skipped).
    """
    if scan.mode == "boolean":
        raise InputError("vo: the radar scan is boolean; the velocity obstacle needs ranges")
    if view_by not in VIEW_BY:
        raise ConfigError(f"vo view_by: expected one of {VIEW_BY}, got {view_by!r}")
    rot = np.asarray(scan.rotation, dtype=float)
    p = np.asarray(position, dtype=float)[:2]
    nose = rot[:2, 0]
    nose_yaw = float(np.arctan2(nose[1], nose[0]))
    rays: list[tuple[float, np.ndarray]] = []
    for i, spec in enumerate(scan.sensors):
        if not (bool(scan.healthy[i]) and bool(scan.detected[i])):
            continue
        if view_by == "sector" and view < np.pi:
            b = np.asarray(spec.boresight, dtype=float)
            if abs(float(np.arctan2(b[1], b[0]))) + float(spec.half_width) > view + 1e-9:
                continue
        if scan.mode == "targets" and i < len(scan.targets) and len(scan.targets[i]):
            for row in np.asarray(scan.targets[i], dtype=float).reshape(-1, 4):
                rays.append((float(row[0]), row[1:4]))
        elif np.isfinite(scan.ranges[i]):
            rays.append((float(scan.ranges[i]), np.asarray(spec.boresight, dtype=float)))
    out: list[Circle] = []
    for r, u in rays:
        d = rot @ u
        h = float(np.hypot(d[0], d[1]))
        if h < 0.3 or not np.isfinite(r):
            continue
        dh = d[:2] / h
        if view_by == "bearing" and view < np.pi:
            bearing = float(np.arctan2(dh[1], dh[0])) - nose_yaw
            if abs(float(np.angle(np.exp(1j * bearing)))) > view + 1e-9:
                continue
        out.append(Circle(p + dh * (r * h + assumed_radius), assumed_radius + inflate))
    return out


def in_velocity_obstacle(
    candidates: np.ndarray, position: np.ndarray, circles: Sequence[Circle], time_horizon: float
) -> np.ndarray:
    """Which candidate velocities lie in the union VO (eq. 4.20, 4.23–4.25).

    Parameters
    ----------
    candidates : ndarray, shape (m, 2)
        Horizontal velocities [m/s].
    position : ndarray, shape (2,)
        Drone position [m].
    circles : sequence of Circle
        Configured obstacles.
    time_horizon : float
        ``T_h`` [s]: a velocity whose speed is ``≤ d_m / T_h`` (collision later than
        ``T_h``) is removed from that obstacle's cone (eq. 4.25); ``inf`` keeps the
        plain cone.

    Returns
    -------
    ndarray of bool, shape (m,)
        True = inside some obstacle's (horizon-limited) collision cone. The cone's
        boundary (grazing) is outside. Inside an enlarged circle every velocity
        with a component toward its centre is in the VO.
    """
    v = np.asarray(candidates, dtype=float).reshape(-1, 2)
    p = np.asarray(position, dtype=float).reshape(2)
    speed = np.linalg.norm(v, axis=1)
    inside = np.zeros(v.shape[0], dtype=bool)
    for c in circles:
        w = c.center - p
        dist = float(np.linalg.norm(w))
        along = v @ w
        if dist <= c.radius:
            inside |= along > 1e-12
            continue
        cos_half = np.sqrt(dist**2 - c.radius**2) / dist
        cone = (along > speed * dist * cos_half + 1e-9) & (speed > 0.0)
        d_m = dist - c.radius
        if np.isfinite(time_horizon):
            cone &= speed > d_m / time_horizon
        inside |= cone
    return inside


def reachable_grid(
    v_now: np.ndarray, reach: float, n_radial: int, n_angle: int, v_max: float
) -> np.ndarray:
    """Polar sample grid of the reachable velocities RV (eq. 4.27), shape (m, 2).

    ``v_now + ρ (cos φ, sin φ)`` for ``ρ`` in ``reach · (1…n_radial)/n_radial`` and
    ``n_angle`` angles, plus ``v_now`` itself; samples faster than ``v_max`` are
    pulled back onto the speed circle.
    """
    rho = reach * np.arange(1, n_radial + 1) / n_radial
    phi = np.linspace(0.0, 2 * np.pi, n_angle, endpoint=False)
    grid = v_now[None, :] + (rho[:, None, None] * np.stack([np.cos(phi), np.sin(phi)], -1)[None])
    pts = np.vstack([v_now[None, :], grid.reshape(-1, 2)])
    s = np.linalg.norm(pts, axis=1)
    scale = np.where(s > v_max, v_max / np.maximum(s, 1e-12), 1.0)
    return pts * scale[:, None]


def choose_velocity(
    candidates: np.ndarray, blocked: np.ndarray, v_des: np.ndarray
) -> tuple[np.ndarray, bool]:
    """The free candidate that brings the drone nearest its desired next position.

    Minimises ``‖v − v_des‖`` (equivalently ``‖p + v Δt − (p + v_des Δt)‖``, the
    "blue star" of thesis fig. 5.13) over candidates outside the VO (the RAV set,
    eq. 4.28). When every candidate is blocked the slowest one is returned.

    Returns
    -------
    v : ndarray, shape (2,)
        Chosen velocity [m/s].
    trapped : bool
        True when no candidate was free.
    """
    free = ~np.asarray(blocked, dtype=bool)
    if not np.any(free):
        k = int(np.argmin(np.linalg.norm(candidates, axis=1)))
        return candidates[k].copy(), True
    idx = np.flatnonzero(free)
    k = idx[int(np.argmin(np.linalg.norm(candidates[idx] - v_des[None, :], axis=1)))]
    return candidates[k].copy(), False


@dataclass(frozen=True)
class VODiagnostics(TickDiagnostics):
    """:class:`VOController`'s diagnostics of one tick.

    Attributes
    ----------
    n_obstacles : int
        Circles the velocity obstacle was built from.
    trapped : bool
        No sampled velocity was free; the slowest sample was returned.
    v_ref : ndarray, shape (3,), or None
        The desired velocity before the obstacle check [m/s].
    """

    n_obstacles: int = 0
    trapped: bool = False
    v_ref: np.ndarray | None = None


class VOController:
    """The thesis' velocity obstacle as a :class:`~safefly.controller.HighLevelController`.

    Parameters
    ----------
    scenario : Scenario or None
        ``scenario.filter["d_safe"]`` (default 1.0 m) is the default margin and
        ``scenario.radius`` gives the drone radius (0.3 m without a scenario).
    time_horizon : float
        ``T_h`` of eq. 4.25 [s]; ``inf`` for plain cones.
    a_max : float
        Feasible acceleration radius of eq. 4.26 [m/s²]; RV is a disc of radius
        ``a_max · dt`` around the current velocity.
    n_radial, n_angle : int
        Samples of the RV disc (radii, angles).
    rv_center : {"command", "measured"}
        Centre of the RV disc: the previous command (default; our low-level stack
        lags the command, so centring on the measured velocity limits the
        commanded acceleration to far below ``a_max``) or the measured velocity
        ``v_A(t)`` as eq. 4.27 writes it.
    assumed_radius : float
        Radius given to each detected obstacle [m] (thesis: the obstacles'
        dimensions are known; its cylinders have radius 1 m).
    margin : float or None
        Extra enlargement of the obstacles [m] (the thesis' threshold); None = d_safe.
    k_goal, k_z : float
        Gains toward the goal, horizontal and vertical [1/s].
    v_max : float
        Speed limit [m/s].
    step : float or None
        The VO's own time step ``Δt`` [s] (eq. 4.26–4.27, the "next time step"
        of fig. 5.13): the VO is recomputed every ``step`` seconds, the reachable
        disc has radius ``a_max · step`` and the command is held between steps.
        None (default) steps at the simulator's high-level tick ``obs.dt``.
    view : float
        Half-angle [rad] around the heading within which detections make cones
        (:func:`circles_from_scan`); default ±60° (:data:`VIEW_DEFAULT`, the thesis'
        front sectors 1 and 6), ``π`` = all detections. ``[filter.vo] view`` is in
        degrees.
    view_by : {"bearing", "sector"}
        How ``view`` selects detections (:func:`circles_from_scan`).
    """

    def __init__(
        self,
        scenario: Any = None,
        *,
        time_horizon: float = 3.0,
        a_max: float = 4.0,
        n_radial: int = 8,
        n_angle: int = 72,
        assumed_radius: float = 1.0,
        margin: float | None = None,
        rv_center: str = "command",
        k_goal: float = 1.0,
        k_z: float = 1.0,
        v_max: float = V_MAX,
        step: float | None = None,
        view: float = VIEW_DEFAULT,
        view_by: str = "bearing",
    ) -> None:
        self.time_horizon = positive("time_horizon", time_horizon, allow_inf=True)
        self.a_max = positive("a_max", a_max)
        if int(n_radial) < 1 or int(n_angle) < 3:
            raise ConfigError(f"vo: need n_radial ≥ 1 and n_angle ≥ 3, got {n_radial}, {n_angle}")
        self.n_radial, self.n_angle = int(n_radial), int(n_angle)
        self.assumed_radius = positive("assumed_radius", assumed_radius)
        if rv_center not in RV_CENTERS:
            raise ConfigError(f"vo rv_center: expected one of {RV_CENTERS}, got {rv_center!r}")
        self.rv_center = rv_center
        self._v_prev: np.ndarray | None = None
        self.margin = filter_value(scenario, "d_safe", 1.0) if margin is None else float(margin)
        if not (np.isfinite(self.margin) and self.margin >= 0.0):
            raise ConfigError(f"vo margin: expected a number ≥ 0, got {margin!r}")
        self.drone_radius = drone_radius(scenario)
        self.k_goal = positive("k_goal", k_goal)
        self.k_z = positive("k_z", k_z)
        self.v_max = positive("v_max", v_max)
        self.step = None if step is None else positive("step", step)
        self._held: Command | None = None
        self._t_next = -np.inf
        bad_view = f"vo view: expected a half-angle in (0, π] rad, got {view!r}"
        try:
            self.view = float(view)
        except (TypeError, ValueError):
            raise ConfigError(bad_view) from None
        if not (0.0 < self.view <= np.pi + 1e-12):
            raise ConfigError(bad_view)
        self.view = min(self.view, float(np.pi))
        if view_by not in VIEW_BY:
            raise ConfigError(f"vo view_by: expected one of {VIEW_BY}, got {view_by!r}")
        self.view_by = view_by

    def reset(self) -> None:
        """Forget the previous and the held command (the VO is rebuilt from every scan)."""
        self._v_prev = None
        self._held = None
        self._t_next = -np.inf

    def update(self, obs: Observation) -> Command:
        """Pick the reachable velocity outside the VO nearest the desired one [m/s].

        With ``step`` set, a new velocity is chosen only once ``step`` seconds have
        passed since the last choice; in between the last command is returned.
        """
        if self._held is not None and obs.t < self._t_next - 1e-9:
            return self._held
        dt = obs.dt if self.step is None else self.step
        v_des3 = reference_velocity(obs, self.k_goal, self.v_max)
        p = obs.state.position
        circles: list[Circle] = []
        if obs.scan is not None:
            circles = circles_from_scan(
                obs.scan,
                p,
                self.assumed_radius,
                self.drone_radius + self.margin,
                view=self.view,
                view_by=self.view_by,
            )
        v_now = np.asarray(obs.state.velocity, dtype=float)[:2]
        if self.rv_center == "command" and self._v_prev is not None:
            v_now = self._v_prev
        cand = reachable_grid(v_now, self.a_max * dt, self.n_radial, self.n_angle, self.v_max)
        blocked = in_velocity_obstacle(cand, p[:2], circles, self.time_horizon)
        v_h, trapped = choose_velocity(cand, blocked, v_des3[:2])
        v_z = v_des3[2]
        if obs.pilot.goal is not None:
            v_z = float(np.clip(self.k_z * (obs.pilot.goal[2] - p[2]), -self.v_max, self.v_max))
        v_cmd = saturate(np.array([v_h[0], v_h[1], v_z]), self.v_max)
        self._v_prev = v_cmd[:2].copy()
        cmd = Command(
            mode="velocity",
            target=v_cmd,
            yaw=heading(v_des3, obs.state.yaw),
            diagnostics=VODiagnostics(
                intervention=float(np.linalg.norm(v_cmd - v_des3)),
                n_obstacles=len(circles),
                trapped=bool(trapped),
                v_ref=v_des3,
            ),
        )
        if self.step is not None:
            self._held = cmd
            self._t_next = obs.t + self.step
        return cmd


VO_OPTIONS = (
    "time_horizon",
    "a_max",
    "n_radial",
    "n_angle",
    "assumed_radius",
    "margin",
    "rv_center",
    "k_goal",
    "k_z",
    "v_max",
    "step",
    "view",
    "view_by",
)


def make_vo(scenario: Any) -> VOController:
    """Registry factory: options from the scenario's ``[filter.vo]`` table.

    ``view`` is given in degrees there (``180`` = all detections).
    """
    opts = dict(table_options(scenario, "vo", VO_OPTIONS))
    if "view" in opts:
        try:
            opts["view"] = float(opts["view"]) * np.pi / 180.0
        except (TypeError, ValueError):
            raise ConfigError(
                f"filter.vo view: expected degrees in (0, 180], got {opts['view']!r}"
            ) from None
    return VOController(scenario, **opts)
