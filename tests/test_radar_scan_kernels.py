"""The compiled steps of a radar scan reproduce their numpy formulations bit for bit.

The targets table (each sensor's nearest rows, their body-frame directions) and the
fault models (misses, false returns, noise, outliers, direction noise) are compiled
kernels; here they are compared with the straightforward numpy code they replace: the
same values to the last bit, and the same random numbers drawn from the generator.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from safefly.radar import RadarArray, RadarConfig, RadarFaults
from safefly.radar.array import _nearest_rows
from safefly.radar.faults import (
    EMPTY_TARGETS,
    SensorFrames,
    _perturb_directions,
    corrupt,
    split_targets,
)
from safefly.world import Box, Cylinder, Segment, Tank, World

WORLD = World(
    Tank((12.0, 12.0, 6.0)),
    (
        Cylinder((4.0, 5.0), 0.4, (0.0, 6.0)),
        Segment((2.0, 2.0, 1.0), (9.0, 3.0, 4.0), 0.05),
        Box((6.0, 7.0, 0.0), (8.0, 8.0, 2.5)),
        Cylinder((7.0, 3.0), 0.2, (1.0, 3.0)),
    ),
)


def _poses(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for _ in range(n):
        p = rng.uniform((1.0, 1.0, 0.5), (11.0, 11.0, 5.5))
        q = rng.normal(size=4)
        w, x, y, z = q / np.linalg.norm(q)
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        out.append((p, rot))
    return out


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal shapes and bytes (the sign of zero and nan included)."""
    return a.shape == b.shape and a.tobytes() == b.tobytes()


# ------------------------------------------------------------ numpy formulations


def _numpy_perturb(u: np.ndarray, std: float, rng: np.random.Generator) -> np.ndarray:
    """Unit vectors ``u`` (k, 3) turned by the tangent part of a ``normal(0, std)`` draw."""
    noise = rng.normal(0.0, std, size=u.shape)
    noise -= np.einsum("kc,kc->k", noise, u)[:, None] * u
    n = np.linalg.norm(noise, axis=1, keepdims=True)
    unit = np.where(n > 0, noise / np.where(n > 0, n, 1.0), 0.0)
    out = u + np.tan(n) * unit
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _numpy_targets(
    dist: np.ndarray, points: np.ndarray, rot: np.ndarray, boresight: np.ndarray, k: int
) -> list[np.ndarray]:
    """Per sensor up to ``k`` detections ``[range, u_body]`` by a stable argsort."""
    k = min(k, len(dist))
    n_s = dist.shape[1]
    order = np.argsort(dist, axis=0, kind="stable")[:k]
    cols = np.arange(n_s)
    table = np.empty((n_s, k, 4))
    table[:, :, 0] = dist[order, cols].T
    pts = points[order, cols] @ rot
    norm = np.sqrt((pts * pts).sum(axis=2))[..., None]
    tiny = norm <= 1e-12
    table[:, :, 1:] = np.where(tiny, boresight[None], pts / np.where(tiny, 1.0, norm)).transpose(
        1, 0, 2
    )
    counts = np.isfinite(table[:, :, 0]).sum(axis=1).tolist()
    return [table[i, :c].copy() for i, c in enumerate(counts)]


def _numpy_corrupt(
    ranges: np.ndarray,
    targets: list[np.ndarray] | None,
    faults: RadarFaults,
    frames: SensorFrames,
    rng: np.random.Generator,
) -> tuple[np.ndarray, list[np.ndarray] | None]:
    """:func:`~safefly.radar.faults.corrupt` written sensor by sensor in numpy."""
    r = np.array(ranges, dtype=float)
    if targets is None:
        tg = None
    elif not (faults.p_miss or faults.p_false or faults.noise_std or faults.p_outlier):
        tg = list(targets)
        counts = [len(t) for t in tg]
        if faults.angle_std > 0.0 and sum(counts):
            table = np.concatenate([t for t in tg if len(t)])
            table[:, 1:] = _numpy_perturb(table[:, 1:], faults.angle_std, rng)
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
        fr = frames.max_range * (1.0 - rng.uniform(0.0, 1.0, s))
        uv = rng.uniform(-1.0, 1.0, (s, 2))
        r = np.where(spurious, np.minimum(r, fr), r)
        if tg is not None:
            for i in np.flatnonzero(spurious):
                d = (
                    frames.boresight[i]
                    + uv[i, 0] * frames.tan_width[i] * frames.width_axis[i]
                    + uv[i, 1] * frames.tan_height[i] * frames.height_axis[i]
                )
                tg[i] = np.vstack([tg[i], np.concatenate([[fr[i]], d / np.linalg.norm(d)])])
    if faults.noise_std > 0.0:
        noise = rng.normal(0.0, faults.noise_std, s)
        r = np.where(np.isfinite(r), np.maximum(r + noise, 0.0), r)
    if tg is None:
        if faults.p_outlier > 0.0:
            jump = (rng.random(s) < faults.p_outlier) & np.isfinite(r)
            sign = np.where(rng.random(s) < 0.5, -1.0, 1.0)
            r = np.where(jump, np.maximum(r + sign * faults.outlier_magnitude, 0.0), r)
        return r, None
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
        table[:, 1:] = _numpy_perturb(table[:, 1:], faults.angle_std, rng)
    sensor = np.repeat(np.arange(s), counts)
    table = table[np.lexsort((table[:, 0], sensor))]
    out = [EMPTY_TARGETS] * s
    for i in np.flatnonzero(counts).tolist():
        out[i] = table[first[i] : first[i] + counts[i]]
    if (faults.noise_std > 0.0 or faults.p_outlier > 0.0) and len(table):
        has = np.array(counts) > 0
        r = np.where(has & np.isfinite(r), table[np.minimum(first, len(table) - 1), 0], r)
    return r, out


# ------------------------------------------------------------------------- tests


def test_nearest_rows_are_a_stable_argsort() -> None:
    """Ties (the sign of zero included) and inf rows as a stable argsort orders them."""
    rng = np.random.default_rng(3)
    for _ in range(300):
        n, s = int(rng.integers(1, 12)), int(rng.integers(1, 9))
        dist = rng.uniform(0.0, 5.0, (n, s))
        tie = rng.random((n, s)) < 0.5
        dist[tie] = rng.choice([0.0, -0.0, 1.0, 2.5, np.inf], size=int(tie.sum()))
        points = rng.normal(size=(n, s, 3))
        k = int(rng.integers(1, n + 1))
        near, near_points = _nearest_rows(dist, points, k)
        order = np.argsort(dist, axis=0, kind="stable")[:k]
        cols = np.arange(s)
        assert _same(near, dist[order, cols])
        assert _same(near_points, points[order, cols])


@pytest.mark.parametrize("k", [1, 3, 5])
def test_targets_table_equals_the_numpy_formulation(k: int) -> None:
    radar = RadarArray(
        RadarConfig(mode="targets", max_targets=k, up_down=True), RadarFaults(), WORLD
    )
    boresight = radar._frames.boresight
    for p, rot in _poses(np.random.default_rng(k), 60):
        dist, points = radar.true_hits(p, rot)
        ranges, targets = radar.true_targets(p, rot, prune=False)
        assert _same(ranges, dist.min(axis=0))
        ref = _numpy_targets(dist, points, rot, boresight, k)
        assert len(targets) == len(ref)
        for a, b in zip(targets, ref, strict=True):
            assert _same(a, b)


FAULTS = [
    {"noise_std": 0.03, "p_false": 0.3},
    {"p_miss": 0.3, "noise_std": 0.02},
    {"p_outlier": 0.3, "outlier_magnitude": 0.7},
    {"angle_std": 0.05},
    {"p_false": 0.5, "angle_std": 0.02, "p_outlier": 0.2},
    {"noise_std": 0.05, "p_miss": 0.2, "p_false": 0.2, "p_outlier": 0.1, "angle_std": 0.01},
    {},
]


@pytest.mark.parametrize("mode", ["targets", "range"])
@pytest.mark.parametrize("fault", FAULTS)
def test_corrupt_draws_and_returns_what_the_numpy_formulation_does(fault: dict, mode: str) -> None:
    """Same outputs to the last bit and the generator left in the same state."""
    faults = dataclasses.replace(RadarFaults(), **fault)
    radar = RadarArray(RadarConfig(mode=mode, max_targets=3, up_down=True), faults, WORLD)
    rng, ref_rng = np.random.default_rng(7), np.random.default_rng(7)
    for p, rot in _poses(np.random.default_rng(11), 80):
        if mode == "targets":
            ranges, table, counts = radar._target_table(p, rot, prune=True)
            given: tuple | None = (table, counts)
            ref_given: list | None = split_targets(table, counts)
        else:
            ranges, given, ref_given = radar.true_hits(p, rot)[0].min(axis=0), None, None
        r, tg = corrupt(ranges, given, faults, radar._frames, rng)
        ref_r, ref_tg = _numpy_corrupt(ranges, ref_given, faults, radar._frames, ref_rng)
        assert _same(r, ref_r)
        assert (tg is None) == (ref_tg is None)
        if tg is not None and ref_tg is not None:
            assert len(tg) == len(ref_tg)
            for a, b in zip(tg, ref_tg, strict=True):
                assert _same(a, b)
        assert rng.bit_generator.state == ref_rng.bit_generator.state


def test_direction_noise_equals_the_numpy_formulation() -> None:
    """Turned directions to the last bit, and the same draws from the generator."""
    rng = np.random.default_rng(5)
    for _ in range(400):
        k = int(rng.integers(1, 30))
        u = rng.normal(size=(k, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        u[rng.random(k) < 0.2] = (0.0, 0.0, -1.0)  # boresight-aligned rows, signed zeros
        table = np.column_stack([rng.uniform(0.1, 5.0, k), u])
        std = float(rng.choice([1e-3, 0.02, 0.3, 2.0]))
        seed = int(rng.integers(1 << 30))
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        ref = table.copy()
        ref[:, 1:] = _numpy_perturb(ref[:, 1:], std, b)
        _perturb_directions(table, std, a)
        assert _same(table, ref)
        assert a.bit_generator.state == b.bit_generator.state
