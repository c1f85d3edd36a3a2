"""3D replays: ``safefly run … --rerun`` and ``export_rerun`` read back with rerun's reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rerun")

from rerun.chunk import RrdReader

from safefly.cli import main
from safefly.replay import ENTITIES, export_rerun, sensor_pyramid
from safefly.replay.rerun import tick_starts
from safefly.sim.log import FlightLog

SENSORS = ("s1", "s2", "s3", "s4", "s5", "s6", "up", "down")


def read_back(path: Path) -> dict[str, dict[str, list]]:
    """Entity path (without the leading /) → component column → all rows' values."""
    out: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        rb = chunk.to_record_batch()
        cols = out.setdefault(chunk.entity_path.lstrip("/"), {})
        for name in rb.schema.names:
            cols.setdefault(name, []).extend(rb.column(name).to_pylist())
    return out


def test_wall_demo_rrd_holds_the_listed_entities(tmp_path: Path, capsys):
    rrd, npz = tmp_path / "wall.rrd", tmp_path / "wall.npz"
    args = ["run", "filter-wall", "--duration", "6", "--rerun", str(rrd), "--log", str(npz)]
    assert main(args) == 0
    assert "3D replay written to" in capsys.readouterr().out
    log = FlightLog.load(npz)
    rows, starts = log.tick_rows(), tick_starts(log)
    data = read_back(rrd)
    for name in (*ENTITIES, *(f"drone/radar/{s}" for s in SENSORS)):
        assert name in data, name
    assert data["world/tank"]["Boxes3D:half_sizes"] == [[[10.0, 10.0, 10.0]]]
    # one row per tick, at the tick times, the true clearance and positions of the log
    clear = data["plots/clearance"]
    assert len(clear["Scalars:scalars"]) == rows.size
    np.testing.assert_allclose(np.ravel(clear["Scalars:scalars"]), log.clearance[starts], atol=1e-9)
    t = np.array([v.total_seconds() for v in clear["time"]])
    np.testing.assert_allclose(t, np.arange(rows.size) * log.dt_tick, atol=1e-6)
    pos = np.array(data["drone/position"]["Points3D:positions"])[:, 0, :]
    np.testing.assert_allclose(pos, log.position[starts], atol=1e-4)
    pilot = np.array(data["drone/velocity/pilot"]["Arrows3D:vectors"])[:, 0, :]
    np.testing.assert_allclose(pilot, log.pilot_velocity[rows], atol=1e-5)
    safe = np.array(data["drone/velocity/safe"]["Arrows3D:vectors"])[:, 0, :]
    np.testing.assert_allclose(safe, log.target[rows], atol=1e-5)
    assert len(data["drone/trajectory"]["LineStrips3D:strips"][0][0]) == len(log)
    # the forward sector (s1, facing the +y wall) at the end: its pyramid reaches its reading
    strips = data["drone/radar/s1"]["LineStrips3D:strips"]
    assert len(strips) == rows.size and len(strips[-1]) == 5  # 4 edges + far rectangle
    ranges = np.ravel(data["plots/range/s1"]["Scalars:scalars"])
    apex, corner = np.array(strips[-1][0][0]), np.array(strips[-1][0][1])
    assert np.linalg.norm(corner - apex) == pytest.approx(ranges[-1], abs=1e-4)
    assert ranges[-1] == pytest.approx(20.0 - pos[-1, 1], abs=0.05)  # the wall is at y = 20


def test_export_from_a_flight_log_alone_rescans(tmp_path: Path):
    """Without recorded scans the export takes them again from the logged poses; for a
    noise-free radar they are the recorded ones."""
    from safefly.replay.cli import run_recorded

    scenario, log, _, scans = run_recorded("filter-valve", None, 4.0)
    a = read_back(export_rerun(log, scenario, tmp_path / "a.rrd", scans))
    b = read_back(export_rerun(log, scenario, tmp_path / "b.rrd"))
    cyl = b["world/obstacles/0"]
    assert cyl["Cylinders3D:radii"] == [[0.5]] and cyl["Cylinders3D:lengths"] == [[20.0]]
    for s in SENSORS:
        assert (
            a[f"drone/radar/{s}"]["LineStrips3D:strips"]
            == (b[f"drone/radar/{s}"]["LineStrips3D:strips"])
        )
    assert "plots/range/s1" in b  # the valve is seen ahead


def test_sensor_pyramid_is_the_sector():
    from safefly.radar import RadarConfig, sensor_specs

    s1 = sensor_specs(RadarConfig())[0]
    c = sensor_pyramid(s1, 2.0)
    np.testing.assert_allclose(np.linalg.norm(c, axis=1), 2.0)
    az = np.degrees(np.arctan2(c[:, 1], c[:, 0]))
    np.testing.assert_allclose(sorted(az), [-30, -30, 30, 30], atol=1e-9)
    el = np.degrees(np.arctan2(c[:, 2], np.hypot(c[:, 0], c[:, 1])))
    # the elevation plane is measured in the boresight's vertical plane: 15° there
    assert np.all(np.abs(el) <= 15.0 + 1e-9)
