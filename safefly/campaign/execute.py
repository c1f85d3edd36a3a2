"""Fly campaign flights: in this process, on a local process pool, or on Dask distributed.

Work is cut into chunks of a few flights; a chunk generates its flights from
``(spec, index)`` and flies them with one low-level stack. A flight's result depends only
on ``(spec, index)``, so every executor and every chunking gives the same table (apart
from the wall-clock columns of :data:`safefly.campaign.results.TIMING_COLUMNS`).

Worker processes import safefly like the parent: set ``PYTHONPATH`` before starting them
when safefly is not installed where they look. Each worker is one core's work: the pool
starts its workers with one thread for numpy's BLAS and OpenMP (:data:`WORKER_THREADS`,
what Dask's nanny also sets for its workers), unless the caller's environment sets
those variables itself.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

import numpy as np

from safefly.campaign.closest import closest_approach
from safefly.campaign.generate import Flight, body_radius, generate_scenario
from safefly.campaign.spec import CampaignSpec
from safefly.errors import CampaignError, SafeflyError


@dataclass(frozen=True)
class FlightResult:
    """What one flight leaves behind.

    Attributes
    ----------
    index : int
        Flight number.
    row : tuple of (str, value)
        One row of the results table (scenario parameters, every metric, ``failed``,
        ``error``, timings).
    toml : str
        The flight's scenario file.
    metrics_json : str
        The metrics dict of :func:`safefly.sim.metrics` as JSON ("" after an error).
    """

    index: int
    row: tuple[tuple[str, Any], ...]
    toml: str
    metrics_json: str

    @property
    def failed(self) -> bool:
        """Collided, below ``d_safe − fail_tolerance``, or raised an error."""
        return bool(dict(self.row)["failed"])


def flatten_metrics(m: dict[str, Any]) -> dict[str, Any]:
    """The metrics dict as flat table columns (``filter_us`` -> ``filter_us_p50``, ``_p99``)."""
    out: dict[str, Any] = {}
    for k, v in m.items():
        if k in ("duration", "d_safe", "algorithm"):
            continue  # already parameters of the flight
        if isinstance(v, dict):
            out.update({f"{k}_{kk}": vv for kk, vv in v.items()})
        elif k == "filter_us":
            out.update({f"{k}_p50": None, f"{k}_p99": None})
        else:
            out[k] = v
    return out


def is_failure(m: dict[str, Any], spec: CampaignSpec) -> bool:
    """Collided, or min clearance below ``d_safe − fail_tolerance`` [m]."""
    clear = m.get("min_clearance")
    if m.get("collided") or clear is None or not math.isfinite(clear):
        return True
    return bool(clear < spec.d_safe - spec.fail_tolerance)


def fly(
    flight: Flight, spec: CampaignSpec, stacks: dict[str, Any], scenario: Any = None
) -> FlightResult:
    """Fly one flight and measure it (errors become a failed row, never an exception).

    Parameters
    ----------
    flight : Flight
        The flight.
    spec : CampaignSpec
        Its campaign (for the failure rule).
    stacks : dict
        Low-level stacks by preset name, reused across flights; filled on demand.
    scenario : Scenario, optional
        ``flight.scenario()`` when the caller has it already.
    """
    from safefly.scenarios.run import simulate
    from safefly.sim.metrics import metrics

    t0 = time.perf_counter()
    row: dict[str, Any] = dict(flight.params)
    try:
        if scenario is None:
            scenario = flight.scenario()
        if scenario.quad not in stacks:
            from safefly.control.stack import LowLevelStack
            from safefly.model.params import QuadParams

            stacks[scenario.quad] = LowLevelStack(params=QuadParams.preset(scenario.quad))
        log = simulate(scenario, stack=stacks[scenario.quad])
        m = metrics(log, scenario)
        status = np.asarray(log.status)[log.tick_rows()]
        row.update(flatten_metrics(m))
        row["fallback_ticks"] = int(np.char.startswith(status.astype(str), "fallback").sum())
        closest = closest_approach(log, scenario)
        row["closest_elevation_deg"] = closest.elevation_deg
        row["closest_in_view"] = closest.in_view
        seen = closest.seen_range
        row["closest_seen"] = None if math.isnan(seen) else math.isfinite(seen)
        row["closest_seen_range"] = seen if math.isfinite(seen) else None
        row["failed"] = is_failure(m, spec)
        row["error"] = ""
        text = json.dumps(m, sort_keys=True)
    except (SafeflyError, ValueError, ArithmeticError, RuntimeError) as exc:
        row.update({"failed": True, "error": f"{type(exc).__name__}: {exc}"})
        text = ""
    row["wall_s"] = time.perf_counter() - t0
    return FlightResult(flight.index, tuple(row.items()), flight.toml, text)


def run_chunk(spec: CampaignSpec, indices: Sequence[int]) -> list[FlightResult]:
    """Generate and fly flights ``indices`` of ``spec`` (the unit of work of every executor)."""
    radius = body_radius(spec)
    stacks: dict[str, Any] = {}
    results = []
    for i in indices:
        flight, scenario = generate_scenario(spec, int(i), radius)
        results.append(fly(flight, spec, stacks, scenario))
    return results


def chunks(indices: Sequence[int], size: int) -> list[list[int]]:
    """``indices`` cut into consecutive lists of at most ``size``."""
    if size < 1:
        raise CampaignError(f"--chunk: expected a positive number of flights, got {size}")
    items = list(indices)
    return [items[i : i + size] for i in range(0, len(items), size)]


#: Thread-pool sizes of a pool worker's numerical libraries. Every call in a flight works
#: on a few dozen numbers, and with a BLAS thread per core in every worker the threads of
#: two workers on two cores wait on each other.
WORKER_THREADS = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextlib.contextmanager
def _worker_environment() -> Iterator[None]:
    """:data:`WORKER_THREADS` in ``os.environ`` (where unset) while workers are started."""
    added = [k for k in WORKER_THREADS if k not in os.environ]
    os.environ.update({k: WORKER_THREADS[k] for k in added})
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def _ignore_sigint() -> None:
    """Pool initializer: Ctrl-C is handled by the parent, which then stops the pool."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _serial(spec: CampaignSpec, work: list[list[int]]) -> Iterator[list[FlightResult]]:
    for part in work:
        yield run_chunk(spec, part)


def _pool(spec: CampaignSpec, work: list[list[int]], jobs: int) -> Iterator[list[FlightResult]]:
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_ignore_sigint)
    pending: set[Future] = set()
    queue = list(reversed(work))
    try:
        with _worker_environment():  # the first submissions start every worker
            while queue and len(pending) < 2 * jobs:
                pending.add(pool.submit(run_chunk, spec, queue.pop()))
        while queue or pending:
            while queue and len(pending) < 2 * jobs:  # keep the queue short: Ctrl-C is quick
                pending.add(pool.submit(run_chunk, spec, queue.pop()))
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                yield f.result()
    finally:
        for f in pending:
            f.cancel()
        pool.shutdown(wait=True, cancel_futures=True)


def _dask(
    spec: CampaignSpec, work: list[list[int]], jobs: int, scheduler: str | None
) -> Iterator[list[FlightResult]]:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as exc:
        raise CampaignError(
            f"Dask is not installed ({exc}); pip install 'safefly[campaign]'"
        ) from None
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=10)
        except (OSError, TimeoutError, ValueError) as exc:
            raise CampaignError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
    futures = [
        client.submit(run_chunk, spec, part, pure=False, key=f"safefly-chunk-{part[0]}")
        for part in work
    ]
    try:
        for f in as_completed(futures):
            yield f.result()
    finally:
        client.cancel(futures)
        client.close()
        if cluster is not None:
            cluster.close()


def execute(
    spec: CampaignSpec,
    indices: Sequence[int],
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    dask: bool = False,
    chunk: int = 4,
    on_result: Callable[[FlightResult], None] | None = None,
) -> list[FlightResult]:
    """Fly flights ``indices`` of ``spec`` and return their results (in completion order).

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    indices : sequence of int
        Flights to fly.
    jobs : int
        Worker processes (pool or LocalCluster workers); 1 without Dask = this process.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); implies Dask.
    dask : bool
        Use Dask: the scheduler at ``scheduler``, else a ``LocalCluster`` of ``jobs`` workers.
    chunk : int
        Flights per unit of work.
    on_result : callable, optional
        Called with each :class:`FlightResult` as soon as its chunk is done (the caller
        saves it there, so a Ctrl-C keeps everything finished so far).

    Raises
    ------
    CampaignError
        Bad ``jobs``/``chunk``, Dask missing or the scheduler unreachable.
    KeyboardInterrupt
        Ctrl-C: the workers are stopped; results delivered so far are kept by ``on_result``.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise CampaignError(f"--jobs: expected a positive number of workers, got {jobs!r}")
    work = chunks(indices, chunk)
    if scheduler is not None or dask:
        stream = _dask(spec, work, jobs, scheduler)
    elif jobs == 1:
        stream = _serial(spec, work)
    else:
        stream = _pool(spec, work, jobs)
    out: list[FlightResult] = []
    for results in stream:
        for r in results:
            out.append(r)
            if on_result is not None:
                on_result(r)
    return out
