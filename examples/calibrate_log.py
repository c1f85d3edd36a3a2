"""Calibrate the filter from flight logs: the real PX4 sample log and a synthetic one.

Run from the repository root::

    python examples/calibrate_log.py [--plot out/calibration.png]

Fits the PX4 log's vertical velocity response, then writes a synthetic ArduPilot DataFlash
log of a known vehicle (delay 0.15 s, tau 0.3 s, acceleration limit 2.5 m/s²) and shows the
fit recovering it; prints the ``[filter]`` values for each.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from safefly.calibrate import calibrate, report
from safefly.calibrate.synthetic import synthetic_axis, write_dataflash

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", help="write the PX4 fit's figure here")
    args = parser.parse_args()
    px4 = calibrate(ROOT / "tests" / "data" / "px4" / "sample_px4_events.ulg")
    print(report(px4))
    if args.plot:
        from safefly.calibrate.plot import plot_calibration

        print(f"plot written to {plot_calibration(px4.data, px4.fits, args.plot)}")
    with tempfile.TemporaryDirectory() as tmp:
        axes = {k: synthetic_axis(k, 0.15, 0.3, 2.5, step=2.0, seed=i) for i, k in enumerate("xy")}
        log = write_dataflash(Path(tmp) / "known.bin", axes)
        result = calibrate(log, axes=("x", "y"))
    print("\nsynthetic vehicle: delay 0.150 s, tau 0.300 s, accel limit 2.50 m/s²")
    print(report(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
