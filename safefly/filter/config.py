"""Configuration of the safety filter."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from safefly.braking_law import BrakingLaw
from safefly.defaults import A_BRAKE, D_SAFE, RADIUS, T_DELAY, V_MAX
from safefly.errors import ConfigError
from safefly.validation import check_numbers

#: Declared range noise widens ``d_safe`` by this many standard deviations.
NOISE_SIGMAS = 3.0


@dataclass(frozen=True)
class FilterConfig:
    """Parameters of :class:`~safefly.filter.core.SafetyFilter` (SI units, radians).

    Attributes
    ----------
    d_safe : float
        Clearance to keep between the body and any surface [m].
    radius : float
        Body radius [m] (a sphere around the centre of mass).
    a_brake : float
        Deceleration the filter relies on for stopping [m/s²]. Default 3 m/s²: the
        reference filter's velocity-mode acceleration limit, so the vehicle is never
        asked to brake harder than it will.
    t_delay : float
        Reaction delay before braking starts: radar period + control lag [s].
        Default 1.0 s, measured on the simulated vehicle
        (:mod:`safefly.calibrate.braking`): its stops from 0.2–3 m/s need only
        0.38 s, but near the margin ``v_stop ≈ D/t_delay`` closes a first-order loop
        around the ≈ 0.35 s velocity lag that rings for shorter delays (linearised:
        real poles need ``t_delay ≥ 9.5/ω_v`` = 0.95 s for ω_v = 10 rad/s; the full
        loop needs 1.0 s). ``tests/test_braking_model.py`` re-measures the vehicle and
        fails if these defaults stop being conservative. Re-measure for your vehicle.
    t_lag : float
        Lag compensation [s] (≥ 0; 0, the default, turns it off): given the vehicle
        state, each row group (a sensor's cone, a target's, a remembered point's) that
        the actual velocity approaches at ``ρ̇ = max u·v > 0`` gets the stopping speed
        of ``d − t_lag·ρ̇`` (:class:`~safefly.braking_law.Lag`). This damps the approach,
        so ``t_delay`` can come down towards what the stops need: ``t_delay = 0.5``,
        ``t_lag = 0.25`` stop the simulated vehicle at ``d_safe`` about 0.5 s sooner
        (``docs/filter.md``, "Lag compensation"; ``safefly calibrate`` suggests values).
    v_max : float
        Speed box per world axis [m/s] (thesis: 3 m/s).
    a_max : float
        Acceleration for the soft reachable-velocity rows |v − v_now| ≤ a_max·dt
        [m/s²]. Default 10 m/s²: the rows compare against the actual velocity, which lags
        the command, so they must not throttle below the reference's own 3 m/s².
    dt : float
        Filter period Δt [s] (20 Hz).
    weights : tuple of 3 floats
        Diagonal pilot-tracking weights W (x, y, z) [-].
    smoothing : float
        λ of λ‖v − v_prev‖² (applied only when a braking row is finite) [-].
    slack_weight : float
        ρ, price of slack on the soft rows [-].
    cone_samples : tuple of 2 ints
        Corners per sensor pyramid (azimuth, elevation), each ≥ 2.
    target_angle_noise : float
        Angular uncertainty of a target bearing [rad].
    max_targets : int
        Target slots per sensor in ``targets`` mode.
    stale_timeout : float
        A reading older than this is stale and the sensor is treated as blocked [s].
    t_safe : float
        Time-to-collision threshold for reporting a pilot override [s].
    backend : str
        ``"daqp"`` (default: exact and fastest on the filter's own QPs, see
        ``docs/solvers.md``), ``"osqp"`` (native, set up once, update + warm start) or
        ``"qpsolvers:<name>"``.
    eps : float
        Tolerance of iterative backends.
    max_tasks : int
        Level-2 task slots.
    boolean_memory : bool
        Controllers (:class:`~safefly.filter.controller.SafetyController`, the hybrid)
        turn ``boolean`` scans into conservative ``range`` scans through a
        :class:`~safefly.radar.free_space.FreeSpaceMemory` (see ``docs/radar.md``).
        :class:`~safefly.filter.core.SafetyFilter` itself ignores it.
    hold_altitude : bool
        :class:`~safefly.filter.controller.SafetyController` adds a level-2
        :class:`~safefly.tasks.altitude.HoldAltitude` for stick pilots (no goal, no
        wall-follow) while the vertical stick is inside ``hold_deadband``, holding the
        altitude latched when it was released (see ``docs/filter.md``). Needs
        ``max_tasks ≥ 1``. :class:`~safefly.filter.core.SafetyFilter` itself ignores it.
    hold_deadband : float
        Vertical stick speeds ``|v_pilot,z|`` up to this count as "no climb" [m/s].
    hold_gain : float
        Gain ``k`` of the hold ``v_z = k·(z* − z)`` [1/s].
    hold_rate : float
        Largest climb/descent rate the hold commands [m/s].
    noise_std : float
        Declared range noise of the radar, standard deviation [m]. The filter keeps
        ``d_safe + 3·noise_std`` (:attr:`margin`) from what it reads.
    persistence : bool
        Remember recent detections as world-frame points
        (:mod:`safefly.radar.persistence`): a miss or a far outlier does not erase a
        detection, and one that leaves every sensor's view is still kept clear of.
        Needs the vehicle state (position); ``range`` and ``targets`` scans only.
    persist_scans : int
        A remembered point inside a sensor's view is dropped after this many readings
        beyond it in a row; a detection survives ``persist_scans − 1`` misses in a row.
    persist_age : float
        A remembered point is forgotten this long after it was last seen [s].
    persist_tolerance : float
        A reading more than this beyond a remembered point is not believed; one within
        it sees the point again [m].
    surfaces : bool
        With ``persistence``, a detection (or a remembered point out of view) that lies
        on a plane of remembered target points gets that plane's rows instead of its
        bearing cone (:meth:`~safefly.radar.persistence.PointMemory.planes`; see
        ``docs/filter.md``, "Slides in targets mode"). On by default.
    surface_radius : float
        Neighbourhood of a point for its plane [m].
    surface_points : int
        Target points a plane needs in the neighbourhood (>= 3).
    surface_extent : float
        Their extent along both axes of the plane [m].
    surface_tolerance : float
        The points and the detection lie within this of the plane [m]: at least the
        radar's position noise (3σ) at the ranges it reports.
    blind_zones : bool
        Keep the command out of directions no sensor covers
        (:mod:`safefly.constraints.coverage`).
    blind_margin : float
        Angle the command keeps from blind directions [rad] (capped per face at its
        half-angle; TOML also ``blind_margin_deg``). Default 0: a command anywhere inside
        the home sensor's pyramid passes.
    recovery : bool
        Inside the margin, retreat to it (:mod:`safefly.tasks.recovery`, a level-0 task
        in a slot of its own).
    recovery_gain : float
        Retreat speed per metre inside the margin [1/s].
    recovery_speed : float
        Largest retreat speed [m/s].
    """

    d_safe: float = D_SAFE
    radius: float = RADIUS
    a_brake: float = A_BRAKE
    t_delay: float = T_DELAY
    t_lag: float = 0.0
    v_max: float = V_MAX
    a_max: float = 10.0
    dt: float = 0.05
    weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    smoothing: float = 0.05
    slack_weight: float = 1e3
    cone_samples: tuple[int, int] = (5, 3)
    target_angle_noise: float = math.radians(5.0)
    max_targets: int = 3
    stale_timeout: float = 0.25
    t_safe: float = 2.0
    backend: str = "daqp"
    eps: float = 1e-5
    max_tasks: int = 2
    boolean_memory: bool = True
    hold_altitude: bool = True
    hold_deadband: float = 0.05
    hold_gain: float = 1.0
    hold_rate: float = 1.0
    noise_std: float = 0.0
    persistence: bool = True
    persist_scans: int = 20
    persist_age: float = 30.0
    persist_tolerance: float = 0.3
    surfaces: bool = True
    surface_radius: float = 4.0
    surface_points: int = 6
    surface_extent: float = 1.0
    surface_tolerance: float = 0.05
    blind_zones: bool = True
    blind_margin: float = 0.0
    recovery: bool = True
    recovery_gain: float = 1.5
    recovery_speed: float = 0.5

    @property
    def margin(self) -> float:
        """Clearance the rows keep from a reading: ``d_safe + 3·noise_std`` [m]."""
        return self.d_safe + NOISE_SIGMAS * self.noise_std

    @property
    def braking(self) -> BrakingLaw:
        """The braking law of the filter's rows: ``BrakingLaw(margin, radius, a_brake,
        t_delay)``."""
        return BrakingLaw.shared(self.margin, self.radius, self.a_brake, self.t_delay)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check every field.

        Raises
        ------
        ConfigError
            Naming the first bad field and its value.
        """
        positive = ("radius", "a_brake", "v_max", "a_max", "dt", "slack_weight")
        positive += ("stale_timeout", "t_safe", "eps", "hold_gain", "hold_rate", "persist_age")
        positive += ("recovery_gain", "recovery_speed")
        positive += ("surface_radius", "surface_extent", "surface_tolerance")
        nonneg = ("d_safe", "t_delay", "t_lag", "smoothing", "target_angle_noise")
        nonneg += ("hold_deadband",)
        nonneg += ("noise_std", "persist_tolerance", "blind_margin")
        check_numbers(self, "filter", positive, nonneg)
        if len(self.weights) != 3 or not all(
            isinstance(w, int | float) and math.isfinite(w) and w > 0 for w in self.weights
        ):
            raise ConfigError(f"filter.weights must be 3 positive numbers, got {self.weights!r}")
        cs = self.cone_samples
        if len(cs) != 2 or not all(isinstance(c, int) and not isinstance(c, bool) for c in cs):
            raise ConfigError(f"filter.cone_samples must be 2 integers, got {cs!r}")
        if min(cs) < 2 or max(cs) > 15:
            raise ConfigError(f"filter.cone_samples must be in [2, 15], got {cs!r}")
        for name in ("max_targets", "max_tasks"):
            val = getattr(self, name)
            if not isinstance(val, int) or isinstance(val, bool) or not 0 <= val <= 16:
                raise ConfigError(f"filter.{name} must be an integer in [0, 16], got {val!r}")
        w = self.surface_points
        if not isinstance(w, int) or isinstance(w, bool) or not 3 <= w <= 1000:
            raise ConfigError(f"filter.surface_points must be an integer in [3, 1000], got {w!r}")
        w = self.persist_scans
        if not isinstance(w, int) or isinstance(w, bool) or not 1 <= w <= 200:
            raise ConfigError(f"filter.persist_scans must be an integer in [1, 200], got {w!r}")
        if self.target_angle_noise >= math.radians(30):
            raise ConfigError(
                f"filter.target_angle_noise must be < 30° (0.52 rad), got {self.target_angle_noise}"
            )
        flags = ("boolean_memory", "hold_altitude", "persistence", "blind_zones", "recovery")
        for name in (*flags, "surfaces"):
            flag = getattr(self, name)
            if not isinstance(flag, bool):
                raise ConfigError(f"filter.{name} must be true or false, got {flag!r}")
        if not isinstance(self.backend, str) or not self.backend:
            raise ConfigError(f"filter.backend must be a backend name, got {self.backend!r}")

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any] | None) -> FilterConfig:
        """Build from a raw mapping (the TOML ``[filter]`` table).

        Lists become tuples; ``target_angle_noise_deg`` is accepted in degrees.

        Raises
        ------
        ConfigError
            Unknown key (named) or a bad value.
        """
        if table is None:
            return cls()
        if not isinstance(table, Mapping):
            raise ConfigError(f"[filter] must be a table, got {type(table).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        kwargs: dict[str, Any] = {}
        for key, val in table.items():
            if key in ("target_angle_noise_deg", "blind_margin_deg"):
                if not isinstance(val, int | float) or isinstance(val, bool):
                    raise ConfigError(f"filter.{key} must be a number, got {val!r}")
                kwargs[key.removesuffix("_deg")] = math.radians(val)
                continue
            if key not in names:
                raise ConfigError(f"unknown filter key {key!r}; known keys: {sorted(names)}")
            kwargs[key] = tuple(val) if isinstance(val, list) else val
        for key in ("weights",):
            if key in kwargs and isinstance(kwargs[key], tuple):
                kwargs[key] = tuple(float(w) if isinstance(w, int) else w for w in kwargs[key])
        try:
            return cls(**kwargs)
        except TypeError as exc:
            raise ConfigError(f"bad [filter] table: {exc}") from exc

    def replace(self, **changes: Any) -> FilterConfig:
        """Copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)
