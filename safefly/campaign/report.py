"""``--report DIR``: a markdown page with the summary and three kinds of figure.

* ``clearance_hist.png`` – histogram of every flight's min clearance, with d_safe and
  d_safe − fail_tolerance marked;
* ``worst_flights.png`` – top views of the worst flights (re-flown from the spec: a
  flight is a pure function of the spec and its number);
* ``clearance_vs_faults.png`` – min clearance against the radar's fault rate
  (p_miss + p_false + p_outlier), coloured by radar profile.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from safefly.campaign.generate import generate_flight
from safefly.campaign.results import Summary, format_summary
from safefly.campaign.spec import CampaignSpec
from safefly.errors import CampaignError

FAULT_RATE_COLUMNS = ("radar_p_miss", "radar_p_false", "radar_p_outlier")
"""Columns summed into the fault rate of the report's scatter plot."""


def fault_rate(df: Any) -> np.ndarray:
    """Per-flight ``p_miss + p_false + p_outlier`` (missing columns and values count 0)."""
    total = np.zeros(len(df))
    for c in FAULT_RATE_COLUMNS:
        if c in df:
            total += np.nan_to_num(df[c].astype(float).to_numpy(), nan=0.0)
    return total


def _hist(df: Any, spec: CampaignSpec, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    clear = df["min_clearance"].dropna().astype(float)
    ax.hist(clear, bins=40, color="tab:blue")
    ax.axvline(spec.d_safe, color="k", ls="--", label="d_safe")
    ax.axvline(spec.d_safe - spec.fail_tolerance, color="r", ls=":", label="fail line")
    ax.set_xlabel("min body clearance [m]")
    ax.set_ylabel("flights")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _scatter(df: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    rate = fault_rate(df)
    for name in sorted(df["radar_profile"].unique()):
        sel = (df["radar_profile"] == name).to_numpy()
        ax.scatter(rate[sel], df["min_clearance"][sel], s=8, label=name)
    ax.set_xlabel("fault rate p_miss + p_false + p_outlier")
    ax.set_ylabel("min body clearance [m]")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _worst(df: Any, spec: CampaignSpec, path: Path, k: int) -> list[int]:
    import matplotlib.pyplot as plt

    from safefly.plot.figures import plot_top
    from safefly.scenarios.run import simulate

    worst = df.dropna(subset=["min_clearance"]).nsmallest(k, "min_clearance")
    ids = [int(i) for i in worst["flight"]]
    if not ids:
        return []
    fig, axes = plt.subplots(1, len(ids), figsize=(4 * len(ids), 4), squeeze=False)
    for ax, i in zip(axes[0], ids, strict=True):
        sc = generate_flight(spec, i).scenario()
        log = simulate(sc)
        plot_top(ax, log, sc)
        ax.set_title(f"flight {i}: {float(log.clearance.min()):.3f} m", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return ids


def write_report(
    out: str | Path, df: Any, spec: CampaignSpec, summary: Summary, worst: int = 3
) -> Path:
    """Write ``out/report.md`` and its figures; returns the markdown path.

    Parameters
    ----------
    out : str or Path
        Report directory (created).
    df : pandas.DataFrame
        The results table.
    spec : CampaignSpec
        The campaign (the worst flights are re-flown from it).
    summary : Summary
        Its summary.
    worst : int
        Number of worst flights drawn.
    """
    d = Path(out)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CampaignError(f"{d}: cannot create directory: {exc.strerror}") from None
    if len(df) == 0:
        raise CampaignError(f"{d}: no flights to report")
    _hist(df, spec, d / "clearance_hist.png")
    _scatter(df, d / "clearance_vs_faults.png")
    ids = _worst(df, spec, d / "worst_flights.png", worst)
    by_profile = (
        df.groupby("radar_profile")["min_clearance"]
        .agg(["count", "min", "median"])
        .reset_index()
        .itertuples(index=False)
    )
    lines = [
        f"# Campaign report: {spec.source}, seed {spec.seed}",
        "",
        "```text",
        format_summary(summary),
        "```",
        "",
        "## Min clearance",
        "",
        "![histogram of min clearance](clearance_hist.png)",
        "",
        "| radar profile | flights | worst clearance [m] | median [m] |",
        "|---|---:|---:|---:|",
        *(f"| {p} | {n} | {lo:.3f} | {med:.3f} |" for p, n, lo, med in by_profile),
        "",
        f"## Worst flights: {', '.join(str(i) for i in ids)}",
        "",
        "Top views (blue desired, red flown; re-fly one with `safefly run` on its file in "
        "`failures/` or from `generate_flight(spec, i)`).",
        "",
        "![top views of the worst flights](worst_flights.png)",
        "",
        "## Clearance against the fault rate",
        "",
        "![min clearance vs fault rate](clearance_vs_faults.png)",
        "",
    ]
    path = d / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
