"""MAVLink's NED / FRD frames ↔ safefly's z-up world and x-forward, y-left, z-up body.

MAVLink's local frame is NED (x north, y east, z down) and its body frame FRD (x forward,
y right, z down). safefly's world and body frames are z-up and right-handed. The bridge
maps them with one fixed rotation, ``C = diag(1, -1, -1)`` (180° about x):

* world ``(x, y, z) = (north, −east, −down) + origin`` — world x points north, y west,
  z up; ``origin`` is where the NED origin (the autopilot's EKF origin) lies in the world
  frame [m];
* body ``(x, y, z) = (forward, −right, −down)``;
* rotations ``R_world_body = C · R_ned_frd · C``; heading ``yaw_world = −yaw_ned``.

Vectors (velocities) use ``C`` without the origin.
"""

from __future__ import annotations

import math

import numpy as np

from safefly.errors import InputError

NED_FLIP = np.diag([1.0, -1.0, -1.0])
"""``C``: maps NED to the z-up world and FRD to the z-up body frame (and back)."""
NED_FLIP.flags.writeable = False


def _vec3(name: str, value: object) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise InputError(f"{name} must be 3 finite numbers, got {value!r}")
    return v


def ned_to_world(p_ned: object, origin: object = (0.0, 0.0, 0.0)) -> np.ndarray:
    """World position [m], shape (3,), of the NED position ``p_ned`` [m]."""
    return NED_FLIP @ _vec3("p_ned", p_ned) + _vec3("origin", origin)


def world_to_ned(p_world: object, origin: object = (0.0, 0.0, 0.0)) -> np.ndarray:
    """NED position [m], shape (3,), of the world position ``p_world`` [m]."""
    return NED_FLIP @ (_vec3("p_world", p_world) - _vec3("origin", origin))


def flip(vector: object) -> np.ndarray:
    """A vector (3,) between NED and world, or FRD and body (its own inverse)."""
    return NED_FLIP @ _vec3("vector", vector)


def euler_ned_to_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Body-to-world rotation (3, 3) in safefly's frames from MAVLink ``ATTITUDE`` angles.

    ``roll``, ``pitch``, ``yaw`` [rad] are the aerospace Z-Y-X angles of FRD in NED.
    """
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    r_ned = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    return NED_FLIP @ r_ned @ NED_FLIP


def rotation_to_euler_ned(rotation: np.ndarray) -> tuple[float, float, float]:
    """``(roll, pitch, yaw)`` [rad] for ``ATTITUDE`` from a body-to-world rotation (3, 3)."""
    r = NED_FLIP @ np.asarray(rotation, dtype=float) @ NED_FLIP
    pitch = -math.asin(max(-1.0, min(1.0, float(r[2, 0]))))
    roll = math.atan2(float(r[2, 1]), float(r[2, 2]))
    yaw = math.atan2(float(r[1, 0]), float(r[0, 0]))
    return roll, pitch, yaw


def quaternion_to_rotation(q: object) -> np.ndarray:
    """Body-to-world rotation (3, 3) from an ``ODOMETRY`` quaternion ``(w, x, y, z)`` (FRD→NED).

    Raises
    ------
    InputError
        Not 4 finite numbers or (near) zero norm.
    """
    w, x, y, z = (float(c) for c in np.asarray(q, dtype=float).reshape(4))
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(n) or n < 1e-6:
        raise InputError(f"quaternion must be finite and non-zero, got {q!r}")
    w, x, y, z = w / n, x / n, y / n, z / n
    r_ned = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    return NED_FLIP @ r_ned @ NED_FLIP


def world_yaw(rotation: np.ndarray) -> float:
    """Heading [rad] of the body x axis in the world frame (counter-clockwise from world x)."""
    r = np.asarray(rotation, dtype=float)
    return math.atan2(float(r[1, 0]), float(r[0, 0]))
