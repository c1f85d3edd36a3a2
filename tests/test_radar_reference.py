"""The radar simulation and the free-space memory keep their recorded outputs.

``tests/data/radar_reference.npz`` holds per-primitive ranges and points, targets
tables, noisy scans of every mode and free-space bounds of a ten-obstacle world at
120 poses, written by ``tests/data/make_radar_reference.py``. Faster geometry must
reproduce them to 1e-9 m.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"
TOL = 1e-9


@pytest.fixture(scope="module")
def recorded() -> dict[str, np.ndarray]:
    with np.load(DATA / "radar_reference.npz") as f:
        return {k: f[k] for k in f.files}


@pytest.fixture(scope="module")
def current() -> dict[str, np.ndarray]:
    spec = importlib.util.spec_from_file_location(
        "make_radar_reference", DATA / "make_radar_reference.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.record()


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    if a.dtype == bool or b.dtype == bool:
        return bool(np.array_equal(a, b))
    fin = np.isfinite(a)
    return bool(
        np.array_equal(fin, np.isfinite(b))
        and np.array_equal(np.isnan(a), np.isnan(b))
        and np.array_equal(a[~fin & ~np.isnan(a)], b[~fin & ~np.isnan(b)])
        and np.allclose(a[fin], b[fin], rtol=0.0, atol=TOL)
    )


def test_recorded_keys(recorded, current):
    assert sorted(recorded) == sorted(current)


@pytest.mark.parametrize(
    "key",
    [
        f"{tag}_{what}"
        for tag in ("ring", "ud")
        for what in (
            "hits",
            "targets",
            "boolean_detected",
            "range_ranges",
            "range_detected",
            "targets_ranges",
            "targets_tables",
            "memory_bounds",
        )
    ],
)
def test_same_outputs(recorded, current, key):
    assert _same(current[key], recorded[key]), key


@pytest.mark.parametrize("tag", ["ring", "ud"])
def test_same_points_where_hit(recorded, current, tag):
    """Nearest points agree wherever the range is finite."""
    hit = np.isfinite(recorded[f"{tag}_hits"])
    assert np.array_equal(hit, np.isfinite(current[f"{tag}_hits"]))
    diff = np.abs(current[f"{tag}_points"][hit] - recorded[f"{tag}_points"][hit])
    assert diff.max() <= TOL
