"""Quadrotor model: parameters, state, casadi dynamics, hover trim and linearisation."""

from safefly.model.dynamics import (
    HoverTrim,
    dynamics_function,
    forces_from_wrench,
    hover_trim,
    integrator_function,
    linearize,
    rotor_speeds,
)
from safefly.model.params import PRESET_NAMES, QuadParams
from safefly.model.state import STATE_SIZE, VehicleState, rotation_zxy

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
