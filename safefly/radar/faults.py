"""Seeded per-scan corruption of radar readings: misses, false returns, noise, outliers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safefly.radar.config import RadarFaults

EMPTY_TARGETS = np.zeros((0, 4))
EMPTY_TARGETS.setflags(write=False)


@dataclass(frozen=True)
class SensorFrames:
    """Body-frame axes of each sensor, used to draw directions inside its FOV.

    Attributes
    ----------
    boresight, width_axis, height_axis : ndarray, shape (S, 3)
        Unit axes ``b``, ``l``, ``w`` of each sensor (body frame).
    tan_width, tan_height : ndarray, shape (S,)
        ``tan`` of the half-angles.
    max_range : float
        Detection range [m].
    """

    boresight: np.ndarray
    width_axis: np.ndarray
    height_axis: np.ndarray
    tan_width: np.ndarray
    tan_height: np.ndarray
    max_range: float


def _perturb_directions(u: np.ndarray, std: float, rng: np.random.Generator) -> np.ndarray:
    """Rotate unit vectors ``u`` (k, 3) by small random angles (std per axis, rad)."""
    if std <= 0.0 or len(u) == 0:
        return u
    noise = rng.normal(0.0, std, size=u.shape)
    noise -= np.einsum("kc,kc->k", noise, u)[:, None] * u  # tangent part only
    out = u + np.tan(np.linalg.norm(noise, axis=1, keepdims=True)) * _unit_or_zero(noise)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _unit_or_zero(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.where(n > 0, v / np.where(n > 0, n, 1.0), 0.0)


def corrupt(
    ranges: np.ndarray,
    targets: list[np.ndarray] | None,
    faults: RadarFaults,
    frames: SensorFrames,
    rng: np.random.Generator,
) -> tuple[np.ndarray, list[np.ndarray] | None]:
    """Apply misses, false returns, Gaussian noise and outliers to one scan.

    Parameters
    ----------
    ranges : ndarray, shape (S,)
        True nearest ranges [m] (``inf`` = nothing within range).
    targets : list of ndarray (k_i, 4) or None
        True detections ``[range, ux, uy, uz]`` per sensor (body frame), nearest
        first, or None when the output level has no targets.
    faults : RadarFaults
        Fault configuration.
    frames : SensorFrames
        Sensor axes, for false returns' directions.
    rng : numpy.random.Generator
        The array's generator (the only source of randomness).

    Returns
    -------
    ranges : ndarray, shape (S,)
        Corrupted ranges [m], ``>= 0`` or ``inf``.
    targets : list of ndarray or None
        Corrupted detections, re-sorted nearest first.
    """
    r = np.array(ranges, dtype=float)
    if targets is None:
        tg = None
    elif not (faults.p_miss or faults.p_false or faults.noise_std or faults.p_outlier):
        tg = list(targets)  # only directions may change: new arrays where they do
        counts = [len(t) for t in tg]
        if faults.angle_std > 0.0 and sum(counts):
            table = np.concatenate([t for t in tg if len(t)])
            table[:, 1:] = _perturb_directions(table[:, 1:], faults.angle_std, rng)
            k = 0
            for i, c in enumerate(counts):
                if c:
                    tg[i], k = table[k : k + c], k + c
        return r, tg
    else:
        tg = [t.copy() for t in targets]
    s = len(r)
    if faults.p_miss > 0.0:
        miss = (rng.random(s) < faults.p_miss) & np.isfinite(r)
        r[miss] = np.inf
        if tg is not None:
            for i in np.flatnonzero(miss):
                tg[i] = EMPTY_TARGETS.copy()
    if faults.p_false > 0.0:
        spurious = rng.random(s) < faults.p_false
        fr = rng.uniform(0.0, 1.0, s)
        fr = frames.max_range * (1.0 - fr)  # in (0, max_range]
        uv = rng.uniform(-1.0, 1.0, (s, 2))
        r = np.where(spurious, np.minimum(r, fr), r)
        if tg is not None:
            for i in np.flatnonzero(spurious):
                d = (
                    frames.boresight[i]
                    + uv[i, 0] * frames.tan_width[i] * frames.width_axis[i]
                    + uv[i, 1] * frames.tan_height[i] * frames.height_axis[i]
                )
                row = np.concatenate([[fr[i]], d / np.linalg.norm(d)])
                tg[i] = np.vstack([tg[i], row])
    if faults.noise_std > 0.0:
        noise = rng.normal(0.0, faults.noise_std, s)
        r = np.where(np.isfinite(r), np.maximum(r + noise, 0.0), r)
    if tg is None:
        if faults.p_outlier > 0.0:
            jump = (rng.random(s) < faults.p_outlier) & np.isfinite(r)
            sign = np.where(rng.random(s) < 0.5, -1.0, 1.0)
            r = np.where(jump, np.maximum(r + sign * faults.outlier_magnitude, 0.0), r)
        return r, None
    # Targets of all sensors as one table, sensor by sensor in order.
    counts = [len(t) for t in tg]
    table = np.concatenate(tg) if sum(counts) else np.zeros((0, 4))
    first = np.cumsum([0, *counts[:-1]])
    if faults.noise_std > 0.0 and len(table):
        table[:, 0] = np.maximum(table[:, 0] + rng.normal(0.0, faults.noise_std, len(table)), 0.0)
    if faults.p_outlier > 0.0:
        jump = (rng.random(s) < faults.p_outlier) & np.isfinite(r)
        sign = np.where(rng.random(s) < 0.5, -1.0, 1.0)
        r = np.where(jump, np.maximum(r + sign * faults.outlier_magnitude, 0.0), r)
        for i in np.flatnonzero(jump):
            if counts[i]:
                table[first[i], 0] = r[i]
    if faults.angle_std > 0.0 and len(table):
        # one draw for every sensor's targets, in sensor order (the same numbers as one
        # draw per sensor)
        table[:, 1:] = _perturb_directions(table[:, 1:], faults.angle_std, rng)
    # Nearest first within each sensor (stable), then the reported range follows it.
    sensor = np.repeat(np.arange(s), counts)
    table = table[np.lexsort((table[:, 0], sensor))]
    out = [EMPTY_TARGETS] * s
    for i in np.flatnonzero(counts).tolist():
        out[i] = table[first[i] : first[i] + counts[i]]
    if (faults.noise_std > 0.0 or faults.p_outlier > 0.0) and len(table):
        has = np.array(counts) > 0
        r = np.where(has & np.isfinite(r), table[np.minimum(first, len(table) - 1), 0], r)
    return r, out
