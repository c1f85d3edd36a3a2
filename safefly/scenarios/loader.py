"""Parse scenario TOML files (docs/scenarios.md) into :class:`Scenario` values.

Every problem is reported as :class:`~safefly.errors.ScenarioError` whose
message names the file and the offending key, e.g.
``my_tank.toml: tank.size: expected 3 numbers``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from safefly.errors import SafeflyError, ScenarioError
from safefly.scenarios.checks import check_geometry
from safefly.scenarios.model import DEFAULT_D_SAFE, Scenario
from safefly.sim.pilots import PilotSpec, StickSpec, WallFollowSpec, WaypointSpec

_TOP_KEYS = frozenset(
    {
        "name",
        "description",
        "duration",
        "algorithm",
        "tank",
        "obstacles",
        "drone",
        "radar",
        "filter",
        "pilot",
    }
)
_OBSTACLE_KEYS = {
    "cylinder": {"type", "name", "known", "center", "radius", "z"},
    "segment": {"type", "name", "known", "a", "b", "radius"},
    "box": {"type", "name", "known", "min", "max"},
}
# TOML key -> (kind, RadarConfig / RadarFaults field); "deg" values are converted to rad.
_RADAR_CONFIG_KEYS = {
    "mode": ("mode", "mode"),
    "up_down": ("bool", "up_down"),
    "range": ("number", "max_range"),
    "n_sectors": ("int", "n_sectors"),
    "half_height": ("deg", "half_height"),
    "up_down_half_angle": ("deg", "up_down_half_angle"),
    "max_targets": ("int", "max_targets"),
}
_RADAR_FAULT_KEYS = {
    "noise_std": ("number", "noise_std"),
    "angle_std": ("deg", "angle_std"),
    "p_miss": ("number", "p_miss"),
    "p_false": ("number", "p_false"),
    "p_outlier": ("number", "p_outlier"),
    "outlier_magnitude": ("number", "outlier_magnitude"),
    "dead": ("ints", "dead"),
    "stale": ("ints", "stale"),
    "stale_after": ("number", "stale_after"),
    "p_burst": ("number", "p_burst"),
    "burst_len": ("int", "burst_len"),
    "p_dropout": ("number", "p_dropout"),
    "dropout_s": ("number", "dropout_s"),
    "dropout_all": ("bool", "dropout_all"),
    "seed": ("int", "seed"),
}
_RADAR_KEYS = frozenset({"enabled", *_RADAR_CONFIG_KEYS, *_RADAR_FAULT_KEYS})
_RADAR_MODES = ("boolean", "range", "targets")


class _Reader:
    """Typed access to one TOML table; errors name ``file: prefix.key``."""

    def __init__(self, source: str, table: Any, prefix: str) -> None:
        self.source = source
        self.prefix = prefix
        if not isinstance(table, Mapping):
            self.fail("", "expected a table")
        self.table: Mapping[str, Any] = table

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def fail(self, name: str, message: str) -> None:
        where = self.key(name) if name else self.prefix or "(top level)"
        raise ScenarioError(f"{self.source}: {where}: {message}")

    def check_keys(self, allowed: set[str]) -> None:
        for k in self.table:
            if k not in allowed:
                self.fail(k, f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def has(self, name: str) -> bool:
        return name in self.table

    def number(
        self,
        name: str,
        default: float | None = None,
        *,
        min_value: float | None = None,
        positive: bool = False,
    ) -> float:
        if name not in self.table:
            if default is None:
                self.fail(name, "missing (expected a number)")
            return float(default)  # type: ignore[arg-type]
        v = self.table[name]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            self.fail(name, f"expected a number, got {v!r}")
        if positive and v <= 0:
            self.fail(name, f"expected a positive number, got {v!r}")
        if min_value is not None and v < min_value:
            self.fail(name, f"expected a number >= {min_value}, got {v!r}")
        return float(v)

    def integer(self, name: str, default: int) -> int:
        v = self.table.get(name, default)
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(name, f"expected an integer, got {v!r}")
        return int(v)

    def boolean(self, name: str, default: bool) -> bool:
        v = self.table.get(name, default)
        if not isinstance(v, bool):
            self.fail(name, f"expected true or false, got {v!r}")
        return bool(v)

    def string(self, name: str, default: str | None = None, choices: tuple[str, ...] = ()) -> str:
        if name not in self.table:
            if default is None:
                self.fail(name, "missing (expected a string)")
            return str(default)
        v = self.table[name]
        if not isinstance(v, str):
            self.fail(name, f"expected a string, got {v!r}")
        if choices and v not in choices:
            self.fail(name, f"expected one of {', '.join(choices)}, got {v!r}")
        return str(v)

    def vector(self, name: str, n: int, default: list[float] | None = None) -> np.ndarray:
        if name not in self.table:
            if default is None:
                self.fail(name, f"missing (expected {n} numbers)")
            return np.asarray(default, dtype=float)
        return _vector(self, name, self.table[name], n)

    def sub(self, name: str) -> _Reader:
        return _Reader(self.source, self.table.get(name, {}), self.key(name))


def _vector(reader: _Reader, name: str, v: Any, n: int) -> np.ndarray:
    ok = (
        isinstance(v, list)
        and len(v) == n
        and all(isinstance(e, int | float) and not isinstance(e, bool) for e in v)
    )
    if not ok or not all(math.isfinite(e) for e in v):
        reader.fail(name, f"expected {n} numbers, got {v!r}")
    return np.asarray(v, dtype=float)


def _guard(reader: _Reader, name: str, build: Callable[[], Any]) -> Any:
    """Run a constructor of another module; turn its error into a ScenarioError."""
    try:
        return build()
    except ScenarioError:
        raise
    except (SafeflyError, ValueError, TypeError) as exc:
        reader.fail(name, str(exc))
    return None  # pragma: no cover - fail() always raises


# ---------------------------------------------------------------------- world
def _obstacle(reader: _Reader) -> Any:
    from safefly.world import Box, Cylinder, Segment

    kind = reader.string("type", choices=tuple(_OBSTACLE_KEYS))
    reader.check_keys(_OBSTACLE_KEYS[kind])
    known = reader.boolean("known", True)
    label = reader.string("name", "")
    if kind == "cylinder":
        center = reader.vector("center", 2)
        radius = reader.number("radius", positive=True)
        z = reader.vector("z", 2)
        if z[1] <= z[0]:
            reader.fail("z", f"expected [z_low, z_high] with z_high > z_low, got {z.tolist()}")
        return _guard(reader, "", lambda: Cylinder(center, radius, z, known=known, name=label))
    if kind == "segment":
        a = reader.vector("a", 3)
        b = reader.vector("b", 3)
        radius = reader.number("radius", positive=True)
        return _guard(reader, "", lambda: Segment(a, b, radius, known=known, name=label))
    lo = reader.vector("min", 3)
    hi = reader.vector("max", 3)
    if np.any(hi <= lo):
        reader.fail("max", f"expected every component > min {lo.tolist()}, got {hi.tolist()}")
    return _guard(reader, "", lambda: Box(lo, hi, known=known, name=label))


def _world(top: _Reader) -> Any:
    from safefly.world import Tank, World

    tank_r = top.sub("tank")
    tank_r.check_keys({"size"})
    size = tank_r.vector("size", 3, [20.0, 20.0, 20.0])
    if np.any(size <= 0):
        tank_r.fail("size", f"expected 3 positive numbers, got {size.tolist()}")
    raw = top.table.get("obstacles", [])
    if not isinstance(raw, list):
        top.fail("obstacles", "expected an array of tables [[obstacles]]")
    obstacles = [_obstacle(_Reader(top.source, o, f"obstacles[{i}]")) for i, o in enumerate(raw)]
    tank = _guard(tank_r, "size", lambda: Tank(size))
    return _guard(top, "obstacles", lambda: World(tank, obstacles))


# ---------------------------------------------------------------------- radar
def _radar_value(r: _Reader, key: str, kind: str) -> Any:
    if kind == "mode":
        return r.string(key, choices=_RADAR_MODES)
    if kind == "bool":
        return r.boolean(key, False)
    if kind == "int":
        return r.integer(key, 0)
    if kind == "number":
        return r.number(key)
    if kind == "deg":
        return math.radians(r.number(key))
    v = r.table[key]
    if not isinstance(v, list) or not all(
        isinstance(e, int) and not isinstance(e, bool) for e in v
    ):
        r.fail(key, f"expected a list of sensor indices, got {v!r}")
    return tuple(v)


def _passthrough(r: _Reader, key: str) -> Any:
    """A ``RadarFaults`` field without an entry in the key table: the TOML value as is."""
    v = r.table[key]
    if isinstance(v, list):
        return tuple(v)
    if isinstance(v, dict):
        r.fail(key, f"expected a number, a bool or a list, got {v!r}")
    return v


def _radar(top: _Reader) -> tuple[Any, Any]:
    r = top.sub("radar")
    try:
        from safefly.radar import RadarFaults

        extra = {f.name for f in dataclasses.fields(RadarFaults)} - {
            field for _, field in _RADAR_FAULT_KEYS.values()
        }
    except ImportError:
        extra = set()
    r.check_keys(set(_RADAR_KEYS) | extra)
    enabled = r.boolean("enabled", True)
    config_kw = {
        field: _radar_value(r, key, kind)
        for key, (kind, field) in _RADAR_CONFIG_KEYS.items()
        if r.has(key)
    }
    fault_kw = {
        field: _radar_value(r, key, kind)
        for key, (kind, field) in _RADAR_FAULT_KEYS.items()
        if r.has(key)
    }
    fault_kw.update({key: _passthrough(r, key) for key in sorted(extra) if r.has(key)})
    if not enabled:
        return None, None
    try:
        from safefly.radar import RadarConfig, RadarFaults
    except ImportError as exc:
        r.fail("", f"the radar model is not available ({exc}); set radar.enabled = false")
    config = _guard(r, "", lambda: RadarConfig(**config_kw))
    faults = _guard(r, "", lambda: RadarFaults(**fault_kw))
    _guard(r, "dead" if r.has("dead") else "stale", lambda: faults.check(config.n_sensors))
    return config, faults


# ---------------------------------------------------------------------- pilot
def _pilot(top: _Reader) -> PilotSpec:
    p = top.sub("pilot")
    p.check_keys({"commands", "waypoints", "tolerance", "wall_follow", "allow_outside"})
    given = [k for k in ("commands", "waypoints", "wall_follow") if p.has(k)]
    if len(given) != 1:
        p.fail(
            "",
            "expected exactly one of commands, waypoints, wall_follow"
            + (f" (got {', '.join(given)})" if given else ""),
        )
    kind = given[0]
    for only_wp in ("tolerance", "allow_outside"):
        if p.has(only_wp) and kind != "waypoints":
            p.fail(only_wp, "only allowed with waypoints")
    if kind == "commands":
        raw = p.table["commands"]
        if not isinstance(raw, list) or not raw:
            p.fail("commands", "expected a non-empty list of { t = ..., v = [...] }")
        times, vels = [], []
        for i, c in enumerate(raw):
            c_r = _Reader(p.source, c, f"pilot.commands[{i}]")
            c_r.check_keys({"t", "v"})
            times.append(c_r.number("t", min_value=0.0))
            vels.append(c_r.vector("v", 3))
        return _guard(p, "commands", lambda: StickSpec(np.array(times), np.array(vels)))
    if kind == "waypoints":
        raw = p.table["waypoints"]
        if not isinstance(raw, list) or not raw:
            p.fail("waypoints", "expected a non-empty list of [x, y, z] points")
        pts = [_vector(p, f"waypoints[{i}]", w, 3) for i, w in enumerate(raw)]
        tol = p.number("tolerance", 0.1, positive=True)
        return _guard(p, "waypoints", lambda: WaypointSpec(np.array(pts), tol))
    w = p.sub("wall_follow")
    w.check_keys({"side", "distance", "speed"})
    side = w.string("side", choices=("left", "right"))
    return WallFollowSpec(side, w.number("distance", positive=True), w.number("speed", 1.0))


# ---------------------------------------------------------------------- geometry
def _check(
    top: _Reader, world: Any, start: np.ndarray, quad: str, d_safe: float, pilot: PilotSpec
) -> None:
    from safefly.model.params import QuadParams

    radius = _guard(top.sub("drone"), "preset", lambda: QuadParams.preset(quad).radius)
    waypoints = pilot.waypoints if isinstance(pilot, WaypointSpec) else None
    outside = top.sub("pilot").boolean("allow_outside", False)
    check_geometry(top.source, world, start, radius, d_safe, waypoints, outside)


# ---------------------------------------------------------------------- top
def parse_scenario(data: Mapping[str, Any], source: str) -> Scenario:
    """Build a :class:`Scenario` from an already-parsed TOML mapping.

    Parameters
    ----------
    data : Mapping
        The TOML document.
    source : str
        File name used in error messages and stored in ``Scenario.source``.
    """
    top = _Reader(source, data, "")
    top.check_keys(_TOP_KEYS)
    name = top.string("name", Path(source).stem)
    description = top.string("description", "")
    duration = top.number("duration", 20.0, positive=True)
    algorithm = top.string("algorithm", "safefly")
    world = _world(top)
    d = top.sub("drone")
    d.check_keys({"start", "yaw", "preset"})
    start = d.vector("start", 3, [2.0, 2.0, 18.0])
    yaw = math.radians(d.number("yaw", 0.0))
    quad = d.string("preset", "meam620")
    radar, faults = _radar(top)
    f = top.sub("filter")
    d_safe = f.number("d_safe", DEFAULT_D_SAFE, min_value=0.0)
    pilot = _pilot(top)
    _check(top, world, start, quad, d_safe, pilot)
    return Scenario(
        name=name,
        description=description,
        duration=duration,
        algorithm=algorithm,
        world=world,
        start=start,
        start_yaw=yaw,
        radar=radar,
        radar_faults=faults,
        filter=MappingProxyType(dict(f.table)),
        pilot=pilot,
        quad=quad,
        source=source,
    )


def load_scenario_file(path: str | Path) -> Scenario:
    """Read and parse one scenario TOML file.

    Raises
    ------
    ScenarioError
        Missing file, TOML syntax error, unknown key or bad value.
    """
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such scenario file")
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: invalid TOML: {exc}") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    return parse_scenario(data, str(path))
