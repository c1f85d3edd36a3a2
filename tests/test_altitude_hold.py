"""Stick pilots who ask for no climb get no climb: the level-2 altitude hold.

Closed-loop flights (casadi quadrotor + PD cascade + reference filter, exact radar,
:class:`~safefly.filter.controller.SafetyController`) and unit tests of
:class:`~safefly.tasks.altitude.AltitudeLatch` and the ``[filter] hold_*`` options.

Measured with ``python -c`` on ``simulate(load_scenario(name))``, max ``|z − z0|`` before
→ after the hold: valve-push 0.325 → 0.001 m, filter-wall 0.472 → 0.001 m,
filter-valve 0.329 → 0.001 m, filter-wire 0.332 → 0.001 m, filter-slide 0.034 → 0.001 m,
filter-corner 0.039 → 0.001 m; stop positions unchanged (valve-push rests at y = 9.700 m,
clearance 1.000 m, both).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from safefly.controller import Command, Observation, PilotInput
from safefly.errors import ConfigError, InputError
from safefly.filter import FilterConfig
from safefly.filter.controller import SafetyController, SafetyDiagnostics
from safefly.radar import RadarArray
from safefly.scenarios import load_scenario, simulate
from safefly.sim.log import FlightLog
from safefly.sim.pilots import StickSpec
from safefly.state import VehicleState, rotation_zxy
from safefly.tasks.altitude import AltitudeLatch

D_SAFE = 1.0
TOL = 0.05
"""Allowed dip below d_safe and allowed altitude change without radar noise [m]."""


class Recording(SafetyController):
    """SafetyController that keeps every tick's time and diagnostics."""

    def __init__(self, scenario: Any) -> None:
        super().__init__(scenario)
        self.ticks: list[tuple[float, SafetyDiagnostics]] = []

    def update(self, obs: Observation) -> Command:
        cmd = super().update(obs)
        assert isinstance(cmd.diagnostics, SafetyDiagnostics)
        self.ticks.append((obs.t, cmd.diagnostics))
        return cmd


def _with(sc: Any, **filter_keys: Any) -> Any:
    return dataclasses.replace(sc, filter={**dict(sc.filter), **filter_keys})


def _fly(sc: Any) -> tuple[FlightLog, Recording]:
    ctrl = Recording(sc)
    return simulate(sc, controller=ctrl), ctrl


def _at(log: FlightLog, t: float) -> int:
    return int(np.searchsorted(log.t, t - 1e-9))


def _stick(sc: Any, times: list[float], vels: list[list[float]], duration: float) -> Any:
    spec = StickSpec(np.array(times), np.array(vels, dtype=float))
    return dataclasses.replace(sc, pilot=spec, duration=duration)


@pytest.fixture(scope="module")
def valve_push() -> tuple[Any, FlightLog, Recording]:
    sc = load_scenario("valve-push")
    log, ctrl = _fly(sc)
    return sc, log, ctrl


def test_valve_push_stops_at_d_safe_without_climbing(valve_push) -> None:
    """Before: rests at clearance 1.000 m but 0.325 m higher. After: 1.000 m, 0.001 m."""
    _sc, log, _ctrl = valve_push
    z0 = log.position[0, 2]
    assert log.clearance.min() >= D_SAFE - TOL
    k = _at(log, 9.9)
    assert log.clearance[k] <= D_SAFE + 0.3  # not far short
    assert np.linalg.norm(log.velocity[k]) < 0.1
    assert log.velocity[:, 1].max() > 2.5  # it did push at full stick
    assert np.abs(log.position[:, 2] - z0).max() <= TOL


def test_valve_push_at_rest_holds_position_and_altitude(valve_push) -> None:
    """Stick at rest (t = 10–12 s) after the stop: no drift in any axis (< 1 cm)."""
    _sc, log, ctrl = valve_push
    rest = slice(_at(log, 10.0), len(log.t))
    drift = np.abs(log.position[rest] - log.position[rest][0]).max()
    assert drift < 0.01
    z_held = [i.hold_z for t, i in ctrl.ticks if t >= 10.0]
    assert np.allclose(z_held, log.position[0, 2], atol=1e-6)  # the start altitude


def test_hold_off_restores_the_old_climb() -> None:
    """``hold_altitude = false``: the pitched forward cone lifts the drone ≈ 0.21 m again."""
    sc = _with(load_scenario("valve-push"), hold_altitude=False)
    log, ctrl = _fly(sc)
    climb = log.position[:, 2].max() - log.position[0, 2]
    assert 0.15 < climb < 0.27  # measured 0.207 m
    assert log.clearance.min() >= D_SAFE - TOL
    assert all(math.isnan(i.hold_z) for _, i in ctrl.ticks)
    assert not any(i.hold_soft_dropped for _, i in ctrl.ticks)


def test_roof_pipe_full_stick_up_still_climbs_and_stops_below() -> None:
    """Pilot climbs at 3 m/s into a pipe under the roof: no hold while climbing."""
    sc = load_scenario("filter-roof-pipe")
    log, ctrl = _fly(sc)
    assert log.velocity[:, 2].max() > 2.5
    assert log.clearance.min() >= D_SAFE - TOL
    assert log.clearance[-1] <= D_SAFE + 0.3
    assert abs(log.velocity[-1, 2]) < 0.05
    assert all(math.isnan(i.hold_z) for _, i in ctrl.ticks)


def test_vertical_stick_climb_release_descend_release() -> None:
    """Climb 2 m/s (0–3 s), release, descend 2 m/s (6–8 s), release (to 11 s).

    After each release the drone stops where the release leaves it (the latch waits
    until the climb rate has decayed) and holds it. Measured: it coasts 0.449 m after the
    climb (1.41 m/s at release, the pipe limits it) and 0.904 m after the descent
    (2.00 m/s), then comes back by 6 mm / 5 mm; without the hold it coasts 0.693 m /
    1.511 m (zero command under the reachable-velocity rows), no come-back.
    """
    sc = _stick(load_scenario("filter-roof-pipe"), [0.0, 3.0, 6.0, 8.0],
                [[0, 0, 2.0], [0, 0, 0], [0, 0, -2.0], [0, 0, 0]], 11.0)  # fmt: skip
    log, ctrl = _fly(sc)
    z = log.position[:, 2]
    assert log.velocity[: _at(log, 3.0), 2].max() > 1.5  # climbed as commanded
    after_climb = z[_at(log, 3.0) : _at(log, 6.0)]
    assert after_climb.max() - z[_at(log, 6.0) - 1] <= TOL  # no bounce back down
    assert abs(z[_at(log, 6.0) - 1] - z[_at(log, 5.0)]) < 0.01  # held
    assert z[_at(log, 6.0) - 1] > z[0] + 4.0
    after_descent = z[_at(log, 8.0) :]
    assert log.velocity[_at(log, 6.0) : _at(log, 8.0), 2].min() < -1.5
    assert z[-1] - after_descent.min() <= TOL  # no bounce back up
    assert abs(z[-1] - z[_at(log, 10.0)]) < 0.01
    assert z[-1] < z[_at(log, 6.0) - 1] - 2.0
    assert log.clearance.min() >= D_SAFE - TOL
    held = [i.hold_z for t, i in ctrl.ticks if 5.0 <= t < 6.0]
    assert np.allclose(held, held[0]) and abs(held[0] - z[_at(log, 5.5)]) < 0.01
    assert all(math.isnan(i.hold_z) for t, i in ctrl.ticks if 6.1 <= t < 8.0)


def test_descent_to_the_floor_stops_at_d_safe() -> None:
    """Full stick down from 4 m towards the floor (down-looking sensor)."""
    sc = load_scenario("filter-roof-pipe")
    sc = dataclasses.replace(sc, start=np.array([10.0, 10.0, 4.0]))
    sc = _stick(sc, [0.0, 5.0], [[0, 0, -2.0], [0, 0, 0]], 8.0)
    log, _ctrl = _fly(sc)
    assert log.clearance.min() >= D_SAFE - TOL
    assert log.position[-1, 2] <= D_SAFE + 0.3 + 0.3  # body radius + d_safe + 0.3 m
    assert abs(log.velocity[-1, 2]) < 0.05
    k = _at(log, 5.0)
    assert abs(log.position[-1, 2] - log.position[k, 2]) < TOL  # held after release


def test_hover_with_stick_at_rest_holds_position() -> None:
    sc = _stick(load_scenario("valve-push"), [0.0], [[0.0, 0.0, 0.0]], 3.0)
    log, ctrl = _fly(sc)
    assert np.abs(log.position - log.position[0]).max() < 1e-3
    assert all(abs(i.hold_z - log.position[0, 2]) < 1e-9 for _, i in ctrl.ticks)


def _obs(sc: Any, z: float, v_z: float, pilot: PilotInput) -> Observation:
    """One tick's observation at (10, 10, z), level, with a real scan of ``sc``'s world."""
    p = np.array([10.0, 10.0, z])
    euler = np.zeros(3)
    state = VehicleState(0.0, p, np.array([0.0, 0.0, v_z]), euler, np.zeros(3))
    radar = RadarArray(sc.radar, sc.radar_faults, sc.world)
    scan = radar.scan(0.0, p, rotation_zxy(euler))
    return Observation(0.0, state, scan, pilot, 0.05)


def test_hold_never_overrides_safety_under_the_pipe() -> None:
    """Latched 1 m above the drone, right under the pipe: the hold's climb is blocked."""
    sc = load_scenario("filter-roof-pipe")
    ctrl = SafetyController(sc)
    stick = PilotInput(velocity=np.zeros(3))
    z_stop = 17.0 - 0.15 - D_SAFE - 0.3  # body at d_safe below the pipe
    ctrl.update(_obs(sc, z_stop + 1.0, 0.0, stick))  # latch 1 m higher
    cmd = ctrl.update(_obs(sc, z_stop, 0.0, stick))
    assert cmd.diagnostics.hold_z == pytest.approx(z_stop + 1.0)
    assert cmd.target[2] <= 1e-4  # the hold wanted +1 m/s
    free = ctrl.update(_obs(sc, 10.0, 0.0, stick))  # far below: the hold climbs
    assert free.target[2] == pytest.approx(1.0, abs=1e-3)  # saturated at hold_rate


def test_no_hold_for_wall_follow_goal_or_without_task_slots() -> None:
    sc = load_scenario("valve-push")
    ctrl = SafetyController(sc)
    goal = PilotInput(goal=np.array([10.0, 10.0, 15.0]))
    assert math.isnan(ctrl.update(_obs(sc, 10.0, 0.0, goal)).diagnostics.hold_z)
    wall = PilotInput(velocity=np.array([1.0, 0.0, 0.0]), wall_side="right", wall_distance=2.0)
    assert math.isnan(ctrl.update(_obs(sc, 10.0, 0.0, wall)).diagnostics.hold_z)
    stick = PilotInput(velocity=np.array([1.0, 0.0, 0.0]))
    assert ctrl.update(_obs(sc, 10.0, 0.0, stick)).diagnostics.hold_z == pytest.approx(10.0)
    no_slots = SafetyController(_with(sc, max_tasks=0))
    assert math.isnan(no_slots.update(_obs(sc, 10.0, 0.0, stick)).diagnostics.hold_z)


def _state(z: float, v_z: float) -> VehicleState:
    zero = np.zeros(3)
    return VehicleState(0.0, np.array([0.0, 0.0, z]), np.array([0.0, 0.0, v_z]), zero, zero)


def test_altitude_latch_phases() -> None:
    latch = AltitudeLatch(deadband=0.05, gain=2.0, rate=1.0)
    assert latch.row(0.5, _state(3.0, 0.4)) is None  # pilot climbs: nothing held
    assert latch.z is None
    settle = latch.row(0.0, _state(3.2, 0.4))  # released, still climbing
    assert settle is not None and settle.target == 0.0
    assert np.array_equal(settle.J, [0.0, 0.0, 1.0]) and latch.z is None
    hold = latch.row(0.04, _state(3.3, 0.03))  # inside the deadband: latch here
    assert latch.z == 3.3 and hold is not None and hold.target == pytest.approx(0.0)
    assert latch.row(0.0, _state(3.1, 0.0)).target == pytest.approx(0.4)  # 2·0.2
    assert latch.row(0.0, _state(1.0, 0.0)).target == pytest.approx(1.0)  # saturated
    assert latch.row(0.0, _state(5.0, 0.0)).target == pytest.approx(-1.0)
    assert latch.row(-0.2, _state(5.0, 0.0)) is None and latch.z is None  # stick again
    latch.row(0.0, _state(4.0, 0.0))
    latch.reset()
    assert latch.z is None


def test_altitude_latch_bad_input() -> None:
    with pytest.raises(ConfigError, match="deadband"):
        AltitudeLatch(deadband=-0.1)
    with pytest.raises(ConfigError, match="gain"):
        AltitudeLatch(deadband=0.1, gain=0.0)
    with pytest.raises(InputError, match="finite"):
        AltitudeLatch(0.05).row(math.nan, _state(1.0, 0.0))
    with pytest.raises(InputError, match="finite"):
        AltitudeLatch(0.05).row(0.0, _state(math.inf, 0.0))


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("hold_altitude", "yes"),
        ("hold_altitude", 1),
        ("hold_deadband", -0.01),
        ("hold_deadband", math.nan),
        ("hold_gain", 0.0),
        ("hold_gain", True),
        ("hold_rate", -1.0),
        ("hold_rate", "fast"),
    ],
)
def test_bad_hold_options_name_the_key(key: str, value: Any) -> None:
    with pytest.raises(ConfigError, match=f"filter.{key}"):
        FilterConfig.from_mapping({key: value})
    with pytest.raises(ConfigError, match=key):
        SafetyController(_with(load_scenario("valve-push"), **{key: value}))


def test_hold_defaults() -> None:
    cfg = FilterConfig()
    assert cfg.hold_altitude is True
    assert (cfg.hold_deadband, cfg.hold_gain, cfg.hold_rate) == (0.05, 1.0, 1.0)
    assert FilterConfig.from_mapping({"hold_altitude": False}).hold_altitude is False
