"""Seeded per-scan corruption of radar readings: misses, false returns, noise, outliers."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from safefly.jit import jit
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


def _perturb_directions(table: np.ndarray, std: float, rng: np.random.Generator) -> None:
    """Rotate the unit directions ``table[:, 1:]`` (table (k, 4)) in place by small
    random angles (``std`` per axis [rad]): a draw ``normal(0, std, (k, 3))``, its part
    tangent to each direction as the rotation vector."""
    if std <= 0.0 or len(table) == 0:
        return
    noise = rng.normal(0.0, std, size=(len(table), 3))
    angle = _tangent_part(table, noise)
    # numpy's tan, not libm's: numpy may use its own vectorised one, different in the last bit
    _turn(table, noise, angle, np.tan(angle))


@jit
def _tangent_part(table: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """``noise`` (k, 3) minus its component along each direction ``table[:, 1:]``, in
    place; returns its norms (k,) [rad].

    The dot products are summed as ``(n0·u0 + n2·u2) + n1·u1``, the order of numpy's
    ``einsum`` on this data, so that the simulated scans keep their last bits.
    """
    k = len(table)
    angle = np.empty(k)
    for i in range(k):
        u0, u1, u2 = table[i, 1], table[i, 2], table[i, 3]
        dot = (noise[i, 0] * u0 + noise[i, 2] * u2) + noise[i, 1] * u1
        t0 = noise[i, 0] - dot * u0
        t1 = noise[i, 1] - dot * u1
        t2 = noise[i, 2] - dot * u2
        noise[i, 0], noise[i, 1], noise[i, 2] = t0, t1, t2
        angle[i] = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    return angle


@jit
def _turn(table: np.ndarray, axis: np.ndarray, angle: np.ndarray, tan: np.ndarray) -> None:
    """Directions ``table[:, 1:]`` moved by ``tan`` (k,) along the tangent vectors ``axis``
    (k, 3) of norms ``angle`` (k,) (not at all where ``angle`` is 0), and normalised again,
    in place."""
    for i in range(len(table)):
        a = angle[i]
        w0 = w1 = w2 = 0.0
        if a > 0.0:
            w0, w1, w2 = axis[i, 0] / a, axis[i, 1] / a, axis[i, 2] / a
        o0 = table[i, 1] + tan[i] * w0
        o1 = table[i, 2] + tan[i] * w1
        o2 = table[i, 3] + tan[i] * w2
        n = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
        table[i, 1], table[i, 2], table[i, 3] = o0 / n, o1 / n, o2 / n


def split_targets(table: np.ndarray, counts: np.ndarray) -> list[np.ndarray]:
    """Per-sensor views ``(counts[i], 4)`` of a targets table (n, 4) that holds the
    detections sensor by sensor; :data:`EMPTY_TARGETS` for a sensor with none."""
    out = [EMPTY_TARGETS] * len(counts)
    row = 0
    for i, c in enumerate(counts.tolist()):
        if c:
            out[i] = table[row : row + c]
            row += c
    return out


def _false_directions(uv: np.ndarray, frames: SensorFrames) -> np.ndarray:
    """Unit body-frame directions (S, 3) of false returns at the FOV coordinates ``uv``
    (S, 2) in ``[-1, 1]`` (fractions of ``tan`` of the half-angles)."""
    d = (
        frames.boresight
        + (uv[:, 0] * frames.tan_width)[:, None] * frames.width_axis
        + (uv[:, 1] * frames.tan_height)[:, None] * frames.height_axis
    )
    return d / np.sqrt(np.vecdot(d, d))[:, None]


def corrupt(
    ranges: np.ndarray,
    targets: tuple[np.ndarray, np.ndarray] | None,
    faults: RadarFaults,
    frames: SensorFrames,
    rng: np.random.Generator,
) -> tuple[np.ndarray, list[np.ndarray] | None]:
    """Apply misses, false returns, Gaussian noise and outliers to one scan.

    Parameters
    ----------
    ranges : ndarray, shape (S,)
        True nearest ranges [m] (``inf`` = nothing within range).
    targets : (ndarray (n, 4), ndarray of int (S,)) or None
        True detections ``[range, ux, uy, uz]`` (body frame) of all sensors as one
        table, sensor by sensor and nearest first within a sensor, and the number of
        each sensor's; None when the output level has no targets.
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
    targets : list of ndarray (k_i, 4) or None
        Corrupted detections per sensor, re-sorted nearest first (see
        :func:`split_targets`).

    Notes
    -----
    The draws, in this order, each only when its fault is on: misses ``random(S)``;
    false returns ``random(S)``, ``uniform(0, 1, S)``, ``uniform(-1, 1, (S, 2))``;
    range noise ``normal(0, noise_std, S)``, then of the targets' ranges
    ``normal(0, noise_std, n)``; outliers ``random(S)`` twice; directions (targets)
    ``normal(0, angle_std, (n, 3))``.
    """
    r = np.array(ranges, dtype=float)
    if not (faults.p_miss or faults.p_false or faults.noise_std or faults.p_outlier):
        if targets is None:
            return r, None
        table, counts = targets
        if faults.angle_std > 0.0 and len(table):
            table = table.copy()
            _perturb_directions(table, faults.angle_std, rng)
        return r, split_targets(table, counts)
    s = len(r)
    none = np.empty(0)
    miss_u = rng.random(s) if faults.p_miss > 0.0 else none
    false_u, false_r, false_dirs = none, none, np.empty((0, 3))
    if faults.p_false > 0.0:
        false_u = rng.random(s)
        false_r = rng.uniform(0.0, 1.0, s)
        uv = rng.uniform(-1.0, 1.0, (s, 2))
        if targets is not None:
            false_dirs = _false_directions(uv, frames)
    noise = rng.normal(0.0, faults.noise_std, s) if faults.noise_std > 0.0 else none
    table, counts = targets if targets is not None else (np.empty((0, 4)), np.zeros(s, np.int64))
    table, counts, first = _misses_and_false(
        r,
        table,
        counts,
        miss_u,
        float(faults.p_miss),
        false_u,
        false_r,
        float(faults.p_false),
        float(frames.max_range),
        false_dirs,
        noise,
        targets is not None,
    )
    n = len(table)
    table_noise = rng.normal(0.0, faults.noise_std, n) if faults.noise_std > 0.0 and n else none
    jump_u, sign_u = (rng.random(s), rng.random(s)) if faults.p_outlier > 0.0 else (none, none)
    _noise_and_outliers(
        r,
        table,
        counts,
        first,
        table_noise,
        jump_u,
        sign_u,
        float(faults.p_outlier),
        float(faults.outlier_magnitude),
    )
    if targets is None:
        return r, None
    if faults.angle_std > 0.0 and n:
        # one draw for every sensor's targets, in sensor order (the same numbers as one
        # draw per sensor)
        _perturb_directions(table, faults.angle_std, rng)
    # Nearest first within each sensor (stable), then the reported range follows it.
    _sort_targets(table, counts, first, r, faults.noise_std > 0.0 or faults.p_outlier > 0.0)
    return r, split_targets(table, counts)


@jit
def _misses_and_false(
    r: np.ndarray,
    table: np.ndarray,
    counts: np.ndarray,
    miss_u: np.ndarray,
    p_miss: float,
    false_u: np.ndarray,
    false_r: np.ndarray,
    p_false: float,
    max_range: float,
    false_dirs: np.ndarray,
    noise: np.ndarray,
    with_targets: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Misses, false returns and range noise: ``r`` (S,) in place, and the new targets.

    Parameters
    ----------
    r : ndarray, shape (S,)
        Ranges [m], modified in place.
    table, counts : ndarray, shapes (n, 4) and (S,)
        The targets, sensor by sensor (see :func:`corrupt`).
    miss_u : ndarray, shape (S,) or (0,)
        Uniform draws of the misses (used when ``p_miss > 0``): a sensor whose draw
        is below ``p_miss`` and that sees something reports nothing.
    false_u, false_r : ndarray, shape (S,) or (0,)
        Uniform draws of the false returns (used when ``p_false > 0``): a sensor
        whose ``false_u`` is below ``p_false`` also sees something at
        ``max_range (1 - false_r)`` [m], in the direction ``false_dirs`` (S, 3).
    noise : ndarray, shape (S,) or (0,)
        Range noise [m] added to the finite ranges (clipped at 0), if not empty.
    with_targets : bool
        Put the false returns into the targets (else the targets stay empty).

    Returns
    -------
    table : ndarray, shape (n', 4)
        Each sensor's kept targets, then its false return.
    counts, first : ndarray of int, shape (S,)
        Rows of each sensor and the first of them.
    """
    s = len(r)
    keep = np.ones(s, dtype=np.bool_)
    spurious = np.zeros(s, dtype=np.bool_)
    fr = np.zeros(s)
    for i in range(s):
        x = r[i]
        if p_miss > 0.0 and miss_u[i] < p_miss and math.isfinite(x):
            x = math.inf
            keep[i] = False
        if p_false > 0.0 and false_u[i] < p_false:
            fr[i] = max_range * (1.0 - false_r[i])
            spurious[i] = with_targets
            x = min(x, fr[i])
        if len(noise) and math.isfinite(x):
            y = x + noise[i]
            x = y if y >= 0.0 else 0.0
        r[i] = x
    new_counts = np.zeros(s, dtype=np.int64)
    first = np.zeros(s, dtype=np.int64)
    n = 0
    for i in range(s):
        first[i] = n
        new_counts[i] = (counts[i] if keep[i] else 0) + (1 if spurious[i] else 0)
        n += new_counts[i]
    out = np.empty((n, 4))
    src = 0
    for i in range(s):
        row = first[i]
        if keep[i]:
            out[row : row + counts[i]] = table[src : src + counts[i]]
            row += counts[i]
        src += counts[i]
        if spurious[i]:
            out[row, 0] = fr[i]
            out[row, 1:] = false_dirs[i]
    return out, new_counts, first


@jit
def _noise_and_outliers(
    r: np.ndarray,
    table: np.ndarray,
    counts: np.ndarray,
    first: np.ndarray,
    table_noise: np.ndarray,
    jump_u: np.ndarray,
    sign_u: np.ndarray,
    p_outlier: float,
    magnitude: float,
) -> None:
    """Noise of the targets' ranges and outliers, in place.

    ``table_noise`` (n,) or (0,) [m] is added to ``table[:, 0]`` (clipped at 0). With
    ``p_outlier > 0`` a sensor whose ``jump_u`` is below it and whose range ``r`` is
    finite jumps by ``magnitude`` [m] (nearer when its ``sign_u < 0.5``, clipped at 0),
    and so does its first target (rows ``first``, ``counts`` per sensor).
    """
    for j in range(len(table_noise)):
        y = table[j, 0] + table_noise[j]
        table[j, 0] = y if y >= 0.0 else 0.0
    if p_outlier > 0.0:
        for i in range(len(r)):
            if jump_u[i] < p_outlier and math.isfinite(r[i]):
                sign = -1.0 if sign_u[i] < 0.5 else 1.0
                y = r[i] + sign * magnitude
                r[i] = y if y >= 0.0 else 0.0
                if counts[i]:
                    table[first[i], 0] = r[i]


@jit
def _sort_targets(
    table: np.ndarray, counts: np.ndarray, first: np.ndarray, r: np.ndarray, update: bool
) -> None:
    """Sort each sensor's rows of ``table`` nearest first (stable), in place; with
    ``update`` a finite range ``r`` of a sensor with targets becomes its nearest one's."""
    for i in range(len(counts)):
        a, c = first[i], counts[i]
        for j in range(a + 1, a + c):
            r0, r1, r2, r3 = table[j, 0], table[j, 1], table[j, 2], table[j, 3]
            m = j
            while m > a and table[m - 1, 0] > r0:
                table[m] = table[m - 1]
                m -= 1
            table[m, 0], table[m, 1], table[m, 2], table[m, 3] = r0, r1, r2, r3
        if update and c and math.isfinite(r[i]):
            r[i] = table[a, 0]
