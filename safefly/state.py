"""The vehicle state value that crosses module boundaries.

The simulator integrates a flat 12-vector ``x = [p, v, euler, omega]``:

* ``p``     (3,) world position of the centre of mass [m]
* ``v``     (3,) world velocity [m/s]
* ``euler`` (3,) Z-X-Y Euler angles ``(phi, theta, psi)`` = (roll, pitch, yaw) [rad]
  (thesis eq. 3.18: yaw about z, then roll about the new x, then pitch about the new y)
* ``omega`` (3,) body angular rates ``(p, q, r)`` [rad/s]

:class:`VehicleState` is the readable, frozen view of that vector.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

STATE_SIZE = 12


def _zxy(phi: Any, theta: Any, psi: Any) -> list[list[Any]]:
    """The entries of thesis eq. 3.18 for angles (floats, or arrays of one shape)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return [
        [cp * ct - sf * sp * st, -cf * sp, cp * st + ct * sf * sp],
        [ct * sp + cp * sf * st, cf * cp, sp * st - cp * ct * sf],
        [-cf * st, sf, cf * ct],
    ]


def rotation_zxy(euler: np.ndarray) -> np.ndarray:
    """Body-to-world rotation of thesis eq. 3.18 (Z-X-Y Euler angles).

    Parameters
    ----------
    euler : ndarray, shape (3,)
        ``(phi, theta, psi)`` roll, pitch, yaw [rad].

    Returns
    -------
    ndarray, shape (3, 3)
        ``R`` with ``v_world = R @ v_body``.
    """
    phi, theta, psi = (float(a) for a in euler)
    return np.array(_zxy(phi, theta, psi))


def rotations_zxy(euler: np.ndarray) -> np.ndarray:
    """:func:`rotation_zxy` of many attitudes at once.

    Parameters
    ----------
    euler : ndarray, shape (k, 3)
        Roll, pitch, yaw per row [rad].

    Returns
    -------
    ndarray, shape (k, 3, 3)
    """
    e = np.asarray(euler, dtype=float).reshape(-1, 3)
    return np.moveaxis(np.array(_zxy(e[:, 0], e[:, 1], e[:, 2])), -1, 0)


@dataclass(frozen=True)
class VehicleState:
    """Snapshot of the rigid body at time ``t``.

    Attributes
    ----------
    t : float
        Time [s].
    position : ndarray, shape (3,)
        World position [m].
    velocity : ndarray, shape (3,)
        World velocity [m/s].
    euler : ndarray, shape (3,)
        Z-X-Y Euler angles ``(roll, pitch, yaw)`` [rad].
    omega : ndarray, shape (3,)
        Body rates ``(p, q, r)`` [rad/s].
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    euler: np.ndarray
    omega: np.ndarray

    @classmethod
    def from_vector(cls, t: float, x: np.ndarray) -> VehicleState:
        """Build from the simulator's flat state vector ``x`` (shape (12,))."""
        x = np.asarray(x, dtype=float).reshape(STATE_SIZE)
        return cls(float(t), x[0:3].copy(), x[3:6].copy(), x[6:9].copy(), x[9:12].copy())

    @property
    def yaw(self) -> float:
        """Heading ``psi`` [rad]."""
        return float(self.euler[2])

    @property
    def rotation(self) -> np.ndarray:
        """Body-to-world rotation, shape (3, 3)."""
        return rotation_zxy(self.euler)
