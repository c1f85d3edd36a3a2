"""Which directions a radar array sees: an azimuth–elevation map per sensor.

``python -m safefly.plot.coverage OUT.png`` draws the default arrays (six sectors alone,
and with up/down sensors) side by side; :func:`plot_coverage` draws any sensor set.
"""

from __future__ import annotations

import sys

import numpy as np

from safefly.constraints.coverage import Coverage, face_normals
from safefly.radar import RadarConfig, sensor_specs
from safefly.radar.scan import SensorSpec


def coverage_grid(
    sensors: tuple[SensorSpec, ...], n_az: int = 361, n_el: int = 181
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Index of the sensor seeing each body direction (−1: blind) on an az × el grid.

    Returns
    -------
    az, el : ndarray, shape (n_az,), (n_el,)
        Azimuth and elevation [deg].
    owner : ndarray of int, shape (n_el, n_az)
    """
    az = np.linspace(-180.0, 180.0, n_az)
    el = np.linspace(-90.0, 90.0, n_el)
    A, E = np.meshgrid(np.radians(az), np.radians(el))
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1)
    owner = np.full(A.shape, -1)
    for i, s in enumerate(sensors):
        inside = (d @ face_normals(s).T <= 1e-9).all(axis=-1)
        owner[inside & (owner < 0)] = i
    return az, el, owner


def plot_coverage(sensors: tuple[SensorSpec, ...], ax: object, title: str = "") -> None:
    """Draw :func:`coverage_grid` on a matplotlib axis (blind directions white)."""
    import matplotlib.pyplot as plt

    az, el, owner = coverage_grid(sensors)
    cmap = plt.get_cmap("tab10")
    img = np.ones((*owner.shape, 3))
    for i in range(len(sensors)):
        img[owner == i] = cmap(i % 10)[:3]
    ax.imshow(img, origin="lower", extent=(az[0], az[-1], el[0], el[-1]), aspect="auto")
    for i, s in enumerate(sensors):
        ys, xs = np.nonzero(owner == i)
        if len(xs):
            ax.text(az[int(np.median(xs))], el[int(np.median(ys))], s.name, ha="center")
    blind = 100.0 * (1.0 - float(Coverage(sensors).covered.mean()))
    ax.set_title(f"{title}: {blind:.0f} % of all directions blind")
    ax.set_xlabel("azimuth [deg] (body frame, 0 = forward, left positive)")
    ax.set_ylabel("elevation [deg]")


def main(argv: list[str] | None = None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = (argv if argv is not None else sys.argv[1:]) or ["coverage.png"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), sharey=True)
    plot_coverage(sensor_specs(RadarConfig()), axes[0], "six ±15° sectors")
    plot_coverage(sensor_specs(RadarConfig(up_down=True)), axes[1], "with up/down (±30°)")
    fig.tight_layout()
    fig.savefig(out[0], dpi=90)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
