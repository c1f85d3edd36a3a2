"""Configuration of the saturated 4th-order reference filter (thesis eq. 4.4–4.6)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safefly.errors import ConfigError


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

    Notes
    -----
    The defaults a_max, j_max, ζ, ω0 were chosen (the thesis does not state them) so that
    the thesis' y-step (16 m, §5.2) reaches the goal in about 8.65 s with a critically
    damped look; see ``docs/model.md``.
    """

    v_max: float = 3.0
    a_max: float = 2.0
    j_max: float = 4.0
    zeta: float = 1.0
    omega0: float = 2.0
    dt: float = 0.001

    def __post_init__(self) -> None:
        for key in ("v_max", "a_max", "j_max", "zeta", "omega0", "dt"):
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
