"""Draw random flights from a :class:`~safefly.campaign.spec.CampaignSpec`.

Flight ``i`` of a spec is a pure function of ``(spec, i)``: its numbers come from
``numpy.random.default_rng([spec.seed, i, attempt])``. It is built as an ordinary
scenario table, written as TOML text and parsed back by the scenario loader, so the
flight flown *is* the file (``Flight.toml``) and ``safefly run`` re-flies it. A draw
the loader rejects (e.g. a start closer than ``d_safe`` to an obstacle) is redrawn with
the next ``attempt``; the generator never emits a file the loader does not accept.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from safefly.campaign.spec import CampaignSpec, RadarProfile
from safefly.campaign.tomlwrite import dumps
from safefly.errors import CampaignError, ScenarioError
from safefly.scenarios.checks import obstacle_primitive

MAX_ATTEMPTS = 50
"""Redraws of one flight before the generator gives up."""
START_MARGIN = 0.3
"""Extra body clearance of the start beyond ``d_safe`` to every obstacle [m]."""
PLACE_TRIES = 20
"""Redraws of one obstacle that comes too close to the start before it is left out."""
WIRE_RADIUS = 0.0025
"""Radius of a 5 mm wire [m]."""

Obstacle = dict[str, Any]


@dataclass(frozen=True)
class Flight:
    """One generated flight.

    Attributes
    ----------
    index : int
        Flight number in the campaign.
    attempt : int
        Draw that the loader accepted (0 = the first).
    toml : str
        The scenario file.
    params : tuple of (str, value)
        Scenario parameters for the results table (tank size, obstacle kinds, pilot,
        radar profile and its drawn values, duration, ...).
    """

    index: int
    attempt: int
    toml: str
    params: tuple[tuple[str, Any], ...]

    @property
    def name(self) -> str:
        """File stem of the flight, e.g. ``flight-000042``."""
        return f"flight-{self.index:06d}"

    def scenario(self, source: str | None = None) -> Any:
        """The flight as a :class:`~safefly.scenarios.Scenario` (parsed from :attr:`toml`)."""
        from safefly.scenarios.loader import parse_scenario

        return parse_scenario(tomllib.loads(self.toml), source or f"{self.name}.toml")


# ---------------------------------------------------------------------- helpers
def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _weighted(rng: np.random.Generator, items: tuple[tuple[str, float], ...]) -> str:
    w = np.array([x for _, x in items], dtype=float)
    return items[int(rng.choice(len(items), p=w / w.sum()))][0]


def _line(c: np.ndarray, u: np.ndarray, size: np.ndarray) -> tuple[float, float]:
    """Parameters ``(t0, t1)`` where the line ``c + t·u`` enters and leaves the tank."""
    lo, hi = -math.inf, math.inf
    for k in range(3):
        if abs(u[k]) < 1e-12:
            continue
        a, b = (0.0 - c[k]) / u[k], (size[k] - c[k]) / u[k]
        lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
    return lo, hi


def _pt(p: np.ndarray, size: np.ndarray) -> list[float]:
    return [float(v) for v in np.clip(p, 0.0, size)]


def _segment(c: np.ndarray, u: np.ndarray, half: float, radius: float, size: np.ndarray) -> Any:
    t0, t1 = _line(c, u, size)
    t0, t1 = max(t0, -half), min(t1, half)
    if t1 - t0 < 0.05:
        return None
    return {
        "type": "segment",
        "a": _pt(c + t0 * u, size),
        "b": _pt(c + t1 * u, size),
        "radius": radius,
    }


def _box(lo: np.ndarray, hi: np.ndarray, size: np.ndarray) -> Any:
    lo, hi = np.clip(lo, 0.0, size), np.clip(hi, 0.0, size)
    if np.any(hi - lo < 0.02):
        return None
    return {"type": "box", "min": _pt(lo, size), "max": _pt(hi, size)}


# ---------------------------------------------------------------------- obstacle kinds
def _vertical_pipe(rng: np.random.Generator, c: np.ndarray, size: np.ndarray) -> list[Obstacle]:
    z = [0.0, float(size[2])]
    if rng.random() < 0.5:
        z = [float(rng.uniform(0.0, c[2])), float(rng.uniform(c[2], size[2]))]
        if z[1] - z[0] < 0.3:
            z = [0.0, float(size[2])]
    radius = float(rng.uniform(0.05, 0.6))
    return [{"type": "cylinder", "center": _pt(c, size)[:2], "radius": radius, "z": z}]


def _horizontal_pipe(rng: np.random.Generator, c: np.ndarray, size: np.ndarray) -> list[Obstacle]:
    th = rng.uniform(-math.pi, math.pi)
    u = np.array([math.cos(th), math.sin(th), 0.0])
    half = math.inf if rng.random() < 0.5 else float(rng.uniform(1.5, 6.0))
    return [_segment(c, u, half, float(rng.uniform(0.05, 0.4)), size)]


def _slanted_pipe(rng: np.random.Generator, c: np.ndarray, size: np.ndarray) -> list[Obstacle]:
    half = float(rng.uniform(1.5, 6.0))
    return [_segment(c, _unit(rng), half, float(rng.uniform(0.05, 0.3)), size)]


def _beam(rng: np.random.Generator, c: np.ndarray, size: np.ndarray) -> list[Obstacle]:
    axis = int(rng.integers(3))
    half = rng.uniform(0.1, 0.4, size=3)
    half[axis] = math.inf if rng.random() < 0.5 else rng.uniform(1.0, 5.0)
    return [_box(c - half, c + half, size)]


def _boxy(rng: np.random.Generator, c: np.ndarray, size: np.ndarray) -> list[Obstacle]:
    half = rng.uniform(0.3, 1.5, size=3)
    return [_box(c - half, c + half, size)]


def _valve(rng: np.random.Generator, c: np.ndarray, size: np.ndarray) -> list[Obstacle]:
    h = float(rng.uniform(0.2, 1.0))
    z0, z1 = max(0.0, c[2] - h / 2), min(float(size[2]), c[2] + h / 2)
    if z1 - z0 < 0.1:
        return [None]
    wheel = {
        "type": "cylinder",
        "center": _pt(c, size)[:2],
        "radius": float(rng.uniform(0.3, 1.0)),
        "z": [float(z0), float(z1)],
    }
    out: list[Any] = [wheel]
    if z0 > 0.1:
        foot = np.array([c[0], c[1], 0.0])
        out.append(
            {"type": "segment", "a": _pt(foot, size), "b": [*_pt(c, size)[:2], float(z0)]}
            | {"radius": 0.05}
        )
    return out


def _wire(rng: np.random.Generator, c: np.ndarray, size: np.ndarray) -> list[Obstacle]:
    return [_segment(c, _unit(rng), math.inf, WIRE_RADIUS, size)]


def _clutter(rng: np.random.Generator, c: np.ndarray, size: np.ndarray) -> list[Obstacle]:
    out: list[Any] = []
    for _ in range(int(rng.integers(3, 9))):
        p = c + rng.uniform(-0.75, 0.75, size=3)
        r = float(rng.uniform(0.05, 0.25))
        if rng.random() < 0.5:
            out.append(_box(p - r, p + r, size))
        else:
            out.append(_segment(p, _unit(rng), 0.005, r, size))
    return out


KIND_BUILDERS: dict[str, Callable[[np.random.Generator, np.ndarray, np.ndarray], list[Any]]] = {
    "vertical_pipe": _vertical_pipe,
    "horizontal_pipe": _horizontal_pipe,
    "slanted_pipe": _slanted_pipe,
    "beam": _beam,
    "box": _boxy,
    "valve": _valve,
    "wire": _wire,
    "clutter": _clutter,
}
"""Obstacle kind -> builder ``(rng, anchor (3,), tank size (3,)) -> [obstacle table or None]``."""


def _clearance(o: Obstacle, p: np.ndarray) -> float:
    """Distance [m] from point ``p`` (3,) to the surface of obstacle table ``o``."""
    from safefly.world import Tank, World

    return float(World(Tank((1e9, 1e9, 1e9)), (obstacle_primitive(o),)).obstacle_distances(p)[0, 1])


# ---------------------------------------------------------------------- one flight
class _Draw:
    """The draws of one attempt at one flight."""

    def __init__(self, spec: CampaignSpec, index: int, attempt: int, radius: float) -> None:
        self.spec, self.radius = spec, radius
        self.rng = np.random.default_rng([spec.seed, index, attempt])
        rng = self.rng
        self.size = np.array([rng.uniform(*r) for r in spec.tank])
        self.duration = float(rng.uniform(*spec.duration))
        self.pilot_kind = _weighted(rng, spec.pilot_kinds)
        self.speed = float(rng.uniform(*spec.speed))
        self.yaw = float(rng.uniform(-180.0, 180.0))
        self.start = self._start()
        self.obstacles: list[Obstacle] = []
        self.kinds: list[str] = []
        self._obstacles()

    def _start(self) -> np.ndarray:
        rng, size, spec = self.rng, self.size, self.spec
        m = np.minimum(self.radius + spec.d_safe + 1.0, size / 2 - 0.05)
        start = rng.uniform(m, size - m)
        if self.pilot_kind == "wall_follow":
            self.yaw = float(90.0 * rng.integers(4))
            self.side = "left" if rng.random() < 0.5 else "right"
            self.distance = float(rng.uniform(max(1.5, spec.d_safe + 0.2), 3.0))
            yaw = math.radians(self.yaw)
            sign = 1.0 if self.side == "left" else -1.0
            towards = np.array([-math.sin(yaw) * sign, math.cos(yaw) * sign, 0.0])
            ahead = np.array([math.cos(yaw), math.sin(yaw), 0.0])
            k, a = int(np.argmax(np.abs(towards))), int(np.argmax(np.abs(ahead)))
            gap = self.radius + self.distance + float(rng.uniform(-0.3, 0.3))
            start[k] = size[k] - gap if towards[k] > 0 else gap
            back = float(rng.uniform(m[a], max(m[a], 0.4 * size[a])))
            start[a] = back if ahead[a] > 0 else size[a] - back
        return start

    def _obstacles(self) -> None:
        rng, spec = self.rng, self.spec
        lo, hi = spec.obstacle_distance
        need = spec.d_safe + self.radius + START_MARGIN
        for _ in range(int(rng.integers(spec.obstacle_count[0], spec.obstacle_count[1] + 1))):
            kind = _weighted(rng, spec.obstacle_kinds)
            for _try in range(PLACE_TRIES):
                c = self.start + _unit(rng) * rng.uniform(lo, hi)
                c = np.clip(c, 0.2, self.size - 0.2)
                parts = [o for o in KIND_BUILDERS[kind](rng, c, self.size) if o is not None]
                if parts and all(_clearance(o, self.start) >= need for o in parts):
                    known = bool(rng.random() < spec.known)
                    for o in parts:
                        o["known"] = known
                        o["name"] = kind
                    self.obstacles.extend(parts)
                    self.kinds.append(kind)
                    break

    # ------------------------------------------------------------------ pilots
    def _aim(self) -> np.ndarray:
        """A unit direction from the start at an obstacle (or a wall if there is none)."""
        rng = self.rng
        if self.obstacles and rng.random() < 0.85:
            o = self.obstacles[int(rng.integers(len(self.obstacles)))]
            from safefly.world import Tank, World

            w = World(Tank((1e9, 1e9, 1e9)), (obstacle_primitive(o),))
            target = w.nearest(self.start)[1][0] + rng.normal(scale=0.3, size=3)
        else:
            target = rng.uniform(0.0, self.size)  # a point on a random wall, floor or roof
            k = int(rng.integers(3))
            target[k] = self.size[k] if rng.random() < 0.5 else 0.0
        d = target - self.start
        return d / max(float(np.linalg.norm(d)), 1e-9)

    def _direction(self) -> np.ndarray:
        rng = self.rng
        if self.pilot_kind == "random":
            return _unit(rng)
        u = self._aim()
        if self.pilot_kind == "slide":
            axis = np.cross(u, _unit(rng))
            axis /= max(float(np.linalg.norm(axis)), 1e-9)
            ang = math.radians(rng.uniform(30.0, 60.0))
            u = u * math.cos(ang) + np.cross(axis, u) * math.sin(ang)
        return u

    def pilot(self) -> dict[str, Any]:
        rng, spec = self.rng, self.spec
        if self.pilot_kind == "wall_follow":
            speed = float(rng.uniform(0.5, 1.5))
            return {"wall_follow": {"side": self.side, "distance": self.distance, "speed": speed}}
        if self.pilot_kind == "waypoints":
            return self._waypoints()
        n = int(rng.integers(spec.aim_changes[0], spec.aim_changes[1] + 1))
        times = [0.0, *sorted(float(t) for t in rng.uniform(1.0, self.duration, size=n))]
        commands = []
        for t in times:
            v = self.speed * self._direction()
            commands.append({"t": t, "v": [float(x) for x in v]})
        first = np.asarray(commands[0]["v"])
        if np.hypot(first[0], first[1]) > 1e-6:
            self.yaw = math.degrees(math.atan2(first[1], first[0]))
        return {"commands": _strictly_increasing(commands)}

    def _waypoints(self) -> dict[str, Any]:
        rng = self.rng
        need = self.spec.d_safe + self.radius + 0.5
        m = np.minimum(need, self.size / 2 - 0.05)
        pts: list[list[float]] = []
        for _ in range(int(rng.integers(2, 5))):
            for _try in range(PLACE_TRIES):
                p = rng.uniform(m, self.size - m)
                if all(_clearance(o, p) >= need for o in self.obstacles):
                    pts.append([float(v) for v in p])
                    break
        if not pts:
            pts = [[float(v) for v in self.start]]
        return {"waypoints": pts, "tolerance": 0.3}

    def radar(self, profile: RadarProfile) -> dict[str, Any]:
        """The ``[radar]`` table: the profile's draws, then a per-flight seed."""
        table: dict[str, Any] = {}
        draws = dict(profile.keys)
        for key in ("mode", "up_down", "n_sectors"):  # the array size the index draws need
            if key in draws:
                table[key] = draws[key].sample(self.rng, 0)
        n = int(table.get("n_sectors", 6)) + (2 if table.get("up_down", False) else 0)
        for key, draw in profile.keys:
            if key not in table:
                table[key] = draw.sample(self.rng, n)
        table.setdefault("seed", int(self.rng.integers(2**31)))
        return table


def _strictly_increasing(commands: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for c in commands:
        if out and c["t"] <= out[-1]["t"] + 1e-3:
            continue
        out.append(c)
    return out


def _attempt(spec: CampaignSpec, index: int, attempt: int, radius: float) -> Flight:
    d = _Draw(spec, index, attempt, radius)
    pilot = d.pilot()
    profile = spec.radar[
        int(d.rng.choice(len(spec.radar), p=_probabilities([p.weight for p in spec.radar])))
    ]
    radar = d.radar(profile)
    name = f"flight-{index:06d}"
    data: dict[str, Any] = {
        "name": name,
        "description": (
            f"campaign {spec.source} seed {spec.seed} flight {index}: {d.pilot_kind} pilot, "
            f"radar {profile.name}, obstacles {'+'.join(d.kinds) or 'none'}"
        ),
        "duration": d.duration,
        "algorithm": spec.algorithm,
        "tank": {"size": [float(v) for v in d.size]},
        "obstacles": d.obstacles,
        "drone": {"start": [float(v) for v in d.start], "yaw": d.yaw, "preset": spec.preset},
        "radar": radar,
        "filter": {"d_safe": spec.d_safe}
        | {k: list(v) if isinstance(v, tuple) else v for k, v in spec.filter},
        "pilot": pilot,
    }
    header = (
        f"Generated by safefly.campaign: spec {spec.source}, seed {spec.seed}, flight {index}, "
        f"attempt {attempt}.\nRe-fly with: safefly run {name}.toml"
    )
    text = dumps(data, header)
    params: dict[str, Any] = {
        "flight": index,
        "seed": spec.seed,
        "attempt": attempt,
        "tank_x": float(d.size[0]),
        "tank_y": float(d.size[1]),
        "tank_z": float(d.size[2]),
        "n_obstacles": len(d.obstacles),
        "obstacle_kinds": "+".join(d.kinds),
        "pilot": d.pilot_kind,
        "speed": d.speed if "commands" in pilot else None,
        "radar_profile": profile.name,
        "duration": d.duration,
        "d_safe": spec.d_safe,
        "algorithm": spec.algorithm,
    }
    for key in spec.radar_keys():
        v = radar.get(key)
        params[f"radar_{key}"] = ",".join(str(i) for i in v) if isinstance(v, list) else v
    return Flight(index, attempt, text, tuple(params.items()))


def _probabilities(weights: list[float]) -> np.ndarray:
    w = np.asarray(weights, dtype=float)
    return w / w.sum()


def body_radius(spec: CampaignSpec) -> float:
    """Body radius [m] of the spec's vehicle preset.

    Raises
    ------
    CampaignError
        Unknown preset.
    """
    from safefly.model.params import QuadParams

    try:
        return float(QuadParams.preset(spec.preset).radius)
    except Exception as exc:  # ConfigError: unknown preset
        raise CampaignError(f"{spec.source}: preset: {exc}") from None


def generate_flight(spec: CampaignSpec, index: int, radius: float | None = None) -> Flight:
    """Flight ``index`` of ``spec`` (deterministic; see the module doc).

    :func:`generate_scenario` gives the parsed scenario with it.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    index : int
        Flight number (>= 0).
    radius : float, optional
        Body radius [m]; default that of ``spec.preset``.

    Raises
    ------
    CampaignError
        No draw the scenario loader accepts in :data:`MAX_ATTEMPTS` attempts; the message
        gives the loader's last complaint (naming the key).
    """
    return generate_scenario(spec, index, radius)[0]


def generate_scenario(
    spec: CampaignSpec, index: int, radius: float | None = None
) -> tuple[Flight, Any]:
    """:func:`generate_flight` and the :class:`~safefly.scenarios.Scenario` the loader
    made of it (``flight.scenario()``, parsed once).

    Raises
    ------
    CampaignError
        As :func:`generate_flight`.
    """
    r = body_radius(spec) if radius is None else radius
    last = ""
    for attempt in range(MAX_ATTEMPTS):
        flight = _attempt(spec, index, attempt, r)
        try:
            scenario = flight.scenario()
        except ScenarioError as exc:
            last = str(exc)
            continue
        return flight, scenario
    raise CampaignError(
        f"{spec.source}: flight {index}: no valid scenario in {MAX_ATTEMPTS} draws; last: {last}"
    )


def probe(spec: CampaignSpec, n: int = 4) -> None:
    """Draw the first ``n`` flights and one flight per radar profile, to fail early.

    A radar profile whose values the scenario loader rejects raises
    :class:`CampaignError` naming the spec file, the profile and the key.
    """
    r = body_radius(spec)
    for i, profile in enumerate(spec.radar):
        one = CampaignSpec(**{**spec.__dict__, "radar": (profile,)})
        try:
            _attempt(one, 0, 0, r).scenario(f"{spec.source}: radar[{i}] ({profile.name})")
        except ScenarioError as exc:
            if "radar" in str(exc):
                raise CampaignError(str(exc)) from None
    for i in range(n):
        generate_flight(spec, i, r)
