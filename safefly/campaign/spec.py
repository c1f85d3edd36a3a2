"""The campaign spec: what random flights to draw, read from a TOML file.

The default spec is ``safefly/campaign/default.toml`` (documented in docs/campaigns.md);
a user's file overrides any of its keys. Every unknown key or bad value raises
:class:`~safefly.errors.CampaignError` naming the file and the key, e.g.
``spec.toml: tank.x: expected [low, high] with 0 < low <= high, got [5.0, 2.0]``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from safefly.errors import CampaignError, ConfigError
from safefly.filter.config import FilterConfig

OBSTACLE_KINDS = (
    "vertical_pipe",
    "horizontal_pipe",
    "slanted_pipe",
    "beam",
    "box",
    "valve",
    "wire",
    "clutter",
)
"""Obstacle kinds the generator draws (keys of ``[obstacles.kinds]``)."""

PILOT_KINDS = ("push", "slide", "random", "wall_follow", "waypoints")
"""Pilot kinds the generator draws (keys of ``[pilot.kinds]``)."""

DRAW_KINDS = ("uniform", "integers", "choice", "sensors")
"""Forms of a radar-profile draw: ``{ uniform = [a, b] }`` etc."""

Range = tuple[float, float]


@dataclass(frozen=True)
class Draw:
    """One radar-profile value: fixed, or drawn per flight.

    Attributes
    ----------
    kind : {"value", "uniform", "integers", "choice", "sensors"}
        ``value``: ``args[0]`` as is; ``uniform``: a float in ``[args[0], args[1]]``;
        ``integers``: an int in ``[args[0], args[1]]`` (inclusive); ``choice``: one of
        ``args``; ``sensors``: a sorted list of ``args[0]`` distinct sensor indices.
    args : tuple
        The parameters of the draw.
    """

    kind: str
    args: tuple[Any, ...]

    def sample(self, rng: np.random.Generator, n_sensors: int) -> Any:
        """A value for one flight (plain Python types, ready for a scenario file)."""
        if self.kind == "value":
            v = self.args[0]
            return list(v) if isinstance(v, tuple) else v
        if self.kind == "uniform":
            return float(rng.uniform(self.args[0], self.args[1]))
        if self.kind == "integers":
            return int(rng.integers(self.args[0], self.args[1] + 1))
        if self.kind == "choice":
            v = self.args[int(rng.integers(len(self.args)))]
            return list(v) if isinstance(v, tuple) else v
        k = min(int(self.args[0]), n_sensors)
        return sorted(int(i) for i in rng.choice(n_sensors, size=k, replace=False))


@dataclass(frozen=True)
class RadarProfile:
    """A named radar profile: ``[radar]`` keys of the scenario file and how to draw them.

    Attributes
    ----------
    name : str
        Label stored in the results (``radar_profile``).
    weight : float
        Relative probability of the profile.
    keys : tuple of (str, Draw)
        Scenario-file ``[radar]`` keys (in that file's units) and their draws.
    """

    name: str
    weight: float
    keys: tuple[tuple[str, Draw], ...]


@dataclass(frozen=True)
class CampaignSpec:
    """A parsed campaign spec (see ``default.toml`` for the meaning and units of each key).

    Attributes
    ----------
    source : str
        File the spec came from (``builtin:default`` for the default).
    seed : int
        Campaign seed; flight ``i`` draws from ``numpy.random.default_rng([seed, i, attempt])``.
    flights : int
        Default number of flights.
    duration : (float, float)
        Range of the simulated time per flight [s].
    algorithm : str
        Controller name.
    d_safe : float
        Clearance the filter keeps [m].
    fail_tolerance : float
        A flight fails if it collides or its min clearance is below ``d_safe − fail_tolerance`` [m].
    preset : str
        Vehicle preset.
    tank : ((float, float), (float, float), (float, float))
        Ranges of the tank extent along x, y, z [m].
    obstacle_count : (int, int)
        Range of the number of obstacles.
    obstacle_distance : (float, float)
        Range of the distance from the start to each obstacle's anchor point [m].
    known : float
        Probability that an obstacle is on the map.
    obstacle_kinds : tuple of (str, float)
        Obstacle kind weights.
    speed : (float, float)
        Range of the stick speed [m/s].
    aim_changes : (int, int)
        Range of the number of aim changes of stick pilots.
    pilot_kinds : tuple of (str, float)
        Pilot kind weights.
    radar : tuple of RadarProfile
        The radar profiles.
    filter : tuple of (str, object)
        ``[filter]`` keys every flight gets besides ``d_safe`` (e.g. ``t_lag``), sorted
        by name; empty by default.
    """

    source: str
    seed: int
    flights: int
    duration: Range
    algorithm: str
    d_safe: float
    fail_tolerance: float
    preset: str
    tank: tuple[Range, Range, Range]
    obstacle_count: tuple[int, int]
    obstacle_distance: Range
    known: float
    obstacle_kinds: tuple[tuple[str, float], ...]
    speed: Range
    aim_changes: tuple[int, int]
    pilot_kinds: tuple[tuple[str, float], ...]
    radar: tuple[RadarProfile, ...]
    filter: tuple[tuple[str, Any], ...] = ()

    def radar_keys(self) -> tuple[str, ...]:
        """Every ``[radar]`` key any profile sets, sorted, plus ``seed`` (result columns)."""
        keys = {k for p in self.radar for k, _ in p.keys} | {"seed"}
        return tuple(sorted(keys))


# ---------------------------------------------------------------------- reading
class _Table:
    """Typed access to one table of the spec; errors name ``file: prefix.key``."""

    def __init__(self, source: str, table: Any, prefix: str) -> None:
        self.source, self.prefix = source, prefix
        if not isinstance(table, dict):
            self.fail("", f"expected a table, got {table!r}")
        self.table: dict[str, Any] = table

    def fail(self, key: str, message: str) -> None:
        where = ".".join(p for p in (self.prefix, key) if p) or "(top level)"
        raise CampaignError(f"{self.source}: {where}: {message}")

    def allow(self, keys: set[str] | tuple[str, ...]) -> None:
        for k in self.table:
            if k not in keys:
                self.fail(k, f"unknown key (allowed: {', '.join(sorted(keys))})")

    def number(self, key: str, *, low: float = -math.inf, high: float = math.inf) -> float:
        v = self.table[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            self.fail(key, f"expected a number, got {v!r}")
        if not low <= v <= high:
            self.fail(key, f"expected a number in [{low:g}, {high:g}], got {v!r}")
        return float(v)

    def integer(self, key: str, low: int = 0) -> int:
        v = self.table[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            self.fail(key, f"expected an integer >= {low}, got {v!r}")
        return int(v)

    def string(self, key: str) -> str:
        v = self.table[key]
        if not isinstance(v, str) or not v:
            self.fail(key, f"expected a non-empty string, got {v!r}")
        return v

    def range(self, key: str, *, low: float = 0.0, integer: bool = False) -> Any:
        v = self.table[key]
        if isinstance(v, int | float) and not isinstance(v, bool):
            v = [v, v]
        kind = int if integer else int | float
        ok = (
            isinstance(v, list)
            and len(v) == 2
            and all(isinstance(e, kind) and not isinstance(e, bool) for e in v)
            and all(math.isfinite(e) for e in v)
            and low <= v[0] <= v[1]
        )
        if not ok:
            what = "integers" if integer else "numbers"
            self.fail(key, f"expected [low, high] {what} with {low:g} <= low <= high, got {v!r}")
        return (int(v[0]), int(v[1])) if integer else (float(v[0]), float(v[1]))

    def weights(self, key: str, names: tuple[str, ...]) -> tuple[tuple[str, float], ...]:
        t = _Table(self.source, self.table[key], ".".join(p for p in (self.prefix, key) if p))
        t.allow(names)
        out = tuple((n, t.number(n, low=0.0)) for n in names if n in t.table)
        if not out or sum(w for _, w in out) <= 0:
            self.fail(key, "expected at least one positive weight")
        return out


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base`` (tables merged key by key, everything else replaced)."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _draw(t: _Table, key: str) -> Draw:
    v = t.table[key]
    if not isinstance(v, dict):
        return Draw("value", (tuple(v) if isinstance(v, list) else v,))
    if len(v) != 1 or next(iter(v)) not in DRAW_KINDS:
        t.fail(key, f"expected a value or one of {{{', '.join(DRAW_KINDS)} = ...}}, got {v!r}")
    kind, args = next(iter(v.items()))
    sub = _Table(t.source, v, f"{t.prefix}.{key}")
    if kind == "uniform":
        return Draw(kind, sub.range(kind, low=-math.inf))
    if kind == "integers":
        return Draw(kind, sub.range(kind, low=-(2**62), integer=True))
    if kind == "sensors":
        return Draw(kind, (sub.integer(kind, low=1),))
    if not isinstance(args, list) or not args:
        sub.fail(kind, f"expected a non-empty list, got {args!r}")
    return Draw(kind, tuple(tuple(a) if isinstance(a, list) else a for a in args))


def _profile(source: str, raw: Any, i: int) -> RadarProfile:
    t = _Table(source, raw, f"radar[{i}]")
    for k in ("name", "weight"):
        if k not in t.table:
            t.fail(k, "missing")
    keys = tuple((k, _draw(t, k)) for k in t.table if k not in ("name", "weight", "enabled"))
    if "enabled" in t.table:
        t.fail("enabled", "a campaign radar is always on")
    return RadarProfile(t.string("name"), t.number("weight", low=0.0), keys)


def default_spec_text() -> str:
    """The text of the default spec file ``safefly/campaign/default.toml``."""
    return resources.files("safefly.campaign").joinpath("default.toml").read_text("utf-8")


def parse_spec(data: dict[str, Any], source: str) -> CampaignSpec:
    """Build a :class:`CampaignSpec` from a parsed TOML mapping merged onto the default.

    A user's ``[[radar]]`` list replaces the default profiles; every other key overrides
    the default's key of the same name.

    Raises
    ------
    CampaignError
        Unknown key or bad value, naming ``source`` and the key.
    """
    if not isinstance(data, dict):
        raise CampaignError(f"{source}: (top level): expected a table")
    merged = _merge(tomllib.loads(default_spec_text()), data)
    top = _Table(source, merged, "")
    top.allow(
        {
            "seed",
            "flights",
            "duration",
            "algorithm",
            "d_safe",
            "fail_tolerance",
            "preset",
            "tank",
            "obstacles",
            "pilot",
            "radar",
            "filter",
        }
    )
    tank = _Table(source, merged["tank"], "tank")
    tank.allow({"x", "y", "z"})
    obs = _Table(source, merged["obstacles"], "obstacles")
    obs.allow({"count", "distance", "known", "kinds"})
    pil = _Table(source, merged["pilot"], "pilot")
    pil.allow({"speed", "aim_changes", "kinds"})
    raw_radar = merged["radar"]
    if not isinstance(raw_radar, list) or not raw_radar:
        top.fail("radar", "expected a non-empty array of tables [[radar]]")
    profiles = tuple(_profile(source, r, i) for i, r in enumerate(raw_radar))
    if sum(p.weight for p in profiles) <= 0:
        top.fail("radar", "expected at least one profile with a positive weight")
    speed = pil.range("speed")
    if speed[0] <= 0:
        pil.fail("speed", f"expected speeds > 0 m/s, got {list(speed)}")
    d_safe = top.number("d_safe", low=0.0)
    return CampaignSpec(
        source=source,
        seed=top.integer("seed"),
        flights=top.integer("flights", low=1),
        duration=top.range("duration", low=0.05),
        algorithm=top.string("algorithm"),
        d_safe=d_safe,
        fail_tolerance=top.number("fail_tolerance", low=0.0),
        preset=top.string("preset"),
        tank=(tank.range("x", low=4.0), tank.range("y", low=4.0), tank.range("z", low=3.0)),
        obstacle_count=obs.range("count", integer=True),
        obstacle_distance=obs.range("distance"),
        known=obs.number("known", low=0.0, high=1.0),
        obstacle_kinds=obs.weights("kinds", OBSTACLE_KINDS),
        speed=speed,
        aim_changes=pil.range("aim_changes", integer=True),
        pilot_kinds=pil.weights("kinds", PILOT_KINDS),
        radar=profiles,
        filter=_filter_keys(source, merged.get("filter", {}), d_safe),
    )


def _filter_keys(source: str, raw: Any, d_safe: float) -> tuple[tuple[str, Any], ...]:
    """The spec's ``[filter]`` table as sorted pairs, checked as a flight's ``[filter]``
    table (with the spec's ``d_safe``) would be."""
    t = _Table(source, raw, "filter")
    if "d_safe" in t.table:
        t.fail("d_safe", "set the clearance with the top-level d_safe")
    try:
        FilterConfig.from_mapping({**t.table, "d_safe": d_safe})
    except ConfigError as exc:
        t.fail("", str(exc))
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in t.table.items()))


def load_spec(path: str | Path | None = None) -> CampaignSpec:
    """Read a campaign spec file (None: the default spec).

    Raises
    ------
    CampaignError
        Missing file, invalid TOML, unknown key or bad value.
    """
    if path is None:
        return parse_spec({}, "builtin:default")
    p = Path(path)
    if not p.is_file():
        raise CampaignError(f"{p}: no such campaign spec file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"{p}: invalid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CampaignError(f"{p}: cannot read: {exc}") from None
    return parse_spec(data, str(p))
