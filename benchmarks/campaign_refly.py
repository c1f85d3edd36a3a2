"""Re-fly some flights of a finished campaign on the current code and compare.

After a change to the filter or the simulator, the flights a campaign already flew are
the regression set: this script selects rows of a campaign's table with a pandas query,
flies the same flights (``generate_flight(spec, i)`` of the campaign's stored spec) on the
code it runs with, and prints before/after: failures, worst clearance, how many flights
changed their minimum clearance (by more than 1e-9 m), how many differ at all in any
metric that does not depend on the machine (``FLOWN_METRICS``, compared exactly: a change
meant to keep every flight bit for bit shows 0 here), and every flight whose pass/fail
changed.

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

#: The metrics of a flight that do not depend on the machine (no timings).
FLOWN_METRICS = (
    "collided",
    "min_clearance",
    "d_safe_violation",
    "time_to_goal",
    "path_length",
    "mean_intervention",
    "wall_distance_rms",
    "fallback_ticks",
    "closest_elevation_deg",
    "closest_in_view",
    "closest_seen",
    "closest_seen_range",
    "failed",
)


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
    # json reads the stored floats exactly (pandas' own JSON parser rounds the last digit)
    table = (
        pd.DataFrame([json.loads(line) for line in rows.read_text("utf-8").splitlines()])
        if rows.is_file()
        else load_table(args.dir)
    )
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
    flown = [c for c in FLOWN_METRICS if c in before and c in after]
    differ = _differing(before[flown], after[flown])
    print(
        f"  {len(differ)} of {len(indices)} flights differ in any flown metric ("
        + ", ".join(flown)
        + ") as stored"
        + (f": {differ[:20]}" if differ else "")
    )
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


def _differing(before: pd.DataFrame, after: pd.DataFrame) -> list[int]:
    """Flights whose values differ exactly (a float stored in ``rows.jsonl`` is the
    shortest repr of the flown one, so it reads back equal; a missing metric is NaN or
    None on either side)."""
    out = []
    for i in after.index:
        b = [_plain(v) for v in before.loc[i].tolist()]
        a = [_plain(v) for v in after.loc[i].tolist()]
        if a != b:
            out.append(int(i))
    return out


def _plain(v: object) -> object:
    """A value as a Python float (bools and ints too), None when missing."""
    if v is None or v is pd.NA:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return v
    return None if f != f else f


if __name__ == "__main__":
    main()
