"""The braking law: how fast the drone may approach a surface and still stop short of it.

From speed ``v`` the drone travels ``v·t_delay`` before braking starts and ``v²/(2·a_brake)``
while braking. Facing a surface at range ``d`` (from the drone's centre) it must stop with
its body (a sphere of ``radius``) at least ``d_safe`` short of it::

    v·t_delay + v²/(2·a_brake) = D,    D = max(d − d_safe − radius, 0)

whose positive root is the *stopping speed* ``v_stop(d) = sqrt((a·t)² + 2·a·D) − a·t``
(``a = a_brake``, ``t = t_delay``). The filter's braking rows, the target rows, the global
layer's rows, the PID wall override and the braking-model fit all use :class:`BrakingLaw`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from safefly.defaults import A_BRAKE, D_SAFE, RADIUS, T_DELAY
from safefly.errors import InputError
from safefly.jit import jit
from safefly.validation import check_numbers


@jit
def root(two_a_room: Any, at: float) -> Any:
    """Positive root of ``v·t + v²/(2a) = D`` from ``2·a·D`` and ``a·t`` (float or array;
    compiled, so the compiled row builders share it)."""
    return np.sqrt(at * at + two_a_room) - at


@jit
def stop_speed(d: float, standoff: float, two_a: float, at: float) -> float:
    """The stopping speed at range ``d`` [m] of a law with stand-off ``d_safe + radius``,
    ``2·a_brake`` and ``a_brake·t_delay`` (:meth:`BrakingLaw.speeds_at` of one range; the
    compiled readings and the global layer's rows use it too): 0 at or inside the
    stand-off and for NaN."""
    # d > standoff: the root is >= a·t (sqrt is correctly rounded and sqrt(fl(x²)) = |x|)
    return root(two_a * (d - standoff), at) if d > standoff else 0.0


@dataclass(frozen=True)
class BrakingLaw:
    """The stopping law ``v·t_delay + v²/(2·a_brake) = d − d_safe − radius``.

    Attributes
    ----------
    d_safe : float
        Clearance to keep [m], ≥ 0.
    radius : float
        Body radius [m], ≥ 0 (0 when ``d`` is already a body clearance).
    a_brake : float
        Deceleration the vehicle can be trusted to achieve [m/s²], > 0.
    t_delay : float
        Reaction time before braking starts (sensor period + control lag) [s], ≥ 0.

    Raises
    ------
    ConfigError
        A value that is not a finite number of the right sign, named
        (``"braking.a_brake must be > 0, got 0"``).
    """

    d_safe: float = D_SAFE
    radius: float = RADIUS
    a_brake: float = A_BRAKE
    t_delay: float = T_DELAY

    def __post_init__(self) -> None:
        check_numbers(self, "braking", ("a_brake",), ("d_safe", "radius", "t_delay"))

    @property
    def standoff(self) -> float:
        """Range at which the stopping speed reaches 0: ``d_safe + radius`` [m]."""
        return self.d_safe + self.radius

    def speed(self, d: np.ndarray | float) -> np.ndarray:
        """Stopping speed ``v_stop(d)`` [m/s] for ranges ``d`` [m] (any shape).

        0 where ``d ≤ d_safe + radius``, ``inf`` where ``d`` is ``inf``, ``nan`` where ``d``
        is ``nan``. A scalar ``d`` gives a numpy scalar.
        """
        room = np.array(d, dtype=float)  # a copy, worked on in place
        room -= self.standoff
        np.maximum(room, 0.0, out=room)
        room *= 2.0 * self.a_brake
        return np.maximum(root(room, self.a_brake * self.t_delay), 0.0)  # inf stays

    def speeds_at(self, ranges: Iterable[float]) -> list[float]:
        """:meth:`speed` of each range [m] as Python floats [m/s] (no numpy arrays: for a
        handful of sensors several times cheaper; ``nan`` gives 0)."""
        off, two_a, at = self.d_safe + self.radius, 2.0 * self.a_brake, self.a_brake * self.t_delay
        return [stop_speed(float(d), off, two_a, at) for d in ranges]

    def speed_at(self, d: float) -> float:
        """:meth:`speeds_at` of one range ``d`` [m]."""
        return self.speeds_at((d,))[0]

    def distance(self, speed: np.ndarray | float) -> np.ndarray:
        """Travel until standstill ``v·t_delay + v²/(2·a_brake)`` [m] from ``speed`` [m/s]
        (any shape); :meth:`speed` inverts ``standoff + distance``."""
        v = np.asarray(speed, dtype=float)
        return v * self.t_delay + v * v / (2.0 * self.a_brake)

    @classmethod
    @lru_cache(maxsize=32)
    def shared(cls, d_safe: float, radius: float, a_brake: float, t_delay: float) -> BrakingLaw:
        """``BrakingLaw(d_safe, radius, a_brake, t_delay)``, one object per set of values
        (a law is a value; the per-tick callers reuse it instead of checking it again)."""
        return cls(d_safe, radius, a_brake, t_delay)

    @classmethod
    def covering(
        cls,
        a_brake: float,
        speeds: np.ndarray,
        distances: np.ndarray,
        min_t_delay: float = 0.0,
    ) -> BrakingLaw:
        """The law of deceleration ``a_brake`` with the smallest ``t_delay ≥ min_t_delay``
        whose :meth:`distance` covers every ``distances[i]`` from ``speeds[i]``.

        Parameters
        ----------
        a_brake : float
            Deceleration [m/s²], > 0.
        speeds : ndarray, shape (k,)
            Speeds [m/s], > 0.
        distances : ndarray, shape (k,)
            Distances to cover from them [m].
        min_t_delay : float
            Lower bound on ``t_delay`` [s], ≥ 0.

        Returns
        -------
        BrakingLaw
            ``d_safe = radius = 0``; ``t_delay = max(min_t_delay, max_i (distances_i −
            speeds_i²/(2·a_brake)) / speeds_i)``.
        """
        v = np.asarray(speeds, dtype=float)
        need = np.asarray(distances, dtype=float)
        t = float(np.max((need - v**2 / (2.0 * a_brake)) / v))
        return cls(0.0, 0.0, float(a_brake), max(t, float(min_t_delay)))


def stopping_speed(
    d: np.ndarray | float, d_safe: float, radius: float, a_brake: float, t_delay: float
) -> np.ndarray:
    """``BrakingLaw(d_safe, radius, a_brake, t_delay).speed(d)``: the stopping speed [m/s]
    for ranges ``d`` [m] (see :meth:`BrakingLaw.speed`)."""
    return BrakingLaw.shared(d_safe, radius, a_brake, t_delay).speed(d)


@jit
def lagged_range(d: float, rate: float, t_lag: float) -> float:
    """The range [m] whose stopping speed bounds an approach at ``rate`` [m/s] to ``d``
    [m] under the lag ``t_lag`` [s] (:class:`Lag`): ``d − t_lag·rate`` when ``rate > 0``,
    else ``d`` (compiled, so the compiled row builders share it)."""
    return d - t_lag * rate if rate > 0.0 else d


@dataclass(frozen=True)
class Lag:
    """The velocity loop's lag that braking rows compensate.

    The vehicle's actual velocity lags the command: while a lowered command takes hold,
    the drone still approaches at its actual speed. A row group approached at
    ``ρ̇ = max u·v > 0`` (``u`` over its directions, ``v`` the actual velocity) therefore
    gets the stopping speed of range ``d − t_lag·ρ̇`` instead of ``d``: the approach is
    damped (a velocity feedback on the distance loop), which lets ``t_delay`` stay near
    what the stops alone need (``docs/filter.md``, "Lag compensation").

    Attributes
    ----------
    velocity : ndarray, shape (3,)
        The vehicle's actual velocity, world frame [m/s].
    t_lag : float
        Time over which the actual velocity's approach is counted [s], ≥ 0.
    """

    velocity: np.ndarray
    t_lag: float

    def __post_init__(self) -> None:
        t = self.t_lag
        if isinstance(t, bool) or not isinstance(t, int | float) or not 0.0 <= t < math.inf:
            raise InputError(f"lag t_lag must be a finite number >= 0 [s], got {t!r}")
        v = np.array(self.velocity, dtype=float)  # a C-contiguous copy for the kernels
        if v.shape != (3,) or not all(map(math.isfinite, v.tolist())):
            raise InputError(f"lag velocity must be 3 finite numbers [m/s], got {self.velocity!r}")
        object.__setattr__(self, "velocity", v)
