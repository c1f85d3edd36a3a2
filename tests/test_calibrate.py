"""safefly calibrate: response fits on synthetic, simulated and real PX4 logs; filter values."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from safefly.calibrate import calibrate, fit_response, recommend
from safefly.calibrate.pipeline import report
from safefly.calibrate.recommend import approach_overshoot, stop_distance
from safefly.calibrate.synthetic import synthetic_axis, write_dataflash
from safefly.cli import main
from safefly.scenarios import load_scenario, simulate
from safefly.sim.metrics import metrics

pytest.importorskip("pymavlink")
pytest.importorskip("pyulog")

PX4_LOG = Path(__file__).parent / "data" / "px4" / "sample_px4_events.ulg"
TRUTH = {  # axis: delay [s], tau [s], accel [m/s²], step size [m/s]
    "x": (0.12, 0.25, 2.0, 2.0),  # steps need 8 m/s²: limited at 2
    "y": (0.08, 0.30, 20.0, 1.0),  # needs ≤ 3.3 m/s²: the limit is never reached
    "z": (0.30, 0.50, 4.0, 3.0),  # needs 6 m/s²: limited at 4
}


@pytest.fixture(scope="module")
def synthetic_bin(tmp_path_factory) -> Path:
    axes = {
        k: synthetic_axis(k, d, t, a, step=s, seed=11 + i)
        for i, (k, (d, t, a, s)) in enumerate(TRUTH.items())
    }
    return write_dataflash(tmp_path_factory.mktemp("cal") / "synthetic.bin", axes)


@pytest.fixture(scope="module")
def synthetic_result(synthetic_bin) -> dict:
    return calibrate(synthetic_bin)


def test_synthetic_dataflash_log_recovers_known_parameters_within_10_percent(synthetic_result):
    result = synthetic_result
    assert set(result.fits) == {"x", "y", "z"}
    for axis, (delay, tau, accel, _) in TRUTH.items():
        f = result.fits[axis]
        assert f.delay == pytest.approx(delay, rel=0.10), axis
        assert f.tau == pytest.approx(tau, rel=0.10), axis
        if axis == "y":
            assert f.accel is None  # never reached in this log
        else:
            assert f.accel == pytest.approx(accel, rel=0.10), axis
        assert f.rmse < 0.03  # the noise is 0.02 m/s
    rec = result.recommendation
    assert rec.axis == "z" and rec.a_basis == "limit" and rec.a_brake == pytest.approx(2.0, 0.1)


def test_recommended_values_cover_the_fitted_vehicle(synthetic_result):
    fits = list(synthetic_result.fits.values())
    rec = recommend(fits)
    slow = max(fits, key=lambda f: f.lag)
    for v in np.arange(0.2, 3.01, 0.4):
        d = stop_distance(slow, rec.a_brake, float(v), 20.0)
        assert v * rec.t_delay + v * v / (2 * rec.a_brake) >= d
    for v in (1.0, 2.0, 3.0):
        assert approach_overshoot(slow, rec.a_brake, rec.a_brake, rec.t_delay, v, 20.0) <= 0.01
    # and the check can fail: a much shorter delay rings past the margin
    assert approach_overshoot(slow, rec.a_brake, rec.a_brake, 0.2, 3.0, 20.0) > 0.01


def test_px4_log_prints_vertical_fit_and_filter_values(tmp_path, capsys):
    out = tmp_path / "cal.json"
    png = tmp_path / "cal.png"
    assert main(["calibrate", str(PX4_LOG), "--json", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "[filter]" in text and "a_brake = " in text and "t_delay = " in text
    data = json.loads(out.read_text())
    z = data["fits"]["z"]
    assert set(data["skipped"]) == {"x", "y"}  # hovering: no horizontal set-point to fit
    assert 0.0 <= z["delay"] <= 0.3 and 0.02 <= z["tau"] <= 0.5
    assert z["rmse"] < 0.25 and z["n"] > 50
    # 0.2 m/s of climb rate per 0.1 s at least: the take-off and the descent
    assert z["accel_seen"] > 1.0
    vals = data["filter"]
    assert 0.5 < vals["a_brake"] <= z["accel_seen"] and 0.1 < vals["t_delay"] < 1.5
    lag = data["filter_lag"]  # the lag-compensated law: a shorter delay plus the lag term
    assert lag["a_brake"] == vals["a_brake"] and 0.0 < lag["t_delay"] <= vals["t_delay"]
    assert 0.0 <= lag["t_lag"] < 1.0 and f"t_lag = {lag['t_lag']:.2f}" in text
    assert png.stat().st_size > 10_000


def test_own_simulated_log(tmp_path):
    """The simulator's vehicle: a ≈ 0.3 s lag; the values land near the measured defaults."""
    path = simulate("filter-wall").save(tmp_path / "wall.npz")
    result = calibrate(path)
    y = result.fits["y"]
    assert 0.2 <= y.lag <= 0.4 and y.rmse < 0.05
    assert "x" in result.skipped and "z" in result.skipped
    rec = result.recommendation
    assert 2.5 <= rec.a_brake <= 3.2
    assert 0.6 <= rec.t_delay <= 1.0  # the stack's own approach check: 0.70 s; default 1.0
    # the lag-compensated law from the same log: the stops' delay and a lag term, which
    # stop full stick at the valve within 2 mm of d_safe (docs/filter.md)
    lag = rec.as_lag_values()
    assert 0.3 <= lag["t_delay"] <= 0.45 and 0.1 <= lag["t_lag"] <= 0.2
    assert f"t_lag = {lag['t_lag']:.2f}" in report(result)
    for name in ("filter-wall", "filter-valve", "filter-wire"):
        sc = load_scenario(name)
        log = simulate(dataclasses.replace(sc, filter={**sc.filter, **lag}))
        assert metrics(log, sc)["min_clearance"] >= 1.0 - 0.002
        near = np.flatnonzero(np.asarray(log.clearance) < 1.05)[0]
        base = simulate(sc)
        assert log.t[near] <= base.t[np.flatnonzero(np.asarray(base.clearance) < 1.05)[0]] - 1.2


def test_fit_refuses_a_flat_setpoint():
    a = synthetic_axis("x", 0.1, 0.2, 5.0, step=0.0, duration=5.0)
    with pytest.raises(Exception, match="hardly moves"):
        fit_response(a)


@pytest.mark.parametrize("name", ["missing.ulg", "log.txt"])
def test_cli_errors_are_one_line(tmp_path, capsys, name):
    p = tmp_path / name
    if name.endswith(".txt"):
        p.write_text("x")
    assert main(["calibrate", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("safefly: error: ")


def test_corrupt_ulog_is_an_error(tmp_path, capsys):
    p = tmp_path / "bad.ulg"
    p.write_bytes(b"\x00" * 100)
    assert main(["calibrate", str(p)]) == 2
    assert capsys.readouterr().err.startswith("safefly: error: ")


def test_dataflash_text_log(tmp_path):
    """ArduPilot's text DataFlash format (``.log``) reads like the binary one."""
    a = synthetic_axis("z", 0.2, 0.4, 3.0, step=2.0, duration=15.0, seed=5)
    lines = [
        "FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns",
        "FMT, 202, 19, PSCD, Qff, TimeUS,TVD,VD",
    ]
    rows = zip(a.t, a.setpoint(a.t), a.v, strict=True)
    lines += [f"PSCD, {round(t * 1e6)}, {-u:.6f}, {-v:.6f}" for t, u, v in rows]
    path = tmp_path / "flight.log"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    fit = calibrate(path, axes=("z",)).fits["z"]
    assert fit.delay == pytest.approx(0.2, rel=0.10) and fit.tau == pytest.approx(0.4, rel=0.10)
