"""``safefly campaign`` and ``safefly fuzz`` (registered on the main parser by :func:`register`).

Exit codes: 0 all flights passed (fuzz: every property held), 1 some flight failed (fuzz:
a counterexample), 2 an error (one line ``safefly: error: ...``), 130 interrupted by
Ctrl-C after saving the results so far.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from safefly.errors import CampaignError

EXIT_FAILURES = 1
EXIT_INTERRUPTED = 130


def _progress(total: int, enabled: bool) -> Any:
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="flight", disable=not enabled, dynamic_ncols=True)


def cmd_campaign(args: argparse.Namespace) -> int:
    """``safefly campaign [SPEC.toml] --flights N --jobs J --out DIR ...``."""
    from safefly.campaign.execute import execute
    from safefly.campaign.generate import probe
    from safefly.campaign.results import ResultStore, format_summary, summarize
    from safefly.campaign.spec import default_spec_text, load_spec

    if args.jobs < 1:
        raise CampaignError(f"--jobs: expected a positive number of workers, got {args.jobs}")
    if args.chunk < 1:
        raise CampaignError(f"--chunk: expected a positive number of flights, got {args.chunk}")
    spec = load_spec(args.spec)
    text = default_spec_text() if args.spec is None else Path(args.spec).read_text("utf-8")
    flights = spec.flights if args.flights is None else args.flights
    if flights < 1:
        raise CampaignError(f"--flights: expected a positive number, got {flights}")
    probe(spec, n=1)
    scheduler = None if args.scheduler in (None, "local") else args.scheduler
    store = ResultStore(args.out, spec, text, resume=args.resume)
    todo = [i for i in range(flights) if i not in store.done()]
    print(
        f"campaign {spec.source} seed {spec.seed}: {flights} flights, {len(todo)} to fly, "
        f"out {args.out}"
    )
    bar = _progress(len(todo), not args.no_progress)
    failed = [sum(1 for r in store.rows.values() if r.get("failed"))]

    def on_result(result: Any) -> None:
        store.add(result, save_flight=args.save_flights)
        failed[0] += int(result.failed)
        if bar is not None:
            bar.set_postfix(failures=failed[0], refresh=False)
            bar.update(1)

    t0 = time.perf_counter()
    interrupted = False
    try:
        execute(
            spec,
            todo,
            jobs=args.jobs,
            scheduler=scheduler,
            dask=args.scheduler is not None,
            chunk=args.chunk,
            on_result=on_result,
        )
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    flown = len(store.rows) - (flights - len(todo))
    path = store.save_table(args.format) if store.rows else None
    df = store.table()
    summary = summarize(df, spec)
    workers = None if scheduler is not None else args.jobs  # a cluster has its own
    print(format_summary(summary, wall, flown, workers))
    if path is not None:
        print(f"results table: {path}")
    if summary.failures:
        print(f"failing flights (scenario + metrics): {store.failures}")
    if args.report and len(df):
        from safefly.campaign.report import write_report

        print(f"report: {write_report(args.report, df, spec, summary)}")
    if interrupted:
        print(
            f"interrupted: {len(store.rows)} of {flights} flights kept in {args.out}; "
            "run the same command with --resume to continue",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    return EXIT_FAILURES if summary.failures else 0


def cmd_fuzz(args: argparse.Namespace) -> int:
    """``safefly fuzz --examples N [--seed S] [--jobs J]``."""
    from safefly.campaign.fuzz import run_fuzz_parallel

    if args.jobs < 1:
        raise CampaignError(f"--jobs: expected a positive number of workers, got {args.jobs}")
    t0 = time.perf_counter()
    reports = run_fuzz_parallel(args.examples, args.seed, args.jobs)
    for r in reports:
        print(r.text())
    runs = sum(r.run for r in reports)
    fails = sum(r.failures for r in reports)
    print(
        f"total: {runs} examples, {fails} property failures, "
        f"{time.perf_counter() - t0:.1f} s wall with {args.jobs} process(es)"
    )
    return EXIT_FAILURES if fails else 0


def register(sub: Any) -> None:
    """Add the ``campaign`` and ``fuzz`` subcommands to the main parser's subparsers."""
    c = sub.add_parser("campaign", help="fly a campaign of seeded random flights")
    c.add_argument(
        "spec", nargs="?", metavar="SPEC.toml", help="campaign spec (default: the built-in one)"
    )
    c.add_argument("--flights", "-n", type=int, metavar="N", help="number of flights")
    c.add_argument("--jobs", "-j", type=int, default=1, metavar="J", help="worker processes")
    c.add_argument("--out", "-o", default="campaign", metavar="DIR", help="output directory")
    c.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="Dask: tcp://host:8786 for a running scheduler, 'local' for a LocalCluster",
    )
    c.add_argument("--report", metavar="DIR", help="write a markdown report with figures")
    c.add_argument("--resume", action="store_true", help="continue the campaign in --out")
    c.add_argument("--chunk", type=int, default=4, metavar="K", help="flights per task")
    c.add_argument("--format", choices=("parquet", "csv"), default="parquet", help="table")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.add_argument("--save-flights", action="store_true", help="write every flight's scenario file")
    c.set_defaults(func=cmd_campaign)
    f = sub.add_parser("fuzz", help="run the safety filter's property test with hypothesis")
    f.add_argument("--examples", "-n", type=int, default=1000, metavar="N", help="examples")
    f.add_argument("--seed", type=int, default=0, help="hypothesis seed")
    f.add_argument("--jobs", "-j", type=int, default=1, metavar="J", help="processes")
    f.set_defaults(func=cmd_fuzz)
