"""Synthetic flight logs of a vehicle with known velocity response, for testing the fit.

:func:`synthetic_axis` flies the model of :mod:`safefly.calibrate.response` (explicit Euler
at 1 ms, a different integrator from the fit's) through random velocity steps at random
times and samples set-point and (noisy) estimate at ``log_rate``; :func:`write_dataflash`
writes such axes as an ArduPilot DataFlash binary log (``FMT`` + ``PSCN``/``PSCE``/``PSCD``
records) that pymavlink's ``DFReader`` reads.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from safefly.calibrate.response import AxisData

_HEAD = b"\xa3\x95"
_FMT_TYPE = 128
_PSC = {"x": ("PSCN", "N", 1.0, 200), "y": ("PSCE", "E", -1.0, 201), "z": ("PSCD", "D", -1.0, 202)}


def synthetic_axis(
    axis: str,
    delay: float,
    tau: float,
    accel: float,
    duration: float = 30.0,
    log_rate: float = 50.0,
    noise: float = 0.02,
    step: float = 2.0,
    seed: int = 0,
) -> AxisData:
    """One axis of a synthetic flight.

    Parameters
    ----------
    axis : str
        Axis name.
    delay, tau, accel : float
        The true response: dead time [s], time constant [s], acceleration limit [m/s²].
    duration : float
        Log length [s].
    log_rate : float
        Sampling rate of set-point and estimate [Hz].
    noise : float
        Standard deviation of the estimate's noise [m/s].
    step : float
        Set-points are drawn uniformly in ``[−step, step]`` [m/s], held 1.5–3.5 s each.
    seed : int
        Random seed.
    """
    rng = np.random.default_rng(seed)
    dt = 0.001
    n = round(duration / dt)
    t = np.arange(n) * dt
    u = np.zeros(n)
    edge = 1.0
    while edge < duration:
        length = rng.uniform(1.5, 3.5)
        u[(t >= edge) & (t < edge + length)] = rng.uniform(-step, step)
        edge += length
    lag = round(delay / dt)
    v = np.zeros(n)
    for i in range(1, n):
        target = u[i - 1 - lag] if i - 1 - lag >= 0 else 0.0
        a = min(max((target - v[i - 1]) / tau, -accel), accel)
        v[i] = v[i - 1] + dt * a
    every = round(1.0 / (log_rate * dt))
    idx = np.arange(0, n, every)
    ts = t[idx]
    return AxisData(
        axis,
        ts,
        u[idx],
        ts,
        v[idx] + rng.normal(0.0, noise, idx.size),
        ((float(ts[0]), float(ts[-1])),),
        "linear",
    )


def write_dataflash(path: str | Path, axes: Mapping[str, AxisData]) -> Path:
    """Write ``axes`` (keys ``x``, ``y``, ``z``; z up) as a DataFlash ``.bin`` log.

    Each axis becomes ``PSC{N,E,D}`` records ``TimeUS, TV*, V*`` (target and estimated
    velocity, NED signs) at its estimate times; the set-point is sampled there.
    """
    p = Path(path)
    out = bytearray()

    def fmt(type_id: int, length: int, name: str, form: str, cols: str) -> None:
        out.extend(
            _HEAD
            + bytes([_FMT_TYPE])
            + struct.pack(
                "<BB4s16s64s", type_id, length, name.encode(), form.encode(), cols.encode()
            )
        )

    fmt(_FMT_TYPE, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
    for key, (name, suffix, _, type_id) in _PSC.items():
        if key in axes:
            fmt(type_id, 3 + 16, name, "Qff", f"TimeUS,TV{suffix},V{suffix}")
    records = []
    for key, data in axes.items():
        name, _, sign, type_id = _PSC[key]
        sp = data.setpoint(data.t)
        for ti, si, vi in zip(data.t.tolist(), sp.tolist(), data.v.tolist(), strict=True):
            us = round(ti * 1e6)
            records.append((us, type_id, struct.pack("<Qff", us, sign * si, sign * vi)))
    for _, type_id, payload in sorted(records, key=lambda r: (r[0], r[1])):
        out.extend(_HEAD + bytes([type_id]) + payload)
    p.write_bytes(bytes(out))
    return p
