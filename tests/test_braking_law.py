"""The one braking law and the one home of the shared defaults."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from safefly import defaults
from safefly.baselines.pid import PidController
from safefly.braking_law import BrakingLaw, stopping_speed
from safefly.calibrate.braking import BrakingSample, fit_braking
from safefly.errors import ConfigError
from safefly.filter.config import FilterConfig
from safefly.hybrid.global_hqp import GlobalHQPConfig, approach_limit, point_approach_limit

LAW = BrakingLaw(d_safe=1.0, radius=0.3, a_brake=2.5, t_delay=0.15)


def test_speed_is_the_root_of_the_stopping_equation() -> None:
    d = np.array([0.5, 1.3, 1.31, 2.0, 3.0, 5.0])
    v = LAW.speed(d)
    room = np.maximum(d - LAW.standoff, 0.0)
    np.testing.assert_allclose(LAW.distance(v), room, atol=1e-12)
    assert v[0] == 0.0 and v[1] == pytest.approx(0.0, abs=1e-12) and np.all(np.diff(v) >= 0)
    assert LAW.speed(np.inf) == np.inf and math.isnan(LAW.speed(np.nan))
    assert LAW.speed(2.0).shape == () and LAW.speed(d.reshape(2, 3)).shape == (2, 3)
    # no delay: the textbook sqrt(2·a·D)
    assert BrakingLaw(1.0, 0.0, 2.0, 0.0).speed(3.0) == pytest.approx(math.sqrt(8.0))


def test_speed_at_is_speed_for_one_float() -> None:
    for d in (0.0, 1.3, 1.300001, 2.0, 4.7, 1e6, math.inf):
        assert LAW.speed_at(d) == float(LAW.speed(d))
        assert isinstance(LAW.speed_at(d), float)
    assert LAW.speed_at(math.nan) == 0.0  # the per-sensor path blocks a NaN


def test_speeds_at_and_shared() -> None:
    d = [0.5, 1.3, 2.0, math.inf, math.nan]
    assert LAW.speeds_at(d) == [LAW.speed_at(x) for x in d]
    shared = BrakingLaw.shared(1.0, 0.3, 2.5, 0.15)
    assert shared == LAW and shared is BrakingLaw.shared(1.0, 0.3, 2.5, 0.15)
    with pytest.raises(ConfigError, match=r"braking\.a_brake"):
        BrakingLaw.shared(1.0, 0.3, -2.5, 0.15)


def test_stopping_speed_is_the_law() -> None:
    d = np.array([1.0, 2.0, np.inf])
    np.testing.assert_array_equal(stopping_speed(d, 1.0, 0.3, 2.5, 0.15), LAW.speed(d))


def test_covering_is_the_tightest_delay_that_covers_every_stop() -> None:
    v = np.array([0.5, 1.0, 2.0, 3.0])
    need = np.array([0.4, 0.9, 1.5, 2.9])
    law = BrakingLaw.covering(3.0, v, need)
    assert np.all(law.distance(v) >= need - 1e-12)
    assert np.min(law.distance(v) - need) == pytest.approx(0.0, abs=1e-12)
    assert law.d_safe == law.radius == 0.0 and law.a_brake == 3.0
    assert BrakingLaw.covering(3.0, v, need, min_t_delay=5.0).t_delay == 5.0
    assert BrakingLaw.covering(3.0, v, np.zeros(4)).t_delay == 0.0  # never negative


@pytest.mark.parametrize(
    ("field", "value"),
    [("a_brake", 0.0), ("a_brake", math.nan), ("t_delay", -0.1), ("d_safe", -1.0),
     ("radius", math.inf), ("t_delay", True)],
)  # fmt: skip
def test_bad_values_raise_config_error_naming_the_field(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=f"braking.{field}"):
        BrakingLaw(**{field: value})


def test_the_configurations_take_their_defaults_from_one_home() -> None:
    fc = FilterConfig()
    assert (fc.d_safe, fc.radius, fc.a_brake, fc.t_delay, fc.v_max) == (
        defaults.D_SAFE, defaults.RADIUS, defaults.A_BRAKE, defaults.T_DELAY, defaults.V_MAX,
    )  # fmt: skip
    assert BrakingLaw() == BrakingLaw(fc.d_safe, fc.radius, fc.a_brake, fc.t_delay)
    assert fc.braking == BrakingLaw()
    assert FilterConfig(noise_std=0.1).braking.d_safe == pytest.approx(1.3)  # the margin
    g = GlobalHQPConfig()
    assert (g.d_safe, g.radius, g.v_max, g.t_delay) == (fc.d_safe, fc.radius, fc.v_max, fc.t_delay)
    # the global layer's map rows brake more gently than the filter, on purpose; its point
    # rows use the filter's law
    assert g.a_brake == defaults.MAP_A_BRAKE < fc.a_brake
    assert (g.point_a_brake, g.point_t_delay) == (fc.a_brake, fc.t_delay)


def test_the_global_layer_and_the_pid_override_use_the_law() -> None:
    cfg = GlobalHQPConfig()
    c = np.array([0.5, 1.0, 1.7, 3.0, 9.0])
    s = c - cfg.d_safe
    map_law = BrakingLaw(0.0, 0.0, defaults.MAP_A_BRAKE, cfg.t_delay)
    want = np.where(s >= 0, np.minimum(map_law.speed(s), cfg.k_clear * s), approach_limit(c, cfg))
    np.testing.assert_array_equal(approach_limit(c, cfg), want)
    pts = point_approach_limit(c, cfg)
    np.testing.assert_array_equal(pts[s >= 0], BrakingLaw(0.0, 0.0).speed(s[s >= 0]))
    pid = PidController(np.array([20.0, 20.0, 20.0]), 0.3, d_safe=1.0)
    gap = np.array([-1.0, 0.0, 2.0])
    v = pid._stop_speed(gap)
    law = BrakingLaw(0.0, 0.0, defaults.PID_A_BRAKE, defaults.PID_T_LAG)
    np.testing.assert_array_equal(v, law.speed(gap))
    assert v[0] == v[1] == 0.0


def test_the_fit_is_a_covering_law() -> None:
    v = np.linspace(0.2, 3.0, 15)
    samples = [BrakingSample(float(x), float(0.4 * x + x * x / 5.0), 0.0) for x in v]
    fit = fit_braking(samples)
    d = np.array([s.distance for s in samples])
    assert np.all(fit.law.distance(v) >= d * 1.05 + 0.01 - 1e-12)
    np.testing.assert_array_equal(fit.distance(v), fit.law.distance(v))


def test_the_formula_is_written_once() -> None:
    """``sqrt((a·t)² + 2·a·D)`` appears in code only in :mod:`safefly.braking_law`."""
    root = Path(__file__).resolve().parents[1] / "safefly"
    braking_root = re.compile(r"sqrt\((?=.*\b(a_brake|at2?|two_a|a \* t|2\.0 \* a)\b)")
    hits = []
    for path in root.rglob("*.py"):
        for line in path.read_text(encoding="utf-8").splitlines():
            if braking_root.search(line.split("#")[0]):
                hits.append(f"{path.relative_to(root)}: {line.strip()}")
    assert hits == ["braking_law.py: return np.sqrt(at * at + two_a_room) - at"], hits
