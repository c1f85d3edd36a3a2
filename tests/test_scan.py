"""The RadarScan constructors: defaults, derived fields, and bad input named."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from safefly import RadarScan, SafetyFilter
from safefly.constraints import check_scan
from safefly.errors import InputError
from safefly.radar import RadarConfig, sensor_specs
from safefly.radar.scan import default_sensors
from safefly.state import rotation_zxy


def test_from_ranges_defaults_to_the_default_array_fresh_and_healthy() -> None:
    scan = RadarScan.from_ranges([2.0, math.inf, math.inf, math.inf, math.inf, math.inf])
    assert scan.mode == "range" and scan.sensors is default_sensors()
    assert [s.name for s in scan.sensors] == [s.name for s in sensor_specs(RadarConfig())]
    assert scan.detected.tolist() == [True] + [False] * 5
    assert scan.t == 0.0 and scan.stamps.tolist() == [0.0] * 6 and scan.healthy.all()
    np.testing.assert_array_equal(scan.rotation, np.eye(3))
    assert scan.targets == ()
    assert not check_scan(scan).fault.any()
    for field in ("rotation", "detected", "ranges", "stamps", "healthy"):
        assert not getattr(scan, field).flags.writeable, field


def test_from_ranges_by_name_with_up_and_down() -> None:
    scan = RadarScan.from_ranges({"s1": 2.0, "down": 1.5}, t=3.0)
    assert [s.name for s in scan.sensors] == ["s1", "s2", "s3", "s4", "s5", "s6", "up", "down"]
    assert scan.ranges.tolist() == [2.0] + [math.inf] * 6 + [1.5]
    assert scan.detected.tolist() == [True] + [False] * 6 + [True]
    assert scan.stamps.tolist() == [3.0] * 8
    assert RadarScan.from_ranges(np.full(8, np.inf)).sensors is default_sensors(up_down=True)


def test_from_ranges_takes_the_array_time_rotation_stamps_and_health() -> None:
    R = rotation_zxy(np.array([0.1, -0.2, 1.0]))
    scan = RadarScan.from_ranges(
        {"s2": 1.8}, RadarConfig(n_sectors=8), t=2.0, rotation=R, stamps={"s3": 1.0},
        healthy={"s4": False},
    )  # fmt: skip
    assert scan.n == 8 and scan.sensors[7].name == "s8"
    np.testing.assert_array_equal(scan.rotation, R)
    assert scan.stamps.tolist() == [2.0, 2.0, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0]
    assert scan.healthy.tolist() == [True, True, True, False, True, True, True, True]
    chk = check_scan(scan, stale_timeout=0.25)
    assert chk.reasons[2] == "stale" and chk.reasons[3] == "dead"
    specs = default_sensors()
    assert RadarScan.from_ranges([1.0] * 6, specs, stamps=0.5, t=0.5).sensors is specs


def test_sensor_content_is_kept_for_the_filter_to_judge() -> None:
    scan = RadarScan.from_ranges({"s1": math.nan, "s2": -0.5})
    assert scan.detected.tolist()[:2] == [False, True]
    res = SafetyFilter().filter(np.array([1.0, 0.0, 0.0]), scan)
    assert res.fault_reasons[:2] == ("bad range", "bad range")
    assert np.isfinite(res.velocity).all() and res.velocity[0] <= 1e-4


def test_from_boolean() -> None:
    scan = RadarScan.from_boolean({"s1": True})
    assert scan.mode == "boolean" and np.isnan(scan.ranges).all()
    assert scan.detected.tolist() == [True] + [False] * 5
    assert RadarScan.from_boolean([1, 0, 0, 0, 0, 0]).detected.tolist() == scan.detected.tolist()
    res = SafetyFilter().filter(np.array([1.0, 0.0, 0.0]), scan)
    assert res.velocity[0] <= 1e-4


def test_from_targets_derives_the_nearest_range() -> None:
    scan = RadarScan.from_targets({"s1": [[2.5, 1.0, 0.0, 0.0], [2.0, 1.0, 0.1, 0.0]]})
    assert scan.mode == "targets" and len(scan.targets) == 6
    assert scan.ranges.tolist() == [2.0] + [math.inf] * 5
    assert scan.detected.tolist() == [True] + [False] * 5
    assert scan.targets[0].shape == (2, 4) and scan.targets[1].shape == (0, 4)
    assert RadarScan.from_targets({"s2": [3.0, 0.5, 0.8, 0.0]}).targets[1].shape == (1, 4)
    given = RadarScan.from_targets(scan.targets, ranges={"s1": 1.5, "s3": 4.0})
    assert given.ranges.tolist() == [1.5, math.inf, 4.0, math.inf, math.inf, math.inf]
    res = SafetyFilter().filter(np.array([2.0, 0.0, 0.0]), scan)
    assert "target:s1" in res.active and res.velocity[0] < 2.0


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: RadarScan.from_ranges([1.0, 2.0]), "ranges"),
        (lambda: RadarScan.from_ranges(np.ones(7), default_sensors()), "ranges"),
        (lambda: RadarScan.from_ranges({"s9": 1.0}), "ranges"),
        (lambda: RadarScan.from_ranges(["near"] * 6), "ranges"),
        (lambda: RadarScan.from_ranges({}, t=math.nan), "t"),
        (lambda: RadarScan.from_ranges({}, stamp=0.0), "unknown scan field"),
        (lambda: RadarScan.from_ranges({}, t="now"), "t"),
        (lambda: RadarScan.from_ranges({}, rotation=2.0 * np.eye(3)), "rotation"),
        (lambda: RadarScan.from_ranges({}, rotation=np.eye(2)), "rotation"),
        (lambda: RadarScan.from_ranges({}, stamps=[0.0, 0.0]), "stamps"),
        (lambda: RadarScan.from_ranges({}, healthy=[True] * 5), "healthy"),
        (lambda: RadarScan.from_ranges({}, healthy={"s1": "yes"}), "healthy"),
        (lambda: RadarScan.from_ranges({}, sensors=["s1"]), "sensors"),
        (lambda: RadarScan.from_ranges({}, sensors=()), "sensors"),
        (lambda: RadarScan.from_boolean({"s1": 0.5}), "detected"),
        (lambda: RadarScan.from_boolean([True] * 3), "detected"),
        (lambda: RadarScan.from_targets({"s1": [[1.0, 2.0]]}), "targets of sensor 's1'"),
        (lambda: RadarScan.from_targets([np.zeros((0, 4))] * 5, default_sensors()), "targets"),
        (lambda: RadarScan.from_targets({"x": []}), "targets"),
        (lambda: RadarScan.from_targets({"s1": [[2.0, 1, 0, 0]]}, ranges={"s1": 3.0}), "ranges"),
    ],
)
def test_bad_input_raises_input_error_naming_the_field(build, field: str) -> None:
    with pytest.raises(InputError, match=field.replace("(", r"\(")):
        build()


def _with_targets(targets: list) -> RadarScan:
    """A targets scan of the default six sectors holding ``targets`` as given (the
    constructor's own checks bypassed: what a driver could hand the filter)."""
    good = np.array([[2.0, 1.0, 0.0, 0.0]])
    scan = RadarScan.from_targets([good] * 6, ranges=[2.0] * 6)
    return dataclasses.replace(scan, targets=tuple(targets))


@pytest.mark.parametrize(
    ("bad", "row"),
    [
        ("nan", [math.nan, 1.0, 0.0, 0.0]),
        ("inf", [2.0, math.inf, 0.0, 0.0]),
        ("negative range", [-1.0, 1.0, 0.0, 0.0]),
        ("zero direction", [2.0, 0.0, 0.0, 0.0]),
    ],
)
def test_a_bad_target_marks_only_its_sensor(bad, row) -> None:
    good = np.array([[2.0, 1.0, 0.0, 0.0]])
    scan = _with_targets([good, np.array([row]), np.zeros((0, 4)), good, good, good])
    assert check_scan(scan).reasons == ("", "bad target", "", "", "", ""), bad
    assert not check_scan(_with_targets([good] * 6)).fault.any()
    listed = _with_targets([good, [row], [], good, good, good])  # lists, not arrays
    assert check_scan(listed).reasons == ("", "bad target", "", "", "", ""), bad


def test_targets_of_the_wrong_shape_are_a_programmer_error() -> None:
    good = np.array([[2.0, 1.0, 0.0, 0.0]])
    with pytest.raises(InputError, match="s2"):
        check_scan(_with_targets([good, np.ones((1, 3))] + [good] * 4))


def test_targets_just_above_the_direction_limit_are_judged_per_sensor() -> None:
    """The compiled look over all targets passes only directions clearly above the
    per-sensor limit (squared length 1e-18); between the two, and for float32 or listed
    targets, each sensor is judged on its own, with the same verdicts."""
    good = np.array([[2.0, 1.0, 0.0, 0.0]])
    short = np.array([[2.0, 1.1e-9, 0.0, 0.0]])  # squared length 1.21e-18: not bad
    shorter = np.array([[2.0, 0.9e-9, 0.0, 0.0]])  # 0.81e-18: bad
    assert not check_scan(_with_targets([good, short] + [good] * 4)).fault.any()
    assert check_scan(_with_targets([good, shorter] + [good] * 4)).reasons[1] == "bad target"
    single = good.astype(np.float32)
    assert not check_scan(_with_targets([single] + [good] * 5)).fault.any()
    huge = np.array([[2.0, 1e300, 0.0, 0.0]])  # finite: not bad, though past the quick look
    assert not check_scan(_with_targets([huge] + [good] * 5)).fault.any()


@pytest.mark.parametrize(("err", "ok"), [(0.0, True), (0.7e-6, True), (1.5e-6, False)])
def test_check_rotation_accepts_exactly_the_tolerance_of_rtr(err: float, ok: bool) -> None:
    """An orthonormality error just inside or outside ROTATION_TOL (past the Python-float
    quick look, so numpy's product judges it) is accepted or refused as numpy finds it."""
    from safefly.radar.scan import ROTATION_TOL, check_rotation

    R = rotation_zxy(np.array([0.3, -0.2, 1.1]))
    R[:, 0] *= 1.0 + err / 2.0  # |RᵀR − I| ≈ err, det ≈ 1 + err / 2
    assert (float(np.abs(R.T @ R - np.eye(3)).max()) <= ROTATION_TOL) == ok
    if ok:
        assert check_rotation(R) is R
    else:
        with pytest.raises(InputError, match="orthonormal"):
            check_rotation(R)
    bad = R.copy()
    bad[1, 2] = math.nan
    with pytest.raises(InputError, match="orthonormal"):
        check_rotation(bad)
