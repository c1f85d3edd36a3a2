"""Physical parameters of the quadrotor (SI units) and the named presets.

Two presets are provided:

* ``"meam620"`` – the Nano+ quadrotor of the UPenn MEAM620 MATLAB simulator that
  the thesis' simulator is built on ([23] in the thesis): ``nanoplus.m`` gives
  m = 0.176 kg, L = 0.086 m, the inertia tensor below, ``maxF = 2.5 m g``,
  ``minF = 0.05 m g`` (total thrust).  The rotor constants are those of the GRASP
  testbed paper (Michael, Mellinger, Lindsey, Kumar, IEEE RAM 2010):
  kF = 6.11e-8 N/rpm², kM = 1.5e-9 N m/rpm², converted to rad/s here.
* ``"inspection"`` – a ~1.5 kg inspection quadrotor carrying a radar ring
  (450 mm class frame, 10" propellers).  Assumptions: arm 0.225 m, thrust-to-weight
  2.2, inertia from a 1.0 kg central body (0.2 x 0.2 x 0.1 m box) plus four 60 g
  motors at the arm tips plus 0.2 kg of radars on a 0.12 m ring; kF chosen so hover
  is at ~5300 rpm (typical of 10" props), gamma = kM/kF = 0.016 m (typical
  torque/thrust ratio of 10" props).  Body radius 0.4 m (propeller tips).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from safefly.defaults import RADIUS
from safefly.errors import ConfigError

_RPM_TO_RAD_S = 2.0 * np.pi / 60.0


def _finite_positive(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise ConfigError(f"QuadParams.{name} must be a finite positive number, got {value!r}")
    return value


@dataclass(frozen=True)
class QuadParams:
    """Physical parameters of a '+' quadrotor (thesis eq. 3.35–3.44).

    Attributes
    ----------
    mass : float
        Total mass m [kg].
    arm_length : float
        Distance L from the centre of mass to each rotor axis [m].
    inertia : ndarray, shape (3, 3)
        Body inertia tensor about the centre of mass [kg m²], symmetric positive definite.
    k_f : float
        Thrust coefficient kF in F_i = kF Ω_i² [N/(rad/s)²].
    k_m : float
        Drag-torque coefficient kM in M_i = kM Ω_i² [N m/(rad/s)²].
    f_min : float
        Minimum thrust of one rotor [N] (≥ 0).
    f_max : float
        Maximum thrust of one rotor [N].
    g : float
        Gravitational acceleration [m/s²].
    radius : float
        Radius of the sphere enclosing the drone body [m] (clearance is measured from it).
    name : str
        Preset name (informational).
    """

    mass: float
    arm_length: float
    inertia: np.ndarray
    k_f: float
    k_m: float
    f_min: float
    f_max: float
    g: float = 9.81
    radius: float = RADIUS
    name: str = field(default="custom", compare=False)

    def __post_init__(self) -> None:
        for key in ("mass", "arm_length", "k_f", "k_m", "f_max", "g", "radius"):
            object.__setattr__(self, key, _finite_positive(key, getattr(self, key)))
        f_min = float(self.f_min)
        if not np.isfinite(f_min) or f_min < 0.0:
            raise ConfigError(f"QuadParams.f_min must be finite and >= 0, got {f_min!r}")
        if f_min >= self.f_max:
            raise ConfigError(
                f"QuadParams.f_min ({f_min}) must be smaller than f_max ({self.f_max})"
            )
        object.__setattr__(self, "f_min", f_min)
        if 4.0 * self.f_max <= self.mass * self.g:
            raise ConfigError(
                f"QuadParams: 4 * f_max = {4 * self.f_max:.3f} N cannot lift the weight "
                f"m g = {self.mass * self.g:.3f} N"
            )
        if 4.0 * f_min >= self.mass * self.g:
            raise ConfigError(
                f"QuadParams: 4 * f_min = {4 * f_min:.3f} N exceeds the weight "
                f"m g = {self.mass * self.g:.3f} N, the drone cannot hover"
            )
        inertia = np.array(self.inertia, dtype=float)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
            raise ConfigError(
                f"QuadParams.inertia must be a finite (3, 3) matrix or (3,) diagonal, "
                f"got shape {inertia.shape}"
            )
        if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12 * np.abs(inertia).max()):
            raise ConfigError("QuadParams.inertia must be symmetric")
        if np.linalg.eigvalsh(inertia).min() <= 0.0:
            raise ConfigError("QuadParams.inertia must be positive definite")
        inertia.setflags(write=False)
        object.__setattr__(self, "inertia", inertia)

    # ------------------------------------------------------------------ derived
    @property
    def gamma(self) -> float:
        """Torque-to-thrust ratio gamma = kM / kF [m] (thesis eq. 3.41)."""
        return self.k_m / self.k_f

    @property
    def weight(self) -> float:
        """Weight m g [N]."""
        return self.mass * self.g

    @property
    def hover_force(self) -> float:
        """Per-rotor hover thrust m g / 4 [N] (thesis eq. 3.46)."""
        return self.weight / 4.0

    @property
    def thrust_to_weight(self) -> float:
        """Maximum total thrust over weight, 4 f_max / (m g) [-]."""
        return 4.0 * self.f_max / self.weight

    def mixer(self) -> np.ndarray:
        """Mixing matrix M of thesis eq. 3.44, shape (4, 4): ``[u1, u2] = M @ F``.

        Rotor 1 on +x, 2 on +y, 3 on -x, 4 on -y; ``u1`` total thrust [N],
        ``u2`` body torques [N m].
        """
        L, g = self.arm_length, self.gamma
        return np.array(
            [[1.0, 1.0, 1.0, 1.0], [0.0, L, 0.0, -L], [-L, 0.0, L, 0.0], [g, -g, g, -g]]
        )

    def with_(self, **changes: object) -> QuadParams:
        """Copy with some fields replaced (validated again)."""
        return replace(self, **changes)

    # ------------------------------------------------------------------ presets
    @classmethod
    def meam620(cls) -> QuadParams:
        """The Nano+ quadrotor of the MEAM620 simulator used by the thesis (0.176 kg)."""
        m, g = 0.176, 9.81
        return cls(
            mass=m,
            arm_length=0.086,
            inertia=np.array(
                [[0.00025, 0.0, 2.55e-6], [0.0, 0.000232, 0.0], [2.55e-6, 0.0, 0.0003738]]
            ),
            k_f=6.11e-8 / _RPM_TO_RAD_S**2,
            k_m=1.5e-9 / _RPM_TO_RAD_S**2,
            f_min=0.05 * m * g / 4.0,
            f_max=2.5 * m * g / 4.0,
            g=g,
            radius=0.3,
            name="meam620",
        )

    @classmethod
    def inspection(cls) -> QuadParams:
        """A realistic ~1.5 kg radar-carrying inspection quadrotor (see module docstring)."""
        m, g, L = 1.5, 9.81, 0.225
        hover = m * g / 4.0
        omega_hover = 5300.0 * _RPM_TO_RAD_S
        k_f = hover / omega_hover**2
        # body box 1.0 kg (0.2 x 0.2 x 0.1 m), 4 motors 60 g at L, radars 0.2 kg on r = 0.12 m
        body_xx = 1.0 / 12.0 * (0.2**2 + 0.1**2)
        body_zz = 1.0 / 12.0 * (0.2**2 + 0.2**2)
        motors_xx, motors_zz = 2 * 0.06 * L**2, 4 * 0.06 * L**2
        ring_xx, ring_zz = 0.5 * 0.2 * 0.12**2, 0.2 * 0.12**2
        ixx = body_xx + motors_xx + ring_xx
        izz = body_zz + motors_zz + ring_zz
        return cls(
            mass=m,
            arm_length=L,
            inertia=np.diag([ixx, ixx, izz]),
            k_f=k_f,
            k_m=0.016 * k_f,
            f_min=0.05 * hover,
            f_max=2.2 * hover,
            g=g,
            radius=0.4,
            name="inspection",
        )

    @classmethod
    def preset(cls, name: str) -> QuadParams:
        """Preset by name: ``"meam620"`` or ``"inspection"``.

        Raises
        ------
        ConfigError
            If ``name`` is not a known preset.
        """
        presets = {"meam620": cls.meam620, "inspection": cls.inspection}
        key = str(name).strip().lower()
        if key not in presets:
            raise ConfigError(
                f"unknown QuadParams preset {name!r}; known presets: {sorted(presets)}"
            )
        return presets[key]()


PRESET_NAMES: tuple[str, ...] = ("meam620", "inspection")
