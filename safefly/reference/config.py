"""Configuration of the saturated 4th-order reference filter (thesis eq. 4.4–4.6)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safefly.defaults import V_MAX
from safefly.errors import ConfigError

VELOCITY_OMEGA0 = 10.0
"""Default velocity-mode triple pole [rad/s] (see ``docs/model.md``)."""
VELOCITY_A_MAX = 3.0
"""Default velocity-mode acceleration limit per axis [m/s²]."""
VELOCITY_J_MAX = 30.0
"""Default velocity-mode jerk limit per axis [m/s³]."""


@dataclass(frozen=True)
class ReferenceGains:
    """Cascade gains k1..k4 of eq. 4.6 [1/s each]."""

    k1: float
    k2: float
    k3: float
    k4: float


@dataclass(frozen=True)
class ReferenceConfig:
    """Reference filter settings.

    Attributes
    ----------
    v_max : float
        Velocity limit per axis [m/s] (thesis: 3 m/s).
    a_max : float
        Acceleration limit per axis [m/s²].
    j_max : float
        Jerk limit per axis [m/s³].
    zeta : float
        Relative damping ζ of eq. 4.4 [-].
    omega0 : float
        Natural frequency ω0 of eq. 4.4 [rad/s].
    dt : float
        Integration step of the filter [s] (RK4; default 1 ms).
    velocity_omega0 : float
        Velocity mode only: the velocity path (k2, k3, k4) gets a triple pole at
        ``-velocity_omega0`` [rad/s] (critically damped, no linear overshoot).
    velocity_a_max : float
        Velocity mode only: acceleration limit per axis [m/s²].
    velocity_j_max : float
        Velocity mode only: jerk limit per axis [m/s³].

    Notes
    -----
    The defaults a_max, j_max, ζ, ω0 were chosen (the thesis does not state them) so that
    the thesis' y-step (16 m, §5.2) reaches the goal in about 8.65 s with a critically
    damped look; see ``docs/model.md``.  They apply to position mode.  Velocity mode
    (the safety filter's setpoints) skips k1 and has its own, faster tuning so that the
    vehicle follows a velocity step in a few tenths of a second instead of ≈ 0.75 s; its
    limits stay well inside the 35° tilt limit (g·tan 35° ≈ 6.9 m/s²).
    """

    v_max: float = V_MAX
    a_max: float = 2.0
    j_max: float = 4.0
    zeta: float = 1.0
    omega0: float = 2.0
    dt: float = 0.001
    velocity_omega0: float = VELOCITY_OMEGA0
    velocity_a_max: float = VELOCITY_A_MAX
    velocity_j_max: float = VELOCITY_J_MAX

    def __post_init__(self) -> None:
        keys = ("v_max", "a_max", "j_max", "zeta", "omega0", "dt")
        keys += ("velocity_omega0", "velocity_a_max", "velocity_j_max")
        for key in keys:
            value = float(getattr(self, key))
            if not np.isfinite(value) or value <= 0.0:
                raise ConfigError(
                    f"ReferenceConfig.{key} must be a finite positive number, got {value!r}"
                )
            object.__setattr__(self, key, value)
        if self.dt > 0.01:
            raise ConfigError(f"ReferenceConfig.dt must be <= 0.01 s, got {self.dt}")

    @property
    def gains(self) -> ReferenceGains:
        """k1..k4 from eq. 4.6 (matching the linear cascade to eq. 4.4)."""
        z, w = self.zeta, self.omega0
        k4 = 4.0 * z * w
        k3 = (2.0 + 4.0 * z**2) * w**2 / k4
        k2 = 4.0 * z * w**3 / (k4 * k3)
        k1 = w**4 / (k4 * k3 * k2)
        return ReferenceGains(k1, k2, k3, k4)

    @property
    def velocity_gains(self) -> ReferenceGains:
        """k2..k4 of velocity mode [1/s]; ``k1`` is unused there (reported as 0).

        The velocity path ``d³vel/dt³ = k4 (k3 (k2 (v_d - vel) - acc) - jerk)`` has the
        characteristic polynomial ``s³ + k4 s² + k3 k4 s + k2 k3 k4``; matching
        ``(s + ω)³`` gives ``k4 = 3ω``, ``k3 = ω``, ``k2 = ω/3``.
        """
        w = self.velocity_omega0
        return ReferenceGains(0.0, w / 3.0, w, 3.0 * w)
