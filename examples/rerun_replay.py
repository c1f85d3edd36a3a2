"""A 3D replay of the 7a wall demonstration for rerun's viewer.

Run from the repository root::

    python examples/rerun_replay.py [--out out/wall.rrd]
    rerun out/wall.rrd            # opens the viewer (rerun-sdk installs the `rerun` command)

Flies ``filter-wall`` with its radar scans recorded, writes the ``.rrd`` and lists the
entities read back from the file.
"""

from __future__ import annotations

import argparse
import sys

from safefly.replay.cli import export, run_recorded


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/wall.rrd")
    args = parser.parse_args()
    scenario, log, m, scans = run_recorded("filter-wall", None, None)
    path = export(args.out, scenario, log, scans)
    print(f"{path}: min clearance {m['min_clearance']:.3f} m over {log.duration:.1f} s")
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    for name, n in sorted(rows.items()):
        print(f"  {name:<28} {n} rows")
    return 0


if __name__ == "__main__":
    sys.exit(main())
