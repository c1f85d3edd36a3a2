"""Re-fly some flights of a finished campaign on the current code and compare.

After a change to the filter or the simulator, the flights a campaign already flew are
the regression set: this script selects rows of a campaign's table with a pandas query,
flies the same flights (``generate_flight(spec, i)`` of the campaign's stored spec) on the
code it runs with, and prints before/after: failures, worst clearance, how many flights
changed, and every flight whose pass/fail changed.

Usage::

    python benchmarks/campaign_refly.py DIR [--where "pilot == 'waypoints'"] [--jobs 2]
        [--csv OUT.csv]

``DIR`` is a ``safefly campaign --out DIR`` directory; without ``--where`` every flight of
its table is flown again.
"""

from __future__ import annotations

import argparse
import json
import time
import tomllib
from pathlib import Path

import pandas as pd

from safefly.campaign.execute import execute
from safefly.campaign.results import load_table
from safefly.campaign.spec import parse_spec


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dir", help="campaign output directory")
    parser.add_argument("--where", help="pandas query on the table, e.g. \"pilot == 'push'\"")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes")
    parser.add_argument("--csv", help="write the re-flown rows (before and after) here")
    args = parser.parse_args()
    meta = json.loads((Path(args.dir) / "campaign.json").read_text("utf-8"))
    spec = parse_spec(tomllib.loads(meta["spec"]), meta["source"])
    rows = Path(args.dir) / "rows.jsonl"  # every finished flight, also of a stopped run
    table = pd.read_json(rows, lines=True) if rows.is_file() else load_table(args.dir)
    before = table.set_index("flight").sort_index()
    if args.where:
        before = before.query(args.where)
    indices = [int(i) for i in before.index]
    print(f"{len(indices)} flights of {args.dir} ({args.where or 'all'}), {args.jobs} worker(s)")
    t0 = time.perf_counter()
    results = execute(spec, indices, jobs=args.jobs)
    wall = time.perf_counter() - t0
    after = pd.DataFrame([dict(r.row) | {"flight": r.index} for r in results])
    after = after.set_index("flight").sort_index()
    b, a = before["min_clearance"].astype(float), after["min_clearance"].astype(float)
    fb, fa = before["failed"].astype(bool), after["failed"].astype(bool)
    changed = int(((a - b).abs() > 1e-9).sum())
    print(f"flown in {wall:.0f} s; {changed} of {len(indices)} flights changed min clearance")
    for name, clr, failed, col in (
        ("before", b, fb, before["collided"]),
        ("after", a, fa, after["collided"]),
    ):
        worst = clr.idxmin()
        print(
            f"  {name:6s}: failures {int(failed.sum())}, collisions "
            f"{int(col.astype(bool).sum())}, worst {clr[worst]:.3f} m (flight {worst})"
        )
    if "closest_seen" in after:
        never = int((fa & (after["closest_seen"] == False)).sum())  # noqa: E712
        print(f"  after : {never} failures with the nearest surface point never in a view")
    for i in fb.index[fb != fa]:
        print(f"  flight {i}: {b[i]:.3f} -> {a[i]:.3f} m ({'fixed' if fb[i] else 'new failure'})")
    if args.csv:
        both = pd.DataFrame({"before": b, "after": a, "failed_before": fb, "failed_after": fa})
        for col in ("path_length", "time_to_goal", "mean_intervention"):
            if col in before and col in after:
                both[f"{col}_before"], both[f"{col}_after"] = before[col], after[col]
        both.to_csv(args.csv)


if __name__ == "__main__":
    main()
