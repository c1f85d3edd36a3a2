"""Tests of the PD cascade and the one-call-per-tick low-level stack."""

from __future__ import annotations

import numpy as np
import pytest

from safefly.control import AttitudeGains, Gains, LowLevelStack, PositionGains, Rates, TickResult
from safefly.control.compile import find_compiler
from safefly.errors import ConfigError, InputError
from safefly.model import QuadParams, hover_trim, linearize

GOAL = np.array([2.0, 18.0, 18.0])


@pytest.fixture(scope="module")
def stack() -> LowLevelStack:
    return LowLevelStack(compile=False)


def _zoh_spectral_radius(kp: float, kd: float, dt: float) -> float:
    """Attitude axis theta'' = kp (0 - theta) - kd omega sampled with a ZOH every dt."""
    a = np.array([[1.0, dt], [0.0, 1.0]])
    b = np.array([[dt**2 / 2], [dt]])
    return float(np.abs(np.linalg.eigvals(a - b @ np.array([[kp, kd]]))).max())


def test_thesis_attitude_gains_unstable_at_100hz_default_stable() -> None:
    thesis, default = AttitudeGains.thesis(), AttitudeGains()
    assert _zoh_spectral_radius(thesis.kp[0], thesis.kd[0], 0.01) > 2.0
    assert _zoh_spectral_radius(thesis.kp[0], thesis.kd[0], 0.001) < 1.0
    assert _zoh_spectral_radius(default.kp[0], default.kd[0], 0.01) < 0.85


def _run_from_roll(stack: LowLevelStack, roll: float, n: int) -> TickResult:
    x = hover_trim(stack.params, np.array([5.0, 5.0, 5.0])).x
    x[6] = roll
    xr = stack.initial_reference(x)
    for _ in range(n):
        res = stack.tick(x, xr, "position", np.array([5.0, 5.0, 5.0]), 0.0)
        x, xr = res.x, res.xr
    return res


def test_closed_loop_confirms_sampled_stability(stack: LowLevelStack) -> None:
    thesis = Gains(attitude=AttitudeGains.thesis())
    # thesis gains at 100 Hz: a bang-bang limit cycle held only by the rotor limits
    res = _run_from_roll(LowLevelStack(gains=thesis, compile=False), 0.05, 40)
    p = QuadParams.meam620()
    assert np.abs(res.xs[9:12]).max() > 0.5
    assert np.ptp(res.forces, axis=1).max() > 0.9 * (p.f_max - p.f_min)
    # thesis gains at 1 kHz and the default gains at 100 Hz settle
    fast = LowLevelStack(gains=thesis, rates=Rates(attitude_hz=1000), compile=False)
    for settled in (_run_from_roll(fast, 0.05, 40), _run_from_roll(stack, 0.05, 40)):
        assert np.abs(settled.xs[9:12]).max() < 1e-2
        assert np.linalg.norm(settled.x[0:3] - 5.0) < 0.02


def _pd_gain_matrix(params: QuadParams, gains: Gains, psi: float) -> np.ndarray:
    """Linear map from state deviation (12,) to wrench deviation (4,) of the hover PD."""
    kp, kd = gains.position.kp, gains.position.kd
    acc = np.zeros((3, 12))
    acc[:, 0:3] = -np.diag(kp)
    acc[:, 3:6] = -np.diag(kd)
    s, c, g = np.sin(psi), np.cos(psi), params.g
    att_des = np.zeros((3, 12))
    att_des[0] = (s * acc[0] - c * acc[1]) / g
    att_des[1] = (c * acc[0] + s * acc[1]) / g
    err = att_des.copy()
    err[:, 6:9] -= np.eye(3)
    torque_acc = np.diag(gains.attitude.kp) @ err
    torque_acc[:, 9:12] -= np.diag(gains.attitude.kd)
    k = np.zeros((4, 12))
    k[0] = -params.mass * acc[2]
    k[1:4] = -params.inertia @ torque_acc
    return k


@pytest.mark.parametrize("attitude", [AttitudeGains(), AttitudeGains.thesis()])
@pytest.mark.parametrize("name", ["meam620", "inspection"])
def test_linearised_closed_loop_is_hurwitz(attitude: AttitudeGains, name: str) -> None:
    params = QuadParams.preset(name)
    gains = Gains(attitude=attitude)
    trim = hover_trim(params, np.array([2.0, 2.0, 18.0]), yaw=0.6)
    a, b = linearize(params, trim.x, trim.wrench, wrt="wrench")
    assert np.linalg.eigvals(a).real.max() == pytest.approx(0.0, abs=1e-9)
    closed = a - b @ _pd_gain_matrix(params, gains, 0.6)
    assert np.linalg.eigvals(closed).real.max() < -0.1


def test_thesis_y_step(stack: LowLevelStack) -> None:
    """Thesis §5.2: [2,2,18] -> [2,18,18] in 8.65 s, v_y saturated at 3 m/s, no overshoot."""
    x = hover_trim(stack.params, np.array([2.0, 2.0, 18.0])).x
    xr = stack.initial_reference(x)
    ys, vys, others = [], [], []
    for _ in range(240):
        res = stack.tick(x, xr, "position", GOAL, 0.0)
        x, xr = res.x, res.xr
        ys.append(res.xs[1])
        vys.append(res.xs[4])
        others.append(np.abs(res.xs[[0, 2]] - np.array([[2.0], [18.0]])).max())
    y, vy = np.concatenate(ys), np.concatenate(vys)
    t = np.arange(1, y.size + 1) * stack.rates.attitude_dt
    reach = t[np.argmax(np.abs(y - GOAL[1]) < 0.1)]
    assert reach == pytest.approx(8.65, rel=0.15)  # measured 8.40 s
    assert np.all(np.abs(y[t >= reach] - GOAL[1]) < 0.1)
    assert vy.max() == pytest.approx(3.0, abs=0.1)
    assert y.max() - GOAL[1] < 0.1
    assert max(others) < 0.05


def test_velocity_mode_tracks_and_limits_hold(stack: LowLevelStack) -> None:
    x = hover_trim(stack.params, np.array([10.0, 10.0, 10.0])).x
    xr = stack.initial_reference(x)
    tilts, forces = [], []
    for _ in range(80):
        res = stack.tick(x, xr, "velocity", np.array([5.0, -5.0, 0.0]), 0.0)
        x, xr = res.x, res.xr
        tilts.append(np.abs(res.xs[6:8]).max())
        forces.append(res.forces)
    np.testing.assert_allclose(x[3:6], [3.0, -3.0, 0.0], atol=0.05)
    assert max(tilts) <= np.deg2rad(35.0) + 0.02
    f = np.concatenate(forces, axis=1)
    assert f.min() >= stack.params.f_min - 1e-12 and f.max() <= stack.params.f_max + 1e-12


def test_yaw_is_wrap_safe_and_rate_limited(stack: LowLevelStack) -> None:
    x = hover_trim(stack.params, np.array([5.0, 5.0, 5.0]), yaw=np.pi - 0.1).x
    xr = stack.initial_reference(x)
    yaws = [x[8]]
    for _ in range(60):
        res = stack.tick(x, xr, "position", np.array([5.0, 5.0, 5.0]), -np.pi + 0.1)
        x, xr = res.x, res.xr
        yaws.append(x[8])
    # turns the short way (+0.2 rad through pi), not -6.08 rad
    assert x[8] == pytest.approx(np.pi + 0.1, abs=0.01)
    rate = np.abs(np.diff(yaws)).max() / stack.dt
    assert rate <= stack.gains.position.yaw_rate_max + 0.05


def test_hover_form_holds_position() -> None:
    gains = Gains(position=PositionGains(form="hover"))
    hover = LowLevelStack(gains=gains, compile=False)
    x = hover_trim(hover.params, np.array([3.0, 4.0, 5.0])).x
    x[0:3] += [0.3, -0.2, 0.1]
    xr = hover.initial_reference(hover_trim(hover.params, np.array([3.0, 4.0, 5.0])).x)
    for _ in range(200):  # Kp=15, Kd=17 has a slow pole at -0.95 rad/s
        res = hover.tick(x, xr, "position", np.array([3.0, 4.0, 5.0]), 0.0)
        x, xr = res.x, res.xr
    np.testing.assert_allclose(x[0:3], [3.0, 4.0, 5.0], atol=1e-3)


def test_tick_shapes_and_bad_input(stack: LowLevelStack) -> None:
    x = hover_trim(stack.params, np.zeros(3)).x
    res = stack.tick(x, stack.initial_reference(x), "position", np.zeros(3), 0.0)
    assert res.xs.shape == (12, 5) and res.forces.shape == (4, 5)
    np.testing.assert_array_equal(res.xs[:, -1], res.x)
    with pytest.raises(InputError, match="mode"):
        stack.tick(x, res.xr, "hover", np.zeros(3), 0.0)
    with pytest.raises(InputError, match="target"):
        stack.tick(x, res.xr, "position", np.zeros(2), 0.0)
    with pytest.raises(InputError, match="x"):
        stack.tick(np.full(12, np.nan), res.xr, "position", np.zeros(3), 0.0)
    bad_xr = res.xr.copy()
    bad_xr[4] = np.nan
    with pytest.raises(InputError, match="xr must be finite"):
        stack.tick(x, bad_xr, "position", np.zeros(3), 0.0)
    with pytest.raises(InputError, match="target must be finite"):
        stack.tick(x, res.xr, "velocity", np.array([0.0, np.inf, 0.0]), 0.0)
    with pytest.raises(ConfigError):
        Rates(attitude_hz=30.0)
    with pytest.raises(ConfigError):
        Rates(dynamics_dt=0.003)
    with pytest.raises(ConfigError):
        PositionGains(kp=[1.0, -1.0, 1.0])
    with pytest.raises(ConfigError):
        PositionGains(form="fancy")


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
def test_compiled_stack_matches_vm(stack: LowLevelStack) -> None:
    compiled = LowLevelStack(compile=True)
    x = hover_trim(stack.params, np.array([2.0, 2.0, 18.0])).x
    x[6:9] = [0.1, -0.05, 0.3]
    xr = stack.initial_reference(x)
    a = stack.tick(x, xr, "velocity", np.array([1.0, 2.0, -0.5]), 1.0)
    b = compiled.tick(x, xr, "velocity", np.array([1.0, 2.0, -0.5]), 1.0)
    np.testing.assert_allclose(a.xs, b.xs, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.xr, b.xr, rtol=1e-12, atol=1e-12)


def _velocity_step(
    stack: LowLevelStack, v0: np.ndarray, v1: np.ndarray, seconds: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Settle at ``v0`` (velocity mode), then command ``v1``: (t, v (N, 3), tilt, forces)."""
    x = hover_trim(stack.params, np.array([10.0, 10.0, 10.0]), yaw=0.3).x
    xr = stack.initial_reference(x)
    for _ in range(60):
        res = stack.tick(x, xr, "velocity", v0, 0.3)
        x, xr = res.x, res.xr
    vs, tilts, forces = [], [], []
    for _ in range(round(seconds / stack.dt)):
        res = stack.tick(x, xr, "velocity", v1, 0.3)
        x, xr = res.x, res.xr
        vs.append(res.xs[3:6].T)
        tilts.append(np.abs(res.xs[6:8]).max(axis=0))
        forces.append(res.forces)
    v = np.concatenate(vs)
    t = np.arange(1, v.shape[0] + 1) * stack.rates.attitude_dt
    return t, v, np.concatenate(tilts), np.concatenate(forces, axis=1)


@pytest.mark.parametrize("quad", ["meam620", "inspection"])
@pytest.mark.parametrize(
    ("v0", "v1", "rise_max"),
    [
        ((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 0.45),  # measured 0.42 s
        ((0.0, 0.0, 0.0), (0.7, -0.7, 0.0), 0.45),  # diagonal 1 m/s
        ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.60),  # climb (z PD Kd = 10 is slower): 0.53 s
        ((0.0, 3.0, 0.0), (0.0, 0.0, 0.0), 1.10),  # full-speed stop, a_max = 3 m/s²: 1.01 s
    ],
)
def test_velocity_step_fast_no_overshoot_limits_hold(
    quad: str, v0: tuple, v1: tuple, rise_max: float
) -> None:
    """Velocity mode has its own bandwidth: 90 % of a step in < 0.45 s, overshoot < 5 %."""
    stack = _STACKS.setdefault(quad, LowLevelStack(QuadParams.preset(quad), compile=False))
    a, b = np.array(v0), np.array(v1)
    t, v, tilt, forces = _velocity_step(stack, a, b, 2.0)
    step = b - a
    frac = (v - a) @ step / (step @ step)  # progress along the step, 0 -> 1
    rise = t[np.argmax(frac >= 0.9)]
    assert frac.max() >= 0.9 and rise <= rise_max
    assert frac.max() <= 1.05  # no overshoot beyond 5 %
    off = v - a - np.outer(frac, step)  # deviation across the step direction
    assert np.abs(off).max() < 0.05
    np.testing.assert_allclose(v[-1], b, atol=0.02)  # settled
    assert tilt.max() <= np.deg2rad(35.0)
    p = stack.params
    assert forces.min() >= p.f_min - 1e-12 and forces.max() <= p.f_max + 1e-12


_STACKS: dict[str, LowLevelStack] = {}


def test_position_mode_ignores_velocity_tuning() -> None:
    """The velocity-mode fields change nothing in position mode (y-step unchanged)."""
    from safefly.reference import ReferenceConfig

    slow = LowLevelStack(
        reference=ReferenceConfig(velocity_omega0=2.0, velocity_a_max=2.0, velocity_j_max=4.0),
        compile=False,
    )
    fast = LowLevelStack(compile=False)
    ends = []
    for st in (slow, fast):
        x = hover_trim(st.params, np.array([2.0, 2.0, 18.0])).x
        xr = st.initial_reference(x)
        for _ in range(40):
            res = st.tick(x, xr, "position", GOAL, 0.0)
            x, xr = res.x, res.xr
        ends.append(np.concatenate([x, xr]))
    assert ends[1][4] > 1.0  # it is moving along the step
    np.testing.assert_allclose(ends[1], ends[0], rtol=0, atol=1e-12)


def test_compiled_library_key_follows_the_configuration_and_the_graph_sources(tmp_path) -> None:
    """The compiled tick is cached under a key of everything that builds its graph: a new
    tuning, another vehicle or an edited graph module gives another key."""
    from safefly.control.compile import config_key
    from safefly.control.stack import _GRAPH_SOURCES
    from safefly.reference import ReferenceConfig

    def key(reference=None, params=None, sources=_GRAPH_SOURCES):
        reference = ReferenceConfig() if reference is None else reference
        params = QuadParams.meam620() if params is None else params
        return config_key((params, Gains(), reference, Rates()), sources)

    base = key()
    assert key() == base
    assert key(ReferenceConfig(velocity_omega0=9.0)) != base
    assert key(ReferenceConfig(velocity_a_max=2.5)) != base
    assert key(params=QuadParams.preset("inspection")) != base
    inertia = QuadParams.meam620().inertia.copy()
    inertia[0, 0] *= 1.0 + 1e-12  # beyond what an array's repr prints
    assert key(params=QuadParams.meam620().with_(inertia=inertia)) != base
    names = {p.name for p in _GRAPH_SOURCES}
    assert {"stack.py", "laws.py", "dynamics.py", "filter.py", "state.py"} <= names
    edited = tmp_path / "laws.py"
    edited.write_text(_GRAPH_SOURCES[0].read_text() + "\n# edited\n")
    assert key(sources=(edited, *_GRAPH_SOURCES[1:])) != base
