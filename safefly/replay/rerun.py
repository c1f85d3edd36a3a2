"""A flight as a rerun recording (``.rrd``, rerun-sdk), for rerun's 3D viewer.

Entities (timeline ``time``, seconds of simulated time, one entry per high-level tick, at
the tick's start: the pose its scan was taken at, the command it answered):

====================================  =======================================================
``world/tank``                        the tank, a wireframe box (static)
``world/obstacles/<i>``               cylinders, segments (lines with their radius), boxes
                                      (static; dimmer when ``known = false``)
``drone/trajectory``                  the whole flown path, every logged row (static line)
``drone/position``                    the drone, a point of its body radius
``drone/radar/<sensor>``              each sensor's pyramid in the world frame, as long as its
                                      reading (``max_range`` when nothing is seen); red =
                                      something seen, green = free, grey = faulty or stale
``drone/velocity/pilot``              the pilot's velocity command (arrow from the drone)
``drone/velocity/safe``               the command the controller sent (arrow)
``plots/clearance``                   true body clearance to the nearest surface [m]
``plots/d_safe``                      the clearance the filter keeps [m]
``plots/range/<sensor>``              each sensor's reading [m] (only finite ones)
====================================  =======================================================

:func:`export_rerun` takes a :class:`~safefly.sim.log.FlightLog`, its scenario and, when
recorded (:class:`ScanRecorder`), the scans the controller saw; without them the scans are
taken again from the logged poses with the scenario's radar (same geometry; its noise and
faults are drawn anew).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from safefly.controller import Command, HighLevelController, Observation
from safefly.errors import ConfigError, InputError
from safefly.filter.config import FilterConfig
from safefly.radar.scan import RadarScan, SensorSpec
from safefly.state import rotation_zxy

ENTITIES = (
    "world/tank",
    "drone/trajectory",
    "drone/position",
    "drone/velocity/pilot",
    "drone/velocity/safe",
    "plots/clearance",
    "plots/d_safe",
)
"""Entities every export holds (plus ``world/obstacles/<i>``, ``drone/radar/<sensor>`` and
``plots/range/<sensor>`` per obstacle and sensor)."""
TIMELINE = "time"
_RED, _GREEN, _GREY = (230, 60, 50), (60, 180, 90), (150, 150, 150)
_PILOT, _SAFE = (240, 170, 0), (30, 110, 230)


def _rerun() -> Any:
    try:
        import rerun as rr
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ConfigError("--rerun needs rerun-sdk: pip install 'safefly[rerun]'") from exc
    return rr


class ScanRecorder:
    """A :class:`~safefly.controller.HighLevelController` that keeps every scan it passes on.

    Parameters
    ----------
    inner : HighLevelController
        The controller that decides.
    """

    def __init__(self, inner: HighLevelController) -> None:
        self.inner = inner
        self.scans: list[RadarScan | None] = []

    def reset(self) -> None:
        """Reset the inner controller and forget the scans."""
        self.inner.reset()
        self.scans = []

    def update(self, obs: Observation) -> Command:
        """Record ``obs.scan``, then ask the inner controller."""
        self.scans.append(obs.scan)
        return self.inner.update(obs)


def sensor_pyramid(sensor: SensorSpec, length: float) -> np.ndarray:
    """The four corner directions of a sensor's pyramid times ``length``, body frame, (4, 3).

    Corner ``u ∝ b + s₁·tan(half_width)·e₁ + s₂·tan(half_height)·e₂`` with ``b`` the
    boresight, ``e₁`` horizontal (left of ``b``; body y for a vertical ``b``) and
    ``e₂ = b × e₁``: the pyramid bounded by the sensor's two azimuth and two elevation planes.
    """
    b = np.asarray(sensor.boresight, dtype=float)
    b = b / np.linalg.norm(b)
    e1 = np.cross([0.0, 0.0, 1.0], b)
    if np.linalg.norm(e1) < 1e-9:
        e1 = np.array([0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(b, e1)
    tw, th = math.tan(sensor.half_width), math.tan(sensor.half_height)
    out = []
    for s1, s2 in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        u = b + s1 * tw * e1 + s2 * th * e2
        out.append(length * u / np.linalg.norm(u))
    return np.array(out)


def _pyramid_strips(apex: np.ndarray, rot: np.ndarray, sensor: SensorSpec, length: float) -> list:
    c = apex + sensor_pyramid(sensor, length) @ rot.T
    return [[apex, c[i]] for i in range(4)] + [[c[0], c[1], c[2], c[3], c[0]]]


def _obstacles(rec: Any, rr: Any, world: Any) -> None:
    from safefly.world.primitives import Box, Cylinder, Segment

    for i, ob in enumerate(world.obstacles):
        colour = (0, 200, 220) if ob.known else (0, 120, 140)
        path = f"world/obstacles/{i}"
        if isinstance(ob, Cylinder):
            z0, z1 = ob.z
            rec.log(
                path,
                rr.Cylinders3D(
                    lengths=[z1 - z0], radii=[ob.radius],
                    centers=[[ob.center[0], ob.center[1], 0.5 * (z0 + z1)]], colors=[colour],
                    labels=[ob.name or "cylinder"],
                ),
                static=True,
            )  # fmt: skip
        elif isinstance(ob, Segment):
            rec.log(
                path,
                rr.LineStrips3D([[ob.a, ob.b]], radii=[max(ob.radius, 0.01)], colors=[colour],
                                labels=[ob.name or "segment"]),
                static=True,
            )  # fmt: skip
        elif isinstance(ob, Box):
            rec.log(
                path,
                rr.Boxes3D(mins=[ob.min], sizes=[np.subtract(ob.max, ob.min)], colors=[colour],
                           labels=[ob.name or "box"]),
                static=True,
            )  # fmt: skip


def _radar(
    rec: Any,
    rr: Any,
    scans: Sequence[RadarScan | None],
    times: np.ndarray,
    pos: np.ndarray,
    stale: float,
) -> None:
    """``drone/radar/<sensor>`` pyramids and ``plots/range/<sensor>`` readings, as columns."""
    strips: dict[str, list] = {}
    colours: dict[str, list] = {}
    when: dict[str, list] = {}
    ranges: dict[str, tuple[list, list]] = {}
    for k, scan in enumerate(scans):
        if scan is None:
            continue
        rot = np.asarray(scan.rotation, dtype=float)
        ages = scan.ages()
        for i, s in enumerate(scan.sensors):
            rng = float(scan.ranges[i])
            length = rng if math.isfinite(rng) else s.max_range
            faulty = not bool(scan.healthy[i]) or ages[i] > stale
            colour = _GREY if faulty else (_RED if bool(scan.detected[i]) else _GREEN)
            strips.setdefault(s.name, []).extend(_pyramid_strips(pos[k], rot, s, length))
            colours.setdefault(s.name, []).extend([colour] * 5)
            when.setdefault(s.name, []).append(times[k])
            if math.isfinite(rng):
                t_r, v_r = ranges.setdefault(s.name, ([], []))
                t_r.append(times[k])
                v_r.append(rng)
    for name, items in strips.items():
        cols = rr.LineStrips3D.columns(strips=items, colors=colours[name]).partition(
            [5] * len(when[name])
        )
        index = [rr.TimeColumn(TIMELINE, duration=np.asarray(when[name]))]
        rec.send_columns(f"drone/radar/{name}", indexes=index, columns=cols)
    for name, (t_r, v_r) in ranges.items():
        index = [rr.TimeColumn(TIMELINE, duration=np.asarray(t_r))]
        rec.send_columns(
            f"plots/range/{name}", indexes=index, columns=rr.Scalars.columns(scalars=v_r)
        )


def tick_starts(log: Any) -> np.ndarray:
    """Row of the state at the start of each tick (row ``k·n_att``), shape (n_ticks,)."""
    n_att = max(1, round(float(log.dt_tick) / float(log.dt_att)))
    n_ticks = int(np.max(log.tick)) + 1
    return np.minimum(np.arange(n_ticks) * n_att, len(log) - 1)


def _rescan(log: Any, scenario: Any, rows: np.ndarray) -> list[RadarScan | None]:
    if scenario.radar is None:
        return [None] * rows.size
    from safefly.radar import RadarArray

    radar = RadarArray(scenario.radar, scenario.radar_faults, scenario.world)
    return [radar.scan(float(log.t[r]), log.position[r], rotation_zxy(log.euler[r])) for r in rows]


def export_rerun(
    log: Any,
    scenario: Any,
    path: str | Path,
    scans: Sequence[RadarScan | None] | None = None,
) -> Path:
    """Write ``log`` of ``scenario`` as a rerun recording to ``path`` (see the module doc).

    Parameters
    ----------
    log : FlightLog
        The run.
    scenario : Scenario
        What was flown (tank, obstacles, radar, ``[filter] d_safe``).
    path : str or Path
        The ``.rrd`` file.
    scans : sequence of RadarScan or None, optional
        One per tick (e.g. :attr:`ScanRecorder.scans`); default: scanned again.

    Raises
    ------
    InputError
        ``scans`` has the wrong length, or the file cannot be written.
    ConfigError
        rerun-sdk is not installed.
    """
    rr = _rerun()
    rows = log.tick_rows()  # the tick's values (pilot, command)
    starts = tick_starts(log)  # the state the tick's scan saw
    if scans is None:
        scans = _rescan(log, scenario, starts)
    if len(scans) != rows.size:
        raise InputError(f"export_rerun: {len(scans)} scans for {rows.size} ticks")
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{path}: cannot write: {exc.strerror}") from None
    rec = rr.RecordingStream("safefly", recording_id=f"{log.scenario}-{log.algorithm}")
    rec.save(str(p))
    try:
        size = np.asarray(scenario.world.tank.size, dtype=float)
        rec.log("world/tank", rr.Boxes3D(mins=[[0.0, 0.0, 0.0]], sizes=[size],
                                         colors=[(40, 40, 40)]), static=True)  # fmt: skip
        _obstacles(rec, rr, scenario.world)
        rec.log(
            "drone/trajectory",
            rr.LineStrips3D([log.position], colors=[(220, 40, 40)], radii=[0.02]),
            static=True,
        )
        table = scenario.filter or {}
        d_safe = float(table.get("d_safe", FilterConfig.d_safe))
        stale = float(table.get("stale_timeout", FilterConfig.stale_timeout))
        times = log.t[starts].astype(float)
        index = [rr.TimeColumn(TIMELINE, duration=times)]
        pos = log.position[starts]
        n = rows.size
        rec.send_columns(
            "drone/position",
            indexes=index,
            columns=rr.Points3D.columns(positions=pos, radii=np.full(n, log.radius)),
        )
        pilot = np.nan_to_num(log.pilot_velocity[rows])
        is_vel = log.target_is_velocity[rows].astype(bool)[:, None]
        safe = np.where(is_vel, log.target[rows], log.ref_velocity[rows])
        for name, vec, colour in (("pilot", pilot, _PILOT), ("safe", safe, _SAFE)):
            cols = rr.Arrows3D.columns(origins=pos, vectors=vec, colors=np.tile(colour, (n, 1)))
            rec.send_columns(f"drone/velocity/{name}", indexes=index, columns=cols)
        for name, values in (("clearance", log.clearance[starts]), ("d_safe", np.full(n, d_safe))):
            cols = rr.Scalars.columns(scalars=np.asarray(values, dtype=float))
            rec.send_columns(f"plots/{name}", indexes=index, columns=cols)
        _radar(rec, rr, scans, times, pos, stale)
    finally:
        rec.flush()
        rec.disconnect()
    return p
