"""The radar scan value: what one tick of the radar array hands to the filter.

Geometry of a sensor (a *sector*): a convex pyramid with its apex at the drone's
centre, bounded by two azimuth half-planes at ``±half_width`` around the
boresight and two elevation planes at ``±half_height`` measured in the vertical
plane through the boresight. For the up/down sensors the same pyramid is built
around a vertical boresight (``half_width`` and ``half_height`` then both act as
half-angles about the boresight). All directions are in the **body** frame; the
scan carries the body-to-world rotation at which it was taken so consumers can
rotate sectors into the world frame.

Output levels (``mode``):

* ``"boolean"`` – ``detected[i]`` only; ``ranges`` is all ``nan``;
* ``"range"``   – ``ranges[i]`` is the distance [m] from the drone's centre to
  the nearest surface inside sector ``i`` (``inf`` if none within ``max_range``);
* ``"targets"`` – as ``"range"`` plus ``targets[i]``: an array (k, 4) of
  detections ``[range, ux, uy, uz]`` (range in m, unit direction in body frame).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from typing import TYPE_CHECKING, Any, TypedDict, Unpack

import numpy as np

from safefly.errors import InputError

if TYPE_CHECKING:  # safefly.radar.config imports this module
    from safefly.radar.config import RadarConfig

RADAR_MODES = ("boolean", "range", "targets")


class ScanFields(TypedDict, total=False):
    """The fields the :class:`RadarScan` constructors fill in unless given.

    Attributes
    ----------
    t : float
        Scan time [s] (default 0).
    rotation : ndarray, shape (3, 3)
        Body-to-world rotation (default: level, facing +x); checked by
        :func:`check_rotation`.
    stamps : float, sequence of float or mapping str → float
        Reading times [s] (default ``t``: every reading fresh).
    healthy : bool, sequence of bool or mapping str → bool
        Sensor health (default all healthy).
    """

    t: float
    rotation: np.ndarray
    stamps: Any
    healthy: Any


#: ``rotation`` must satisfy ``|RᵀR − I| ≤ ROTATION_TOL`` entry-wise and ``|det R − 1| ≤``
#: the same.
ROTATION_TOL = 1e-6
_EYE = np.eye(3)
_EYE.setflags(write=False)


def check_rotation(R: object, what: str = "radar scan rotation") -> np.ndarray:
    """``R`` as a float (3, 3) array, or :class:`InputError` if it is not a rotation.

    A rotation is orthonormal with determinant +1, each within :data:`ROTATION_TOL`; a
    zero, scaled or mirrored matrix is refused (it would turn the braking rows around).
    """
    if not (isinstance(R, np.ndarray) and R.dtype == np.float64):
        try:
            R = np.asarray(R, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{what} must be a (3, 3) rotation matrix: {exc}") from exc
    if R.shape != (3, 3):
        raise InputError(f"{what} must be a (3, 3) rotation matrix, got shape {R.shape}")
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    # RᵀR − I in Python floats; only a matrix not clearly within the tolerance is judged
    # by numpy's product (whose rounding may differ in the last bits), so the verdict is
    # that of the numpy check. NaN fails every comparison.
    tol = 0.5 * ROTATION_TOL
    if not (
        abs(a * a + d * d + g * g - 1.0) <= tol
        and abs(b * b + e * e + h * h - 1.0) <= tol
        and abs(c * c + f * f + i * i - 1.0) <= tol
        and abs(a * b + d * e + g * h) <= tol
        and abs(a * c + d * f + g * i) <= tol
        and abs(b * c + e * f + h * i) <= tol
    ):
        err = float(np.abs(R.T @ R - _EYE).max())
        if not err <= ROTATION_TOL:  # NaN fails too
            raise InputError(f"{what} is not orthonormal (max |RᵀR − I| = {err:.3g})")
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if not abs(det - 1.0) <= ROTATION_TOL:
        raise InputError(f"{what} has determinant {det:.6g}, expected +1 (a mirror?)")
    return R


@dataclass(frozen=True)
class SensorSpec:
    """One radar sensor of the array.

    Attributes
    ----------
    name : str
        E.g. ``"s1"`` … ``"s6"``, ``"up"``, ``"down"``.
    boresight : ndarray, shape (3,)
        Unit vector of the sensor axis in the body frame.
    half_width : float
        Azimuthal half-angle [rad] (30° for the six 60° sectors).
    half_height : float
        Elevation half-angle [rad] (default 15°).
    max_range : float
        Detection range [m] (default 5.0).

    Raises
    ------
    InputError
        A boresight that is not 3 finite numbers of positive length, half-angles
        outside ``(0, π/2)`` or a non-positive or non-finite ``max_range``. The
        boresight is stored as a read-only unit vector, so a spec cannot change in place.
    """

    name: str
    boresight: np.ndarray
    half_width: float
    half_height: float
    max_range: float

    def __post_init__(self) -> None:
        try:
            b = np.array(self.boresight, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise InputError(f"sensor {self.name!r}: boresight must be 3 numbers") from exc
        norm = float(np.linalg.norm(b)) if b.shape == (3,) else math.nan
        if not (math.isfinite(norm) and norm > 1e-9):
            raise InputError(
                f"sensor {self.name!r}: boresight must be 3 finite numbers of non-zero "
                f"length, got {self.boresight!r}"
            )
        b /= norm
        b.setflags(write=False)
        object.__setattr__(self, "boresight", b)
        for key in ("half_width", "half_height", "max_range"):
            val = getattr(self, key)
            try:
                val = float(val)
            except (TypeError, ValueError) as exc:
                raise InputError(f"sensor {self.name!r}: {key} must be a number") from exc
            high = math.inf if key == "max_range" else math.pi / 2
            if not (0.0 < val < high):
                raise InputError(f"sensor {self.name!r}: {key} must be in (0, {high:g}), got {val}")
            object.__setattr__(self, key, val)


@dataclass(frozen=True)
class RadarScan:
    """One scan of the whole array.

    Attributes
    ----------
    t : float
        Time the scan was assembled [s].
    mode : str
        One of :data:`RADAR_MODES`.
    sensors : tuple of SensorSpec
        The array geometry, length ``n``.
    rotation : ndarray, shape (3, 3)
        Body-to-world rotation at scan time.
    detected : ndarray of bool, shape (n,)
        Something is inside sensor ``i`` within its range.
    ranges : ndarray, shape (n,)
        Nearest range per sensor [m]; ``inf`` = nothing seen, ``nan`` = not measured
        (boolean mode).
    stamps : ndarray, shape (n,)
        Time each sensor's reading was taken [s] (older than ``t`` when stale).
    healthy : ndarray of bool, shape (n,)
        ``False`` for a sensor that reported a fault (dead sector).
    targets : tuple of ndarray
        ``targets`` mode only: per sensor an array (k, 4) ``[range, ux, uy, uz]``
        (body frame); empty tuple otherwise.
    """

    t: float
    mode: str
    sensors: tuple[SensorSpec, ...]
    rotation: np.ndarray
    detected: np.ndarray
    ranges: np.ndarray
    stamps: np.ndarray
    healthy: np.ndarray
    targets: tuple[np.ndarray, ...] = field(default_factory=tuple)

    @property
    def n(self) -> int:
        """Number of sensors."""
        return len(self.sensors)

    def ages(self) -> np.ndarray:
        """Age of each sensor's reading at scan time [s], shape (n,)."""
        return self.t - self.stamps

    @classmethod
    def from_ranges(
        cls,
        ranges: Sequence[float] | Mapping[str, float] | np.ndarray,
        sensors: Sequence[SensorSpec] | RadarConfig | None = None,
        **fields: Unpack[ScanFields],
    ) -> RadarScan:
        """A ``range`` scan: nearest range per sensor, ``detected`` where it is finite.

        Parameters
        ----------
        ranges : sequence of float, shape (n,), or mapping str → float
            Range per sensor [m], ``inf`` = nothing seen; a mapping names some sensors
            (``{"s1": 2.0}``) and leaves the others at ``inf``. NaN or negative values are
            kept: the filter treats such a sensor as faulty.
        sensors : sequence of SensorSpec, RadarConfig or None
            The array; None: the default six 60° sectors (``s1``…``s6``), with ``up`` and
            ``down`` when 8 ranges are given or the mapping names ``up`` or ``down``.
        **fields
            ``t``, ``rotation``, ``stamps``, ``healthy`` (:class:`ScanFields`).

        Raises
        ------
        InputError
            Naming the field: a value that is not numeric, a length that is not one per
            sensor, an unknown sensor or field name, a non-finite ``t`` or a ``rotation``
            that is not a rotation.
        """
        specs = _resolve_sensors(sensors, _count_hint(ranges), "ranges")
        r = _per_sensor(ranges, specs, "ranges", math.inf, float)
        return _scan(cls, "range", specs, fields, np.isfinite(r), r)

    @classmethod
    def from_boolean(
        cls,
        detected: Sequence[bool] | Mapping[str, bool] | np.ndarray,
        sensors: Sequence[SensorSpec] | RadarConfig | None = None,
        **fields: Unpack[ScanFields],
    ) -> RadarScan:
        """A ``boolean`` scan: something inside sensor ``i`` or not; ranges ``nan``.

        ``detected`` is a sequence of n bools or a mapping naming some sensors (the others
        ``False``); the other parameters and errors are those of :meth:`from_ranges`.
        """
        specs = _resolve_sensors(sensors, _count_hint(detected), "detected")
        det = _per_sensor(detected, specs, "detected", False, bool)
        nan = np.full(len(specs), np.nan)
        return _scan(cls, "boolean", specs, fields, det, nan)

    @classmethod
    def from_targets(
        cls,
        targets: Sequence[Any] | Mapping[str, Any],
        sensors: Sequence[SensorSpec] | RadarConfig | None = None,
        *,
        ranges: Sequence[float] | Mapping[str, float] | np.ndarray | None = None,
        **fields: Unpack[ScanFields],
    ) -> RadarScan:
        """A ``targets`` scan: per sensor its detections ``[range, ux, uy, uz]``.

        Parameters
        ----------
        targets : sequence of array_like (k, 4), or mapping str → array_like (k, 4)
            Per sensor ``k ≥ 0`` detections: range [m] and direction (body frame, need not
            be unit length); a mapping names some sensors (the others see nothing).
        ranges : sequence of float or mapping, optional
            Nearest range per sensor [m]; default the nearest target's (``inf`` without
            one). Given, each must not lie beyond its sensor's nearest target.
        sensors, **fields
            As in :meth:`from_ranges`.

        Raises
        ------
        InputError
            As :meth:`from_ranges`; also a target array not of shape (k, 4) or a range
            beyond its nearest target, naming the sensor.
        """
        specs = _resolve_sensors(sensors, _count_hint(targets), "targets")
        names = [s.name for s in specs]
        if isinstance(targets, Mapping):
            _known(targets, names, "targets")
            given = [targets.get(name) for name in names]
        else:
            given = list(targets)
            if len(given) != len(names):
                raise InputError(
                    f"targets has {len(given)} entries, expected {len(names)} (one per sensor)"
                )
        tg = tuple(_target_array(g, name) for g, name in zip(given, names, strict=True))
        nearest = np.array([float(a[:, 0].min()) if len(a) else math.inf for a in tg])
        if ranges is None:
            r = nearest
        else:
            r = _per_sensor(ranges, specs, "ranges", math.inf, float)
            for name, ri, ni in zip(names, r.tolist(), nearest.tolist(), strict=True):
                if ri > ni:  # NaN compares False: sensor content, judged by the filter
                    raise InputError(
                        f"ranges[{name!r}] = {ri} m lies beyond that sensor's nearest "
                        f"target at {ni} m"
                    )
        return _scan(cls, "targets", specs, fields, np.isfinite(r), r, tg)


def default_sensors(up_down: bool = False) -> tuple[SensorSpec, ...]:
    """The default array (``RadarConfig()``): six 60° sectors ``s1``…``s6`` (±15°, 5 m),
    plus ``up`` and ``down`` if ``up_down``; one shared tuple per choice."""
    return _default_sensors(bool(up_down))


@cache
def _default_sensors(up_down: bool) -> tuple[SensorSpec, ...]:
    from safefly.radar.config import RadarConfig, sensor_specs

    return sensor_specs(RadarConfig(up_down=up_down))


def _count_hint(value: Any) -> int | None:
    """How many sensors ``value`` speaks of (None: a mapping without ``up``/``down``)."""
    if isinstance(value, Mapping):
        return 8 if {"up", "down"} & set(value) else None
    try:
        return len(value)
    except TypeError:
        return None


def _resolve_sensors(sensors: Any, hint: int | None, what: str) -> tuple[SensorSpec, ...]:
    """The array of a constructor: ``sensors`` checked, or the default one for ``hint``."""
    from safefly.radar.config import RadarConfig, sensor_specs  # (config imports this module)

    if sensors is None:
        if hint not in (None, 6, 8):
            raise InputError(
                f"{what} has {hint} entries; the default array has 6 sensors (8 with up and "
                "down): pass sensors"
            )
        return default_sensors(hint == 8)
    if isinstance(sensors, RadarConfig):
        return sensor_specs(sensors)
    specs = tuple(sensors) if isinstance(sensors, Sequence) else ()
    if not specs or not all(isinstance(s, SensorSpec) for s in specs):
        raise InputError(
            f"sensors must be a RadarConfig or a non-empty sequence of SensorSpec, got {sensors!r}"
        )
    return specs


def _known(mapping: Mapping[str, Any], names: Sequence[str], what: str) -> None:
    unknown = sorted(set(mapping) - set(names), key=str)
    if unknown:
        raise InputError(f"{what}: unknown sensor(s) {unknown}; the array has {list(names)}")


def _per_sensor(
    value: Any, specs: tuple[SensorSpec, ...], what: str, default: Any, kind: type
) -> np.ndarray:
    """``value`` as a read-only array (n,) of ``kind`` (float or bool).

    None gives ``default`` everywhere; a mapping sets the sensors it names; a scalar is
    every sensor's; otherwise one entry per sensor.
    """
    names = [s.name for s in specs]
    n = len(names)
    if value is None:
        out = np.full(n, default, dtype=kind)
    elif isinstance(value, Mapping):
        _known(value, names, what)
        out = np.array([value.get(name, default) for name in names], dtype=object)
    else:
        out = np.array(value, dtype=object)
        if out.ndim == 0:
            out = np.full(n, value, dtype=object)
        elif out.shape != (n,):
            raise InputError(f"{what} has shape {out.shape}, expected ({n},) (one per sensor)")
    if kind is bool and not all(_is_flag(v) for v in out.tolist()):
        raise InputError(f"{what} must be true or false per sensor, got {value!r}")
    try:
        arr = np.array(out.tolist() if out.dtype == object else out, dtype=kind)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be numbers, one per sensor, got {value!r}") from exc
    arr.setflags(write=False)
    return arr


def _is_flag(v: object) -> bool:
    """``v`` is a bool, or an integer 0 or 1."""
    return isinstance(v, bool | np.bool_) or (isinstance(v, int | np.integer) and v in (0, 1))


def _target_array(value: Any, name: str) -> np.ndarray:
    """One sensor's detections as a read-only float array (k, 4)."""
    if value is None:
        arr = np.zeros((0, 4))
    else:
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"targets of sensor {name!r} must be numbers: {exc}") from exc
        if arr.size == 0:
            arr = np.zeros((0, 4))
        elif arr.ndim == 1 and arr.shape == (4,):
            arr = arr.reshape(1, 4)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise InputError(
            f"targets of sensor {name!r} have shape {arr.shape}, expected (k, 4) "
            "[range, ux, uy, uz]"
        )
    arr.setflags(write=False)
    return arr


def _scan(
    cls: type[RadarScan],
    mode: str,
    specs: tuple[SensorSpec, ...],
    fields: ScanFields,
    detected: np.ndarray,
    ranges: np.ndarray,
    targets: tuple[np.ndarray, ...] = (),
) -> RadarScan:
    """The scan of a constructor, with the :class:`ScanFields` checked and defaulted."""
    unknown = sorted(set(fields) - set(ScanFields.__annotations__))
    if unknown:
        raise InputError(
            f"unknown scan field(s) {unknown}; expected {list(ScanFields.__annotations__)}"
        )
    t = fields.get("t", 0.0)
    rotation, stamps, healthy = (fields.get(k) for k in ("rotation", "stamps", "healthy"))
    if isinstance(t, bool) or not isinstance(t, int | float | np.floating | np.integer):
        raise InputError(f"t must be a number [s], got {t!r}")
    if not math.isfinite(t):
        raise InputError(f"t must be finite [s], got {t!r}")
    R = _EYE.copy() if rotation is None else check_rotation(rotation, "rotation").copy()
    R.setflags(write=False)
    st = _per_sensor(float(t) if stamps is None else stamps, specs, "stamps", float(t), float)
    ok = _per_sensor(True if healthy is None else healthy, specs, "healthy", True, bool)
    detected.setflags(write=False)
    ranges.setflags(write=False)
    return cls(float(t), mode, specs, R, detected, ranges, st, ok, targets)
