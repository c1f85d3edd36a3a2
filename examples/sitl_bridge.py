"""safefly sitl + safefly bridge over localhost UDP: full stick at a wall, stop at d_safe.

Run from the repository root::

    python examples/sitl_bridge.py [--duration 6]

Starts the bridge (listening on a free 127.0.0.1 port) and the simulator behind MAVLink as
two processes, flies 6 s, stops the bridge and prints what the simulator measured.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = """
name = "example-wall"
duration = 6.0
[tank]
size = [20.0, 20.0, 20.0]
[drone]
start = [10.0, 14.0, 10.0]
yaw = 90.0
[radar]
mode = "range"
up_down = true
[filter]
d_safe = 1.0
[pilot]
commands = [ { t = 0.0, v = [0.0, 3.0, 0.0] } ]
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=6.0)
    args = parser.parse_args()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with tempfile.TemporaryDirectory() as tmp:
        scen = Path(tmp) / "wall.toml"
        scen.write_text(SCENARIO, encoding="utf-8")
        out = Path(tmp) / "sitl.json"
        cli = [sys.executable, "-m", "safefly.cli"]
        bridge = subprocess.Popen(
            [*cli, "bridge", "--connect", f"udpin:127.0.0.1:{port}", "--duration", "120"],
            env=env,
        )
        try:
            subprocess.run(
                [*cli, "sitl", str(scen), "--connect", f"udpout:127.0.0.1:{port}",
                 "--duration", str(args.duration), "--json", str(out)],
                env=env, check=True, timeout=120,
            )  # fmt: skip
        finally:
            bridge.send_signal(signal.SIGINT)
            bridge.wait(timeout=15)
        m = json.loads(out.read_text())
    print(
        f"min clearance {m['min_clearance']:.3f} m, final {m['final_clearance']:.3f} m "
        f"(d_safe {m['d_safe']:g} m), final speed {m['final_speed']:.3f} m/s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
