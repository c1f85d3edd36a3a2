"""Gains and loop rates of the low-level controllers (thesis eq. 5.1–5.2)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from safefly.defaults import V_MAX
from safefly.errors import ConfigError

POSITION_FORMS: tuple[str, ...] = ("trajectory", "hover")


def _vec3(owner: str, name: str, value: object, positive: bool = True) -> np.ndarray:
    arr = np.array(value, dtype=float).reshape(-1)
    if arr.shape == (1,):
        arr = np.repeat(arr, 3)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{owner}.{name} must be 3 finite numbers, got {value!r}")
    if positive and np.any(arr <= 0.0):
        raise ConfigError(f"{owner}.{name} must be positive, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _positive(owner: str, name: str, value: object) -> float:
    v = float(value)  # type: ignore[arg-type]
    if not np.isfinite(v) or v <= 0.0:
        raise ConfigError(f"{owner}.{name} must be a finite positive number, got {value!r}")
    return v


@dataclass(frozen=True)
class PositionGains:
    """Position PD (eq. 3.53–3.61) settings.

    Attributes
    ----------
    kp : ndarray, shape (3,)
        Proportional gains per world axis [1/s²] (thesis eq. 5.1: 15, 15, 30).
    kd : ndarray, shape (3,)
        Derivative gains per world axis [1/s] (thesis eq. 5.1: 17, 12, 10).
    form : {"trajectory", "hover"}
        ``"trajectory"`` (eq. 3.59–3.61): position error only normal to the reference
        velocity, plus reference velocity and acceleration feed-forward; ``"hover"``
        (eq. 3.55–3.58): full position error, zero velocity reference.
    v_max : float
        Reference velocity feed-forward saturation per axis [m/s] (thesis: 3).
    tilt_max : float
        Limit on the desired roll and pitch and on the tilt of the thrust [rad] (35°).
    v_blend : float
        Speed [m/s] below which the trajectory form turns smoothly back into full
        position feedback: the tangential error is weighted by
        ``v_blend² / (v_blend² + |v_T|²)`` so the hover error is corrected at rest.
    yaw_rate_max : float
        Limit on the commanded yaw rate [rad/s].
    yaw_time_constant : float
        Time constant of the first-order yaw approach [s].
    tilt_compensation : bool
        Divide u1 by cos(roll) cos(pitch) so the vertical thrust equals m (g + a_z)
        (an addition to eq. 3.55 that keeps altitude while accelerating).
    """

    kp: np.ndarray = field(default_factory=lambda: np.array([15.0, 15.0, 30.0]))
    kd: np.ndarray = field(default_factory=lambda: np.array([17.0, 12.0, 10.0]))
    form: str = "trajectory"
    v_max: float = V_MAX
    tilt_max: float = float(np.deg2rad(35.0))
    v_blend: float = 0.3
    yaw_rate_max: float = float(np.deg2rad(90.0))
    yaw_time_constant: float = 0.5
    tilt_compensation: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", _vec3("PositionGains", "kp", self.kp))
        object.__setattr__(self, "kd", _vec3("PositionGains", "kd", self.kd))
        if self.form not in POSITION_FORMS:
            raise ConfigError(
                f"PositionGains.form must be one of {POSITION_FORMS}, got {self.form!r}"
            )
        for key in ("v_max", "v_blend", "yaw_rate_max", "yaw_time_constant"):
            object.__setattr__(self, key, _positive("PositionGains", key, getattr(self, key)))
        tilt = _positive("PositionGains", "tilt_max", self.tilt_max)
        if tilt >= np.pi / 2 - 1e-3:
            raise ConfigError(f"PositionGains.tilt_max must be below 90°, got {tilt} rad")
        object.__setattr__(self, "tilt_max", tilt)


@dataclass(frozen=True)
class AttitudeGains:
    """Attitude PD (eq. 3.51): ``u2 = I (kp (Θ_des − Θ) + kd (ω_des − ω))``.

    Attributes
    ----------
    kp : ndarray, shape (3,)
        Angle gains (roll, pitch, yaw) [1/s²].
    kd : ndarray, shape (3,)
        Rate gains [1/s].

    Notes
    -----
    The default (900, 60) is critically damped at 30 rad/s and stable when the loop is
    sampled at 100 Hz with a zero-order hold (spectral radius 0.80).  The thesis' gains
    (3000, 300; :meth:`thesis`) were evaluated inside ode45, i.e. continuously; sampled
    at 100 Hz they are unstable (kd dt = 3 > 2, spectral radius 2.05), at 1 kHz they are
    fine (0.99).  Use them with ``Rates(attitude_hz=1000)``.
    """

    kp: np.ndarray = field(default_factory=lambda: np.array([900.0, 900.0, 900.0]))
    kd: np.ndarray = field(default_factory=lambda: np.array([60.0, 60.0, 60.0]))

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", _vec3("AttitudeGains", "kp", self.kp))
        object.__setattr__(self, "kd", _vec3("AttitudeGains", "kd", self.kd))

    @classmethod
    def thesis(cls) -> AttitudeGains:
        """Thesis eq. 5.2 (Kp = 3000, Kd = 300): stable only with a fast (≥ ~200 Hz) loop."""
        return cls(kp=np.full(3, 3000.0), kd=np.full(3, 300.0))


@dataclass(frozen=True)
class Gains:
    """All low-level gains: position PD and attitude PD."""

    position: PositionGains = field(default_factory=PositionGains)
    attitude: AttitudeGains = field(default_factory=AttitudeGains)


@dataclass(frozen=True)
class Rates:
    """Loop rates of the low-level stack.

    Attributes
    ----------
    position_hz : float
        Position PD (and high-level) rate [Hz], zero-order hold between samples.
    attitude_hz : float
        Attitude PD rate [Hz]; must be an integer multiple of ``position_hz``.
    dynamics_dt : float
        RK4 step of the rigid-body dynamics [s] (≤ 1 ms by default policy; must divide
        the attitude period).
    """

    position_hz: float = 20.0
    attitude_hz: float = 100.0
    dynamics_dt: float = 0.001

    def __post_init__(self) -> None:
        for key in ("position_hz", "attitude_hz", "dynamics_dt"):
            object.__setattr__(self, key, _positive("Rates", key, getattr(self, key)))
        _ratio("Rates: attitude_hz / position_hz", self.attitude_hz / self.position_hz)
        _ratio("Rates: attitude period / dynamics_dt", 1.0 / (self.attitude_hz * self.dynamics_dt))

    @property
    def position_dt(self) -> float:
        """Position-control period [s]."""
        return 1.0 / self.position_hz

    @property
    def attitude_dt(self) -> float:
        """Attitude-control period [s]."""
        return 1.0 / self.attitude_hz

    @property
    def attitude_per_position(self) -> int:
        """Attitude ticks per position tick."""
        return round(self.attitude_hz / self.position_hz)

    @property
    def dynamics_per_attitude(self) -> int:
        """Dynamics steps per attitude tick."""
        return round(1.0 / (self.attitude_hz * self.dynamics_dt))


def _ratio(what: str, value: float) -> int:
    n = round(value)
    if n < 1 or abs(value - n) > 1e-6 * max(1.0, value):
        raise ConfigError(f"{what} must be an integer >= 1, got {value:.6g}")
    return n
