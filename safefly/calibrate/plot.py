"""Figure of a calibration: set-point, logged estimate and fitted model per axis."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from safefly.calibrate.response import AxisData, ResponseFit, simulate_fit
from safefly.errors import InputError


def plot_calibration(
    data: Mapping[str, AxisData], fits: Mapping[str, ResponseFit], path: str | Path
) -> Path:
    """Write one panel per fitted axis to ``path`` (PNG, SVG, PDF by suffix).

    Raises
    ------
    InputError
        Nothing fitted, or the file cannot be written.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if not fits:
        raise InputError("plot_calibration: no fitted axis to plot")
    fig, axes = plt.subplots(len(fits), 1, figsize=(9, 2.8 * len(fits)), squeeze=False)
    for ax, (name, fit) in zip(axes[:, 0], fits.items(), strict=True):
        d = data[name]
        lo = min(a for a, _ in d.segments)
        hi = max(b for _, b in d.segments)
        tt = np.linspace(lo, hi, 2000)
        ax.plot(tt, d.setpoint(tt), color="0.5", lw=1.0, label="set-point")
        sel = (d.t >= lo) & (d.t <= hi)
        ax.plot(d.t[sel], d.v[sel], ".", ms=3, color="tab:red", label="logged estimate")
        for k, (t, v) in enumerate(simulate_fit(d, fit)):
            ax.plot(t, v, color="tab:blue", lw=1.5, label="fitted model" if k == 0 else None)
        acc = "not reached" if fit.accel is None else f"{fit.accel:.2f} m/s²"
        ax.set_title(
            f"axis {name}: delay {fit.delay:.3f} s, tau {fit.tau:.3f} s, accel limit {acc}, "
            f"rmse {fit.rmse:.3f} m/s",
            fontsize=9,
        )
        ax.set_ylabel("velocity [m/s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=110)
    except OSError as exc:
        raise InputError(f"{path}: cannot write: {exc.strerror}") from None
    finally:
        plt.close(fig)
    return p
