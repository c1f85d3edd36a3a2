"""The campaign's output directory: rows as they arrive, failing flights, the table, a summary.

Layout of ``--out DIR``:

``campaign.json``
    The spec text, its source and seed; a resume checks it is the same campaign.
``rows.jsonl``
    One JSON line per finished flight, appended as each chunk finishes (what a Ctrl-C
    keeps and ``--resume`` continues from).
``failures/flight-NNNNNN.toml``, ``.json``
    Every failing flight's scenario file and its metrics (``safefly run`` re-flies it).
``flights/flight-NNNNNN.toml``
    With ``--save-flights``: every flight's scenario file.
``results.parquet`` (or ``results.csv``)
    The table, one row per flight, sorted by flight number; ``load_table`` reads it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from safefly.campaign.execute import FlightResult
from safefly.campaign.spec import CampaignSpec
from safefly.errors import CampaignError

TIMING_COLUMNS = ("sim_wall_s", "realtime_factor", "filter_us_p50", "filter_us_p99", "wall_s")
"""Wall-clock columns: they differ from run to run; every other column is reproducible."""

TOLERANCES = (0.0, 0.05, 0.1)
"""Tolerances [m] of the violation counts: flights with clearance < d_safe − tol."""

TABLE_FORMATS = ("parquet", "csv")


def _write(path: Path, text: str) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise CampaignError(f"{path}: cannot write: {exc.strerror}") from None


class ResultStore:
    """The output directory of one campaign (see the module doc).

    Parameters
    ----------
    out : str or Path
        Directory (created if missing).
    spec : CampaignSpec
        The campaign.
    spec_text : str
        The spec file's text (stored, and compared on resume).
    resume : bool
        Continue the campaign already in ``out``; without it a directory that holds
        results is an error.

    Raises
    ------
    CampaignError
        ``out`` holds results and ``resume`` is False, or holds another campaign.
    """

    def __init__(self, out: str | Path, spec: CampaignSpec, spec_text: str, resume: bool) -> None:
        self.out = Path(out)
        self.spec = spec
        self.rows_path = self.out / "rows.jsonl"
        self.failures = self.out / "failures"
        meta = {"source": spec.source, "seed": spec.seed, "spec": spec_text}
        meta_path = self.out / "campaign.json"
        if self.rows_path.exists() and not resume:
            raise CampaignError(
                f"{self.out}: holds the results of a campaign; pass --resume to continue it "
                "or choose another --out"
            )
        if resume and meta_path.is_file():
            old = json.loads(meta_path.read_text(encoding="utf-8"))
            if old.get("spec") != spec_text or old.get("seed") != spec.seed:
                raise CampaignError(
                    f"{meta_path}: --resume with another spec or seed "
                    f"(stored: {old.get('source')}, seed {old.get('seed')})"
                )
        _write(meta_path, json.dumps(meta, indent=1) + "\n")
        self.rows: dict[int, dict[str, Any]] = {}
        if self.rows_path.is_file():
            lines = self.rows_path.read_text(encoding="utf-8").splitlines()
            for n, line in enumerate(lines):
                if not line.strip():
                    continue
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:  # the last line cut by a kill: fly it again
                    if n + 1 < len(lines):
                        raise CampaignError(f"{self.rows_path}: line {n + 1}: not JSON") from None
                    continue
                self.rows[int(row["flight"])] = row

    def done(self) -> set[int]:
        """Flight numbers already in the store."""
        return set(self.rows)

    def add(self, result: FlightResult, save_flight: bool = False) -> None:
        """Append one flight's row (flushed at once); save it under ``failures/`` if it failed.

        With ``save_flight`` every flight's scenario file also goes to ``flights/``.
        """
        row = dict(result.row)
        self.rows[result.index] = row
        try:
            with self.rows_path.open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(row) + "\n")
                fh.flush()
        except OSError as exc:
            raise CampaignError(f"{self.rows_path}: cannot write: {exc.strerror}") from None
        if save_flight:
            _write(self.out / "flights" / f"flight-{result.index:06d}.toml", result.toml)
        if result.failed:
            stem = self.failures / f"flight-{result.index:06d}"
            _write(stem.with_suffix(".toml"), result.toml)
            _write(stem.with_suffix(".json"), (result.metrics_json or "{}") + "\n")

    def table(self) -> Any:
        """The rows as a pandas DataFrame sorted by flight number."""
        import pandas as pd

        rows = [self.rows[k] for k in sorted(self.rows)]
        return pd.DataFrame(rows)

    def save_table(self, fmt: str = "parquet") -> Path:
        """Write ``results.parquet`` or ``results.csv``; returns its path."""
        if fmt not in TABLE_FORMATS:
            raise CampaignError(
                f"--format: expected one of {', '.join(TABLE_FORMATS)}, got {fmt!r}"
            )
        path = self.out / f"results.{fmt}"
        df = self.table()
        try:
            if fmt == "parquet":
                df.to_parquet(path, index=False)
            else:
                df.to_csv(path, index=False)
        except ImportError as exc:
            raise CampaignError(f"{path}: {exc}; use --format csv") from None
        return path


def load_table(path: str | Path) -> Any:
    """Read a results table (``.parquet`` or ``.csv``, or a campaign directory) with pandas."""
    import pandas as pd

    p = Path(path)
    if p.is_dir():
        for fmt in TABLE_FORMATS:
            if (p / f"results.{fmt}").is_file():
                p = p / f"results.{fmt}"
                break
    if not p.is_file():
        raise CampaignError(f"{p}: no results table")
    return pd.read_parquet(p) if p.suffix == ".parquet" else pd.read_csv(p)


@dataclass(frozen=True)
class Summary:
    """What a campaign showed.

    Attributes
    ----------
    flights : int
        Flights in the table.
    collisions : int
        Flights whose body touched a surface (clearance < 0).
    violations : tuple of (float, int)
        ``(tol, count)``: flights with min clearance below ``d_safe − tol`` [m].
    failures : int
        Flights failed by the spec's rule (or an error).
    errors : int
        Flights that raised an error.
    worst_clearance : float
        Smallest min clearance [m].
    worst_flight : int
        Its flight number (-1 if none).
    worst_profile : str
        Its radar profile.
    seed : int
        Campaign seed (flight ``worst_flight`` of seed ``seed`` re-creates the worst).
    d_safe : float
        Clearance kept [m].
    flown_s : float
        Simulated time, all flights [s].
    mean_wall_s : float
        Mean wall time per flight in its worker [s].
    failures_out_of_view : int or None
        Failed flights whose nearest surface at their closest approach lay in no sensor's
        view (``closest_in_view`` false); None for a table without that column.
    failures_never_seen : int or None
        Failed flights whose nearest surface point at the closest approach never lay in a
        sensor's view within range before it (``closest_seen`` false); None for a table
        without that column.
    """

    flights: int
    collisions: int
    violations: tuple[tuple[float, int], ...]
    failures: int
    errors: int
    worst_clearance: float
    worst_flight: int
    worst_profile: str
    seed: int
    d_safe: float
    flown_s: float
    mean_wall_s: float
    failures_out_of_view: int | None = None
    failures_never_seen: int | None = None


def summarize(df: Any, spec: CampaignSpec) -> Summary:
    """The :class:`Summary` of a results table."""
    n = len(df)
    if n == 0:
        return Summary(0, 0, (), 0, 0, math.nan, -1, "", spec.seed, spec.d_safe, 0.0, math.nan)
    clear = df["min_clearance"].astype(float) if "min_clearance" in df else None
    errors = int((df["error"].fillna("") != "").sum())
    if clear is None or clear.isna().all():
        worst, idx, prof = math.nan, -1, ""
    else:
        k = clear.idxmin()
        worst, idx, prof = float(clear[k]), int(df["flight"][k]), str(df["radar_profile"][k])
    d_safe = float(spec.d_safe)
    viol = tuple(
        (tol, int((clear < d_safe - tol).sum()) if clear is not None else 0) for tol in TOLERANCES
    )
    collided = int(df["collided"].fillna(False).astype(bool).sum()) if "collided" in df else 0
    failed = df["failed"].astype(bool)
    out_of_view = never_seen = None
    if "closest_in_view" in df:
        out_of_view = int((failed & (df["closest_in_view"] == False)).sum())  # noqa: E712
    if "closest_seen" in df:
        never_seen = int((failed & (df["closest_seen"] == False)).sum())  # noqa: E712
    return Summary(
        flights=n,
        collisions=collided,
        violations=viol,
        failures=int(failed.sum()),
        errors=errors,
        worst_clearance=worst,
        worst_flight=idx,
        worst_profile=prof,
        seed=spec.seed,
        d_safe=d_safe,
        flown_s=float(df["duration"].sum()),
        mean_wall_s=float(df["wall_s"].mean()),
        failures_out_of_view=out_of_view,
        failures_never_seen=never_seen,
    )


def format_summary(
    s: Summary, wall_s: float | None = None, flown: int | None = None, jobs: int | None = None
) -> str:
    """Human-readable lines; with ``wall_s`` [s] and ``flown`` (flights of this run) the rate."""
    lines = [
        f"flights {s.flights}  simulated {s.flown_s / 3600:.2f} h  collisions {s.collisions}"
        f"  failures {s.failures}  errors {s.errors}",
        "violations (clearance < d_safe - tol): "
        + ", ".join(f"tol {tol:g} m: {count}" for tol, count in s.violations),
        f"worst clearance {s.worst_clearance:.3f} m (d_safe {s.d_safe:g} m) in flight "
        f"{s.worst_flight} of seed {s.seed}, radar profile {s.worst_profile}",
        f"time per flight {s.mean_wall_s:.2f} s in a worker",
    ]
    if s.failures_out_of_view is not None:
        lines.insert(
            3,
            f"failures whose nearest surface was in no sensor's view: "
            f"{s.failures_out_of_view} of {s.failures}",
        )
    if s.failures_never_seen is not None:
        lines.insert(
            4 if s.failures_out_of_view is not None else 3,
            f"failures whose nearest surface point was never in a view within range: "
            f"{s.failures_never_seen} of {s.failures}",
        )
    if wall_s is not None and wall_s > 0 and flown:
        lines.append(
            f"this run: {flown} flights in {wall_s:.1f} s wall"
            + (f" with {jobs} worker{'s' if jobs > 1 else ''}" if jobs else "")
            + f", {flown / wall_s * 60.0:.1f} flights per minute"
        )
    return "\n".join(lines)
