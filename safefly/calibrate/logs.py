"""Flight-log readers: velocity set-point vs estimate per axis, from three log formats.

* **PX4 ULog** (``.ulg``, pyulog): the commanded ``trajectory_setpoint.velocity[i]`` vs
  the estimate ``vehicle_local_position.v{x,y,z}``, in flight: ``vehicle_land_detected`` neither
  ``landed`` nor ``ground_contact``, and ``takeoff_status`` past the take-off ramp.
* **ArduPilot DataFlash** (``.bin`` binary or ``.log`` text, pymavlink's ``DFReader``):
  ``PSCN.TVN``/``VN``, ``PSCE.TVE``/``VE``, ``PSCD.TVD``/``VD`` (the position controller's
  target and estimated velocity), the whole log as one segment.
* **safefly** flight logs (``.npz``/``.csv``, :class:`~safefly.sim.log.FlightLog`):
  ``target`` (velocity commands) vs ``velocity``, the ticks in velocity mode.

NED logs are turned into safefly's z-up frame (``z`` = up); the fit does not depend on the
sign, the axis names do.

Set-points logged at a reduced rate (ULog, DataFlash) are interpolated linearly between
samples (a step between two samples lands, on average, where it happened); safefly logs hold
each tick's command, as the simulator did.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from safefly.calibrate.response import AxisData, hold
from safefly.errors import InputError

AXES = ("x", "y", "z")
_NED_SIGN = (1.0, -1.0, -1.0)


def _intervals(t: np.ndarray, mask: np.ndarray) -> tuple[tuple[float, float], ...]:
    """Maximal time intervals where ``mask`` holds (sample times ``t``)."""
    out = []
    start = None
    for ti, m in zip(t.tolist(), mask.tolist(), strict=True):
        if m and start is None:
            start = ti
        elif not m and start is not None:
            out.append((start, ti))
            start = None
    if start is not None:
        out.append((start, float(t[-1])))
    return tuple(out)


def read_ulog(path: str | Path) -> dict[str, AxisData]:
    """Axes of a PX4 ULog (see the module doc).

    Raises
    ------
    InputError
        pyulog missing, unreadable file, or a topic the fit needs is not in the log.
    """
    try:
        from pyulog import ULog
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise InputError("reading .ulg needs pyulog: pip install 'safefly[logs]'") from exc
    topics = [
        "trajectory_setpoint",
        "vehicle_local_position",
        "vehicle_land_detected",
        "takeoff_status",
    ]
    try:
        ulog = ULog(str(path), topics)
    except Exception as exc:  # pyulog raises plain exceptions on corrupt files
        raise InputError(f"{path}: cannot read as a ULog: {exc}") from None
    t0 = ulog.start_timestamp

    def topic(name: str) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
        try:
            d = ulog.get_dataset(name).data
        except (KeyError, IndexError, ValueError):
            return None
        return (d["timestamp"].astype(np.int64) - t0) / 1e6, d

    got_lp = topic("vehicle_local_position")
    if got_lp is None:
        raise InputError(f"{path}: the log has no vehicle_local_position topic")
    t_lp, lp = got_lp
    # the commanded trajectory (what an offboard companion sends), not the position
    # controller's output vehicle_local_position_setpoint, which feeds back the vehicle's
    # own position error and so leads the response at times
    got_sp = topic("trajectory_setpoint")
    sp_keys = ("velocity[0]", "velocity[1]", "velocity[2]")
    if got_sp is None:
        raise InputError(f"{path}: the log has no trajectory_setpoint topic")
    t_sp, sp = got_sp
    flying = np.ones(t_lp.size, dtype=bool)
    land = topic("vehicle_land_detected")
    if land is not None:  # airborne and off the ground
        for key in ("landed", "ground_contact"):
            flying &= ~hold(land[0], land[1][key].astype(float), t_lp).astype(bool)
    takeoff = topic("takeoff_status")
    if takeoff is not None:  # past the take-off ramp (TAKEOFF_STATE_FLIGHT = 5)
        flying &= hold(takeoff[0], takeoff[1]["takeoff_state"].astype(float), t_lp) == 5
    segs = _intervals(t_lp, flying)
    out = {}
    for i, (axis, key) in enumerate(zip(AXES, ("vx", "vy", "vz"), strict=True)):
        s = _NED_SIGN[i]
        v_sp = s * sp[sp_keys[i]].astype(float)
        ok = np.isfinite(v_sp)
        out[axis] = AxisData(
            axis, t_sp[ok], v_sp[ok], t_lp, s * lp[key].astype(float), segs, "linear"
        )
    return out


def read_dataflash(path: str | Path) -> dict[str, AxisData]:
    """Axes of an ArduPilot DataFlash log (see the module doc).

    Raises
    ------
    InputError
        pymavlink missing, unreadable file, or no ``PSCN``/``PSCE``/``PSCD`` messages.
    """
    try:
        from pymavlink import DFReader
    except ImportError as exc:  # pragma: no cover
        raise InputError(
            "reading DataFlash logs needs pymavlink: pip install 'safefly[logs]'"
        ) from exc
    p = str(path)
    try:
        text = Path(p).suffix.lower() == ".log"
        reader = DFReader.DFReader_text(p) if text else DFReader.DFReader_binary(p)
    except Exception as exc:  # DFReader raises plain exceptions on corrupt files
        raise InputError(f"{path}: cannot read as a DataFlash log: {exc}") from None
    names = {"PSCN": ("x", "N", 1.0), "PSCE": ("y", "E", -1.0), "PSCD": ("z", "D", -1.0)}
    rows: dict[str, list[tuple[float, float, float]]] = {k: [] for k in names}
    while True:
        try:
            m = reader.recv_match(type=list(names))
        except Exception:  # a truncated tail: keep what was read
            break
        if m is None:
            break
        kind = m.get_type()
        suffix = names[kind][1]
        try:
            rows[kind].append(
                (m.TimeUS / 1e6, float(getattr(m, "TV" + suffix)), float(getattr(m, "V" + suffix)))
            )
        except AttributeError:
            continue
    out = {}
    for kind, (axis, _, sign) in names.items():
        r = np.asarray(rows[kind], dtype=float)
        if r.shape[0] < 2:
            continue
        t = r[:, 0]
        seg = ((float(t[0]), float(t[-1])),)
        out[axis] = AxisData(axis, t, sign * r[:, 1], t, sign * r[:, 2], seg, "linear")
    if not out:
        raise InputError(f"{path}: no PSCN/PSCE/PSCD messages (position-controller velocities)")
    return out


def read_flightlog(path: str | Path) -> dict[str, AxisData]:
    """Axes of a safefly :class:`~safefly.sim.log.FlightLog` (see the module doc)."""
    from safefly.sim.log import FlightLog

    log = FlightLog.load(path)
    # one set-point per high-level tick: the first row of each tick
    first = np.flatnonzero(np.diff(np.concatenate([[-1], log.tick])) != 0)
    t_sp = log.t[first]
    vel = log.target_is_velocity[first].astype(bool)
    segs = _intervals(t_sp, vel)
    out = {}
    for i, axis in enumerate(AXES):
        out[axis] = AxisData(
            axis, t_sp, np.where(vel, log.target[first, i], 0.0), log.t, log.velocity[:, i], segs
        )
    return out


def read_log(path: str | Path) -> dict[str, AxisData]:
    """Axes of any supported log, chosen by suffix (``.ulg``; ``.bin``/``.log``; ``.npz``/``.csv``).

    Raises
    ------
    InputError
        Missing file, unknown suffix, or a reader's error.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{path}: no such file")
    suffix = p.suffix.lower()
    if suffix == ".ulg":
        return read_ulog(p)
    if suffix in (".bin", ".log"):
        return read_dataflash(p)
    if suffix in (".npz", ".csv"):
        return read_flightlog(p)
    raise InputError(
        f"{path}: unknown log type {suffix!r} (expected .ulg, .bin, .log, .npz or .csv)"
    )
