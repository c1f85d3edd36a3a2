"""The example scripts of docs/real-drone.md run (slow: they fly in real time)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}


@pytest.mark.slow
@pytest.mark.parametrize(
    ("script", "expect"),
    [
        ("sitl_bridge.py", "min clearance"),
        ("calibrate_log.py", "synthetic vehicle"),
        ("rerun_replay.py", "/drone/radar/s1"),
    ],
)
def test_example_runs(script: str, expect: str, tmp_path: Path):
    args = [sys.executable, str(ROOT / "examples" / script)]
    if script == "rerun_replay.py":
        args += ["--out", str(tmp_path / "wall.rrd")]
    out = subprocess.run(args, env=ENV, capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert expect in out.stdout
