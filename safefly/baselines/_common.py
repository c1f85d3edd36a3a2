"""Small helpers shared by the thesis baselines (reactive, VO, NSB).

Everything here is pure: vectors in, vectors out, no state.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from safefly.controller import Observation
from safefly.defaults import RADIUS
from safefly.errors import ConfigError, InputError


def saturate(v: np.ndarray, v_max: float) -> np.ndarray:
    """Scale ``v`` down so that its Euclidean norm is at most ``v_max``.

    Parameters
    ----------
    v : ndarray, shape (n,)
        Velocity [m/s].
    v_max : float
        Largest allowed norm [m/s].

    Returns
    -------
    ndarray, shape (n,)
        ``v`` if ``‖v‖ ≤ v_max``, else ``v · v_max / ‖v‖``.
    """
    v = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(v))
    if n > v_max:
        return v * (v_max / n)
    return v.copy()


def rot_z(angle: float) -> np.ndarray:
    """Rotation about the world z axis by ``angle`` [rad] (positive = counter-clockwise
    seen from above = a left turn), shape (3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def reference_velocity(obs: Observation, k_goal: float, v_max: float) -> np.ndarray:
    """The thesis' ``v_ref``: toward the mission goal, or the pilot's stick velocity.

    Parameters
    ----------
    obs : Observation
        This tick's observation.
    k_goal : float
        Proportional gain toward the goal [1/s].
    v_max : float
        Saturation [m/s].

    Returns
    -------
    ndarray, shape (3,)
        ``sat(k_goal · (goal − p), v_max)`` for a waypoint mission, the (saturated) stick
        velocity otherwise, zero when the pilot asks for nothing.
    """
    pilot = obs.pilot
    if pilot.goal is not None:
        goal = as_vector(pilot.goal, 3, "pilot.goal")
        return saturate(k_goal * (goal - obs.state.position), v_max)
    if pilot.velocity is not None:
        return saturate(as_vector(pilot.velocity, 3, "pilot.velocity"), v_max)
    return np.zeros(3)


def as_vector(value: Any, n: int, name: str) -> np.ndarray:
    """``value`` as a finite float array of shape (n,), or :class:`InputError` naming it."""
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected {n} finite numbers, got {value!r}")
    return arr


def positive(name: str, value: float, allow_inf: bool = False) -> float:
    """``value`` as a float if > 0 (and finite unless ``allow_inf``), else
    :class:`ConfigError` naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected a positive number, got {value!r}") from None
    if not ((np.isfinite(x) or (allow_inf and x == np.inf)) and x > 0.0):
        raise ConfigError(f"{name}: expected a positive number, got {value!r}")
    return x


def filter_value(scenario: Any, key: str, default: float) -> float:
    """``scenario.filter[key]`` as a positive float, ``default`` if absent.

    ``scenario`` may be None (unit tests build controllers without a scenario).
    """
    table: Mapping[str, Any] = getattr(scenario, "filter", None) or {}
    return positive(f"filter.{key}", table.get(key, default))


def drone_radius(scenario: Any, default: float = RADIUS) -> float:
    """Body radius of the scenario's vehicle [m] (``default`` without one)."""
    return float(getattr(scenario, "radius", default))


def heading(v: np.ndarray, fallback: float) -> float:
    """Yaw [rad] of the horizontal part of ``v``; ``fallback`` when it is (nearly) zero."""
    if float(np.hypot(v[0], v[1])) < 1e-6:
        return float(fallback)
    return float(np.arctan2(v[1], v[0]))


def table_options(scenario: Any, table: str, allowed: tuple[str, ...]) -> dict[str, Any]:
    """Keyword options for a baseline from the scenario's ``[filter.<table>]`` sub-table.

    Parameters
    ----------
    scenario : Scenario or None
        Its raw ``filter`` mapping is read.
    table : str
        Sub-table name, e.g. ``"nsb"`` for ``[filter.nsb]``.
    allowed : tuple of str
        Option names the controller accepts.

    Raises
    ------
    ConfigError
        The sub-table is not a table, or names an unknown option.
    """
    raw: Mapping[str, Any] = getattr(scenario, "filter", None) or {}
    sub = raw.get(table, {})
    if not isinstance(sub, Mapping):
        raise ConfigError(f"filter.{table}: expected a table of options, got {sub!r}")
    unknown = sorted(set(sub) - set(allowed))
    if unknown:
        raise ConfigError(
            f"filter.{table}: unknown option(s) {', '.join(unknown)} "
            f"(known: {', '.join(sorted(allowed))})"
        )
    return dict(sub)
