"""Thesis closed-form Null-Space-Based behavioural control (§4.4, eq. 4.7–4.19).

Two tasks in the horizontal plane, as in the thesis:

* task 1, obstacle avoidance: ``σ1 = ‖x − x_o‖ → d`` (``d = R_thresh``),
  ``J1 = r̂ᵀ``, ``v1 = J1† λ1 (d − σ1) = λ1 (d − σ1) r̂`` (eq. 4.13–4.15);
* task 2, reach goal: ``σ2 = x → x_d``, ``J2 = I``, ``v2 = Λ2 (x_d − x)``
  (eq. 4.17–4.18);

``v = v1 + N(J1) v2`` with ``N(J1) = I − r̂ r̂ᵀ`` (eq. 4.16) while task 1 is
active, ``v = v2`` otherwise, saturated at ``v_max``. Altitude is held by a P-law
toward the goal's z.

Task activation (faithful, including the weakness the thesis reports):

* ``"distance"`` (thesis §5.3, "without task activation"): task 1 switches on
  when the drone enters the threshold circle ``σ1 < R_thresh`` and is never
  released afterwards, so the drone follows the threshold circle "all the way
  around" and stops where the null-space contribution vanishes – the point of
  the circle nearest the goal (the "lock" of §5.3.1);
* ``"angle"`` (§4.4.6, eq. 4.19): task 1 is active only while ``σ1 < R_thresh``
  *and* the velocity points toward the obstacle, ``|θ| < π/2`` where θ is the
  angle between the velocity and ``x_o − x``. The velocity is the measured one
  (§4.4.6: "the current velocity vector") or, with ``angle_velocity="task2"``,
  the reach-goal output ``v2`` (§4.4.5).

With several obstacles only the nearest one whose task is active is used
(the thesis treats one obstacle). Obstacles are the known map's vertical
cylinders (``scenario.world.known_only()``); walls are not obstacles here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from safefly.baselines._common import (
    as_vector,
    heading,
    positive,
    saturate,
    table_options,
)
from safefly.controller import Command, Observation, TickDiagnostics
from safefly.defaults import V_MAX
from safefly.errors import ConfigError, InputError

ACTIVATIONS = ("distance", "angle")
ANGLE_VELOCITIES = ("measured", "task2")


@dataclass(frozen=True)
class NSBObstacle:
    """A known circular obstacle with its task-1 threshold.

    Attributes
    ----------
    center : ndarray, shape (2,)
        World ``(x, y)`` of the cylinder axis [m].
    radius : float
        Cylinder radius [m].
    r_thresh : float
        Threshold radius from the centre; also the task-1 set-point ``d`` [m].
    """

    center: np.ndarray
    radius: float
    r_thresh: float


@dataclass(frozen=True)
class NSBOutput:
    """One evaluation of the NSB law (all horizontal, world frame, m/s).

    Attributes
    ----------
    velocity : ndarray, shape (2,)
        ``v1 + N v2`` (task 1 active) or ``v2``, before saturation.
    v1 : ndarray, shape (2,)
        Task-1 velocity (zero when inactive).
    v2 : ndarray, shape (2,)
        Task-2 velocity.
    null_v2 : ndarray, shape (2,)
        ``N(J1) v2`` (equals ``v2`` when inactive).
    active : bool
        Whether task 1 was used.
    """

    velocity: np.ndarray
    v1: np.ndarray
    v2: np.ndarray
    null_v2: np.ndarray
    active: bool


def null_space_projector(r_hat: np.ndarray) -> np.ndarray:
    """``N(J1) = I − J1† J1 = I − r̂ r̂ᵀ`` (eq. 4.16) for a unit ``r̂``, shape (2, 2)."""
    r = np.asarray(r_hat, dtype=float).reshape(2)
    return np.eye(2) - np.outer(r, r)


def task1_jacobian(x: np.ndarray, x_o: np.ndarray) -> np.ndarray:
    """``J1 = ∂‖x − x_o‖/∂x = r̂ᵀ`` (eq. 4.13–4.14), shape (1, 2).

    Raises
    ------
    InputError
        If the drone is at the obstacle centre (r̂ undefined).
    """
    diff = np.asarray(x, dtype=float) - np.asarray(x_o, dtype=float)
    n = float(np.linalg.norm(diff))
    if n < 1e-9:
        raise InputError("nsb: drone position coincides with the obstacle centre")
    return (diff / n).reshape(1, 2)


def nsb_velocity(
    x: np.ndarray,
    goal: np.ndarray,
    obstacle: NSBObstacle | None,
    lambda1: float,
    lambda2: np.ndarray,
) -> NSBOutput:
    """The closed-form NSB velocity (eq. 4.15–4.18).

    Parameters
    ----------
    x : ndarray, shape (2,)
        Drone horizontal position [m].
    goal : ndarray, shape (2,)
        Goal ``x_d`` [m].
    obstacle : NSBObstacle or None
        The obstacle whose task 1 is active, or None (task 2 alone).
    lambda1 : float
        Task-1 gain λ1 [1/s].
    lambda2 : ndarray, shape (2, 2)
        Task-2 gain matrix Λ2 [1/s].
    """
    x = np.asarray(x, dtype=float)
    v2 = np.asarray(lambda2, dtype=float) @ (np.asarray(goal, dtype=float) - x)
    if obstacle is None:
        return NSBOutput(v2.copy(), np.zeros(2), v2, v2.copy(), False)
    j1 = task1_jacobian(x, obstacle.center)
    r_hat = j1[0]
    sigma1 = float(np.linalg.norm(x - obstacle.center))
    v1 = r_hat * lambda1 * (obstacle.r_thresh - sigma1)
    nv2 = null_space_projector(r_hat) @ v2
    return NSBOutput(v1 + nv2, v1, v2, nv2, True)


def angle_condition(x: np.ndarray, x_o: np.ndarray, velocity: np.ndarray) -> bool:
    """Eq. 4.19's angle test: ``|θ| < π/2`` between ``velocity`` and ``x_o − x``."""
    return float(np.dot(velocity, np.asarray(x_o, dtype=float) - x)) > 0.0


def obstacles_from_world(
    world: Any, r_thresh: float | None, thresh_margin: float
) -> list[NSBObstacle]:
    """Vertical cylinders of the *known* map as NSB obstacles.

    Parameters
    ----------
    world : safefly.world.World
        Its ``known_only()`` view is read; every obstacle with a ``center`` and a
        ``radius`` and a vertical axis (a cylinder) is taken.
    r_thresh : float or None
        Threshold radius from the centre for every obstacle [m]; None = the
        obstacle's radius plus ``thresh_margin``.
    thresh_margin : float
        See ``r_thresh`` [m].
    """
    if world is None:
        return []
    known = world.known_only() if hasattr(world, "known_only") else world
    items = getattr(known, "cylinders", None)
    if items is None:
        items = getattr(known, "obstacles", ())
    out: list[NSBObstacle] = []
    for ob in items:
        center = getattr(ob, "center", None)
        radius = getattr(ob, "radius", None)
        if center is None or radius is None:
            continue
        c = np.asarray(center, dtype=float).reshape(-1)[:2]
        r = float(radius)
        thr = r + thresh_margin if r_thresh is None else float(r_thresh)
        if thr <= r:
            raise ConfigError(
                f"nsb r_thresh: {thr} m must exceed the obstacle radius {r} m at {c.tolist()}"
            )
        out.append(NSBObstacle(c, r, thr))
    return out


@dataclass(frozen=True)
class NSBDiagnostics(TickDiagnostics):
    """:class:`NSBController`'s diagnostics of one tick.

    Attributes
    ----------
    task1_active : bool
        The obstacle-avoidance task was active.
    obstacle : int
        Index of the obstacle the task avoided; -1 when none.
    null_v2_norm : float
        Norm of the goal velocity projected into the task's null space [m/s].
    """

    task1_active: bool = False
    obstacle: int = -1
    null_v2_norm: float = 0.0


class NSBController:
    """The thesis' NSB as a :class:`~safefly.controller.HighLevelController`.

    Parameters
    ----------
    scenario : Scenario or None
        ``scenario.world.known_only()`` gives the obstacles (global algorithm).
    lambda1 : float
        λ1 [1/s] (thesis: 6 or 80).
    lambda2 : float or ndarray, shape (2, 2)
        Λ2 [1/s]; a scalar means ``lambda2 · I`` (thesis: 2 or 0.2).
    r_thresh : float or None
        Threshold radius from the obstacle centre [m] (thesis: 2, 3, 4); None =
        radius + ``thresh_margin``.
    thresh_margin : float
        See ``r_thresh`` [m].
    activation : {"distance", "angle"}
        Task-1 activation rule (see module notes).
    angle_velocity : {"measured", "task2"}
        Velocity used in the angle test.
    k_z : float
        Altitude P gain [1/s].
    v_max : float
        Output saturation [m/s].
    obstacles : sequence of NSBObstacle, optional
        Use these instead of the scenario's map (tests).
    """

    def __init__(
        self,
        scenario: Any = None,
        *,
        lambda1: float = 6.0,
        lambda2: float | np.ndarray = 2.0,
        r_thresh: float | None = None,
        thresh_margin: float = 1.0,
        activation: Literal["distance", "angle"] = "angle",
        angle_velocity: Literal["measured", "task2"] = "measured",
        k_z: float = 1.0,
        v_max: float = V_MAX,
        obstacles: Sequence[NSBObstacle] | None = None,
    ) -> None:
        self.lambda1 = positive("lambda1", lambda1)
        lam2 = np.asarray(lambda2, dtype=float)
        if lam2.ndim == 0:
            lam2 = float(positive("lambda2", float(lam2))) * np.eye(2)
        if lam2.shape != (2, 2) or not np.all(np.isfinite(lam2)):
            raise ConfigError(
                f"lambda2: expected a positive number or a 2x2 matrix, got {lambda2!r}"
            )
        if np.any(np.linalg.eigvalsh(0.5 * (lam2 + lam2.T)) <= 0.0):
            raise ConfigError("lambda2: the gain matrix must be positive definite")
        self.lambda2 = lam2
        if activation not in ACTIVATIONS:
            raise ConfigError(f"nsb activation: expected one of {ACTIVATIONS}, got {activation!r}")
        if angle_velocity not in ANGLE_VELOCITIES:
            raise ConfigError(
                f"nsb angle_velocity: expected one of {ANGLE_VELOCITIES}, got {angle_velocity!r}"
            )
        self.activation = activation
        self.angle_velocity = angle_velocity
        self.k_z = positive("k_z", k_z)
        self.v_max = positive("v_max", v_max)
        if r_thresh is not None:
            r_thresh = positive("r_thresh", r_thresh)
        margin = positive("thresh_margin", thresh_margin)
        if obstacles is not None:
            self.obstacles = list(obstacles)
        else:
            self.obstacles = obstacles_from_world(
                getattr(scenario, "world", None), r_thresh, margin
            )
        self._latched: set[int] = set()

    def reset(self) -> None:
        """Release every latched task 1."""
        self._latched = set()

    def _select(self, x: np.ndarray, v_meas: np.ndarray, v2: np.ndarray) -> int | None:
        """Index of the obstacle whose task 1 is active this tick (nearest), or None."""
        best: int | None = None
        best_d = np.inf
        for i, ob in enumerate(self.obstacles):
            d = float(np.linalg.norm(x - ob.center))
            inside = d < ob.r_thresh
            if self.activation == "distance":
                if inside:
                    self._latched.add(i)
                on = i in self._latched
            else:
                v_test = v_meas if self.angle_velocity == "measured" else v2
                on = inside and angle_condition(x, ob.center, v_test)
            if on and d < best_d:
                best, best_d = i, d
        return best

    def update(self, obs: Observation) -> Command:
        """NSB velocity toward ``obs.pilot.goal`` around the known obstacles [m/s]."""
        if obs.pilot.goal is None:
            raise InputError("nsb: needs a waypoint mission (obs.pilot.goal is None)")
        goal = as_vector(obs.pilot.goal, 3, "pilot.goal")
        p = obs.state.position
        x = p[:2]
        v2 = self.lambda2 @ (goal[:2] - x)
        k = self._select(x, np.asarray(obs.state.velocity, dtype=float)[:2], v2)
        out = nsb_velocity(
            x, goal[:2], None if k is None else self.obstacles[k], self.lambda1, self.lambda2
        )
        v_z = self.k_z * (goal[2] - p[2])
        v_cmd = saturate(np.array([out.velocity[0], out.velocity[1], v_z]), self.v_max)
        return Command(
            mode="velocity",
            target=v_cmd,
            yaw=heading(out.v2, obs.state.yaw),
            diagnostics=NSBDiagnostics(
                task1_active=bool(out.active),
                obstacle=-1 if k is None else int(k),
                null_v2_norm=float(np.linalg.norm(out.null_v2)),
            ),
        )


NSB_OPTIONS = (
    "lambda1",
    "lambda2",
    "r_thresh",
    "thresh_margin",
    "activation",
    "angle_velocity",
    "k_z",
    "v_max",
)


def make_nsb(scenario: Any) -> NSBController:
    """Registry factory: options from the scenario's ``[filter.nsb]`` table."""
    return NSBController(scenario, **table_options(scenario, "nsb", NSB_OPTIONS))
