"""World primitives: the tank and the obstacles inside it.

All primitives are frozen, validated value objects in the world frame (tank
corner at the origin, z up, metres). Vector attributes are stored as tuples of
floats so the objects are hashable and comparable; use ``np.asarray`` on them
for arithmetic. Every primitive carries ``known`` (is it on the map that
global planners may see) and a free-form ``name``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from safefly.errors import ConfigError


def _vector(value: Sequence[float], size: int, what: str) -> tuple[float, ...]:
    """Validate a finite vector of ``size`` numbers and return it as a tuple."""
    try:
        items = tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{what} must be {size} numbers, got {value!r}") from exc
    if len(items) != size:
        raise ConfigError(f"{what} must have {size} elements, got {len(items)}")
    if not all(math.isfinite(v) for v in items):
        raise ConfigError(f"{what} must be finite, got {items}")
    return items


def _positive(value: float, what: str) -> float:
    """Validate a finite, strictly positive scalar."""
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{what} must be a number, got {value!r}") from exc
    if not math.isfinite(out) or out <= 0.0:
        raise ConfigError(f"{what} must be finite and > 0, got {value!r}")
    return out


def _check_meta(known: object, name: object, kind: str) -> None:
    if not isinstance(known, bool):
        raise ConfigError(f"{kind}.known must be a bool, got {known!r}")
    if not isinstance(name, str):
        raise ConfigError(f"{kind}.name must be a str, got {name!r}")


@dataclass(frozen=True)
class Tank:
    """The tank: the inside of the box ``[0, size]`` is free space.

    Its four walls, floor and roof are obstacles (the complement of the box).

    Attributes
    ----------
    size : tuple of float, shape (3,)
        Inner extent along world x, y, z [m], all > 0.
    known : bool
        On the map (default True).
    name : str
        Label for plots and logs.
    """

    size: tuple[float, float, float] = (20.0, 20.0, 20.0)
    known: bool = True
    name: str = ""

    def __post_init__(self) -> None:
        size = _vector(self.size, 3, "Tank.size")
        if min(size) <= 0.0:
            raise ConfigError(f"Tank.size must be > 0 in every axis, got {size}")
        object.__setattr__(self, "size", size)
        _check_meta(self.known, self.name, "Tank")


@dataclass(frozen=True)
class Cylinder:
    """A vertical solid cylinder (valve, vertical pipe).

    Attributes
    ----------
    center : tuple of float, shape (2,)
        Axis position ``(x, y)`` in the world frame [m].
    radius : float
        Radius [m], > 0.
    z : tuple of float, shape (2,)
        Bottom and top heights ``(z0, z1)`` [m], ``z0 < z1``.
    known : bool
        On the map (default True).
    name : str
        Label.
    """

    center: tuple[float, float]
    radius: float
    z: tuple[float, float] = (0.0, 20.0)
    known: bool = True
    name: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector(self.center, 2, "Cylinder.center"))
        object.__setattr__(self, "radius", _positive(self.radius, "Cylinder.radius"))
        z = _vector(self.z, 2, "Cylinder.z")
        if not z[0] < z[1]:
            raise ConfigError(f"Cylinder.z must be (bottom, top) with bottom < top, got {z}")
        object.__setattr__(self, "z", z)
        _check_meta(self.known, self.name, "Cylinder")


@dataclass(frozen=True)
class Segment:
    """A segment with a radius (capsule): horizontal pipe, wire, strut.

    The solid is every point within ``radius`` of the segment ``a``–``b``
    (rounded ends).

    Attributes
    ----------
    a, b : tuple of float, shape (3,)
        End points in the world frame [m]; must differ.
    radius : float
        Radius [m], > 0 (a 5 mm wire has ``radius=0.005``).
    known : bool
        On the map (default True).
    name : str
        Label.
    """

    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float
    known: bool = True
    name: str = ""

    def __post_init__(self) -> None:
        a = _vector(self.a, 3, "Segment.a")
        b = _vector(self.b, 3, "Segment.b")
        if math.dist(a, b) <= 1e-9:
            raise ConfigError(f"Segment.a and Segment.b must differ, both are {a}")
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "radius", _positive(self.radius, "Segment.radius"))
        _check_meta(self.known, self.name, "Segment")


@dataclass(frozen=True)
class Box:
    """An axis-aligned solid box (stiffener, equipment, ledge).

    Attributes
    ----------
    min, max : tuple of float, shape (3,)
        Opposite corners in the world frame [m], ``min < max`` in every axis.
    known : bool
        On the map (default True).
    name : str
        Label.
    """

    min: tuple[float, float, float]
    max: tuple[float, float, float]
    known: bool = True
    name: str = ""

    def __post_init__(self) -> None:
        lo = _vector(self.min, 3, "Box.min")
        hi = _vector(self.max, 3, "Box.max")
        if not all(x < y for x, y in zip(lo, hi, strict=True)):
            raise ConfigError(f"Box.min must be < Box.max in every axis, got {lo} and {hi}")
        object.__setattr__(self, "min", lo)
        object.__setattr__(self, "max", hi)
        _check_meta(self.known, self.name, "Box")


Obstacle = Cylinder | Segment | Box
"""Any primitive that may appear in :attr:`World.obstacles`."""
