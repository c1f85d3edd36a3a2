"""Quadrotor model: parameters, state, casadi dynamics, hover trim and linearisation.

The state and parameters load without casadi; the casadi dynamics load on first use, so
the onboard filter (which needs :class:`VehicleState`) does not import casadi.
"""

from importlib import import_module
from typing import Any

from safefly.model.params import PRESET_NAMES, QuadParams
from safefly.state import STATE_SIZE, VehicleState, rotation_zxy

_DYNAMICS = (
    "HoverTrim",
    "dynamics_function",
    "forces_from_wrench",
    "hover_trim",
    "integrator_function",
    "linearize",
    "rotor_speeds",
)


def __getattr__(name: str) -> Any:
    if name in _DYNAMICS:
        return getattr(import_module("safefly.model.dynamics"), name)
    raise AttributeError(f"module 'safefly.model' has no attribute {name!r}")


__all__ = [
    "PRESET_NAMES",
    "STATE_SIZE",
    "HoverTrim",
    "QuadParams",
    "VehicleState",
    "dynamics_function",
    "forces_from_wrench",
    "hover_trim",
    "integrator_function",
    "linearize",
    "rotation_zxy",
    "rotor_speeds",
]
