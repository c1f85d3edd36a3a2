"""End to end across processes: ``safefly sitl`` + ``safefly bridge`` over localhost UDP.

Real pymavlink bytes on real sockets (127.0.0.1 only); distances are the simulator's true
ones. Each flight is bounded in time (``--duration``, process timeouts).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymavlink")

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
POSE_TIMEOUT = 0.5
TICK = 0.05

SCENARIO = """
name = "udp-wall"
duration = 7.0
[tank]
size = [20.0, 20.0, 20.0]
[drone]
start = [10.0, {y0}, 10.0]
yaw = 90.0
[radar]
mode = "range"
up_down = true
[filter]
d_safe = 1.0
[pilot]
commands = [ {{ t = 0.0, v = [0.0, 3.0, 0.0] }} ]
"""


@pytest.fixture(scope="module", autouse=True)
def compiled_caches() -> None:
    """Fly the scenario in this process first, so that the two processes load the
    compiled kernels and the low-level stack from their caches instead of compiling them
    mid-flight (on a fresh checkout that takes long enough for the bridge's pose timeout
    to fire, or its shutdown to be killed)."""
    import tomllib

    from safefly import SafetyFilter
    from safefly.scenarios import simulate
    from safefly.scenarios.loader import parse_scenario

    # the whole push at the wall: every kernel the flight below needs runs once here, and
    # every kernel the bridge's own warm-up runs (all radar modes) is in the cache too
    simulate(parse_scenario(tomllib.loads(SCENARIO.format(y0=14.0)), "warm-up"), duration=6.0)
    SafetyFilter().warm_up()


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def fly(tmp_path: Path, y0: float, duration: float, *sitl_args: str) -> tuple[dict, dict, list]:
    """Run bridge + sitl; return the sitl summary, its per-tick arrays, the bridge's log."""
    scen = tmp_path / "wall.toml"
    scen.write_text(SCENARIO.format(y0=y0), encoding="utf-8")
    port = free_udp_port()
    status = tmp_path / "bridge.jsonl"
    bridge = subprocess.Popen(
        [sys.executable, "-m", "safefly.cli", "bridge", "--connect", f"udpin:127.0.0.1:{port}",
         "--duration", "60", "--pose-timeout", str(POSE_TIMEOUT), "--status-log", str(status)],
        env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        sitl = subprocess.run(
            [sys.executable, "-m", "safefly.cli", "sitl", str(scen), "--connect",
             f"udpout:127.0.0.1:{port}", "--duration", str(duration), "--wait", "30",
             "--json", str(tmp_path / "sitl.json"), "--log", str(tmp_path / "sitl.npz"),
             *sitl_args],
            env=ENV, capture_output=True, text=True, timeout=90,
        )  # fmt: skip
    finally:
        bridge.send_signal(signal.SIGINT)
        try:
            _, err = bridge.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            bridge.kill()
            _, err = bridge.communicate()
    assert sitl.returncode == 0, sitl.stderr
    assert bridge.returncode == 0, err
    summary = json.loads((tmp_path / "sitl.json").read_text())
    arrays = dict(np.load(tmp_path / "sitl.npz"))
    lines = [json.loads(s) for s in status.read_text().splitlines()]
    return summary, arrays, lines


def test_full_stick_at_a_wall_stops_at_d_safe(tmp_path: Path):
    summary, arr, log = fly(tmp_path, 14.0, 6.0)
    d_safe = summary["d_safe"]
    assert not summary["collided"]
    assert summary["min_clearance"] >= d_safe - 0.05
    assert abs(summary["final_clearance"] - d_safe) <= 0.05
    assert summary["final_speed"] < 0.05
    assert summary["max_speed"] > 2.0  # it did fly at the wall, fast
    assert summary["holding_ticks"] == 0  # set-points never timed out
    # the true distance: wall at y = 20, body radius 0.3
    assert 20.0 - arr["position"][-1, 1] - 0.3 == pytest.approx(
        summary["final_clearance"], abs=1e-6
    )
    assert any(line["status"] == "constrained" for line in log)


def test_link_loss_mid_flight_stops(tmp_path: Path):
    drop = 1.5
    summary, arr, log = fly(tmp_path, 4.0, 4.0, "--drop-link-at", str(drop))
    t, sp = arr["t"], np.linalg.norm(arr["setpoint"], axis=1)
    speed = np.linalg.norm(arr["velocity"], axis=1)
    assert speed[t <= drop].max() > 1.5  # flying when the link dropped
    # the first zero set-point flown after the drop comes within pose_timeout (+ two ticks
    # of phase between the two processes' clocks)
    after = t > drop
    first_zero = t[after][sp[after] == 0.0][0]
    assert first_zero - drop <= POSE_TIMEOUT + 2 * TICK + TICK
    assert np.all(sp[t >= first_zero] == 0.0)  # never a command from stale data after it
    # the vehicle is at rest (< 0.05 m/s) within 1.5 s of that stop command
    assert np.all(speed[t >= first_zero + 1.5] < 0.05)
    texts = [s for _, s in summary["statustext"]]
    assert "safefly: stop, no_pose" in texts
    assert any(line["status"] == "no_pose" for line in log)


@pytest.mark.slow
def test_range_messages_lost_mid_flight_stop(tmp_path: Path):
    """Pose keeps coming, the ranges stop: the bridge stops for no_scan (scan timeout 0.5 s)."""
    drop = 1.5
    summary, arr, log = fly(tmp_path, 4.0, 4.5, "--drop-scans-at", str(drop))
    assert any(line["status"] == "no_scan" for line in log)
    t, sp = arr["t"], np.linalg.norm(arr["setpoint"], axis=1)
    speed = np.linalg.norm(arr["velocity"], axis=1)
    after = t > drop
    first_zero = t[after][sp[after] == 0.0][0]
    assert first_zero - drop <= 0.5 + 3 * TICK
    assert np.all(sp[t >= first_zero] == 0.0)
    assert np.all(speed[t >= first_zero + 1.5] < 0.05)
    assert "safefly: stop, no_scan" in [s for _, s in summary["statustext"]]
