"""Flight campaigns: spec, generator, pool and Dask executors, failures, resume, CLI, fuzz."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from safefly.campaign import generate_flight, load_spec, parse_spec
from safefly.campaign.execute import execute
from safefly.campaign.fuzz import run_fuzz
from safefly.campaign.generate import probe
from safefly.campaign.results import TIMING_COLUMNS, ResultStore, load_table, summarize
from safefly.campaign.spec import OBSTACLE_KINDS, PILOT_KINDS
from safefly.errors import CampaignError
from safefly.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]
# worker processes (spawned pool, Dask workers) must import this checkout
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p
)

SHORT = """
seed = 7
duration = [4.0, 5.0]
"""
"""Short flights for the suite (the default spec flies 20-30 s)."""


def short_spec(extra: str = "", name: str = "short.toml"):
    return parse_spec(tomllib.loads(SHORT + extra), name)


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "safefly.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
    )


def deterministic(df):
    return df.drop(columns=[c for c in TIMING_COLUMNS if c in df]).reset_index(drop=True)


# ---------------------------------------------------------------------- spec
def test_default_spec_loads_and_covers_every_kind_and_fault_class():
    spec = load_spec()
    assert spec.source == "builtin:default"
    assert {k for k, _ in spec.obstacle_kinds} == set(OBSTACLE_KINDS)
    assert {k for k, _ in spec.pilot_kinds} == set(PILOT_KINDS)
    keys = set(spec.radar_keys())
    for fault in ("noise_std", "angle_std", "p_miss", "p_false", "p_outlier", "dead", "stale"):
        assert fault in keys
    modes = {dict(p.keys)["mode"].args for p in spec.radar}
    assert {("range",), ("targets",), ("boolean",)} <= modes
    assert spec.duration[0] >= 20.0


@pytest.mark.parametrize(
    ("text", "key", "words"),
    [
        ("seed = -1", "seed", "integer"),
        ("colour = 1", "colour", "unknown key"),
        ("[tank]\nx = [5.0, 2.0]", "tank.x", "[low, high]"),
        ("[obstacles.kinds]\nspheres = 1.0", "obstacles.kinds.spheres", "unknown key"),
        ("[pilot]\nspeed = [0.0, 3.0]", "pilot.speed", "> 0"),
        (
            '[[radar]]\nname = "x"\nweight = 1.0\np_miss = { gauss = 1 }',
            "radar[0].p_miss",
            "uniform",
        ),
        ("[filter]\nt_lag = -1.0", "filter", "t_lag"),
        ("[filter]\nbrakes = 1.0", "filter", "unknown filter key"),
        ("[filter]\nd_safe = 0.5", "filter.d_safe", "top-level d_safe"),
    ],
)
def test_bad_spec_names_file_and_key(tmp_path, text, key, words):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(CampaignError) as exc:
        load_spec(path)
    assert str(exc.value).startswith(f"{path}: {key}: "), exc.value
    assert words in str(exc.value)


def test_bad_radar_value_is_caught_before_flying(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[[radar]]\nname = "broken"\nweight = 1.0\np_miss = 1.5\n', encoding="utf-8")
    with pytest.raises(CampaignError, match=r"bad\.toml: radar\[0\] \(broken\): radar: .*p_miss"):
        probe(load_spec(path))


# ---------------------------------------------------------------------- generator
def test_flights_are_reproducible_loadable_files(tmp_path):
    spec = load_spec()
    kinds, pilots, profiles, sizes = set(), set(), set(), set()
    for i in range(120):
        f = generate_flight(spec, i)
        assert f.toml == generate_flight(spec, i).toml  # a pure function of (spec, i)
        params = dict(f.params)
        kinds.update(k for k in params["obstacle_kinds"].split("+") if k)
        pilots.add(params["pilot"])
        profiles.add(params["radar_profile"])
        sizes.add(params["tank_x"])
        if i < 15:  # the file on disk loads like any scenario and equals the flight's
            path = tmp_path / f"{f.name}.toml"
            path.write_text(f.toml, encoding="utf-8")
            sc = load_scenario(path)
            np.testing.assert_array_equal(sc.start, f.scenario().start)
            assert sc.radar_faults == f.scenario().radar_faults
    assert kinds == set(OBSTACLE_KINDS)
    assert pilots == set(PILOT_KINDS)
    assert profiles == {p.name for p in spec.radar}
    assert len(sizes) == 120  # varied tanks
    assert generate_flight(spec, 3).toml != generate_flight(short_spec(), 3).toml


def test_wide_fov_example_flies_the_default_flights_with_another_array():
    """examples/campaign_wide_fov.toml: flight i is the default's flight i (tank,
    obstacles, start, pilot, faults and their seed) with ±45° sectors and ±60° up/down."""
    wide = load_spec(Path(__file__).parents[1] / "examples" / "campaign_wide_fov.toml")
    default = load_spec()
    assert [p.name for p in wide.radar] == [p.name for p in default.radar]
    for i in range(0, 60, 3):
        a = tomllib.loads(generate_flight(default, i).toml)
        b = tomllib.loads(generate_flight(wide, i).toml)
        radar_a, radar_b = a.pop("radar"), b.pop("radar")
        a.pop("description"), b.pop("description")
        assert a == b
        assert radar_b.pop("half_height") == 45.0 and radar_b.pop("up_down_half_angle") == 60.0
        assert radar_b.pop("up_down") is True
        radar_a.pop("up_down")
        assert radar_a == radar_b


def test_a_filter_table_reaches_every_flight():
    """A spec's ``[filter]`` keys (examples/campaign_lag.toml) go into each flight's
    ``[filter]`` beside ``d_safe``; everything else about flight i stays the default's."""
    spec = load_spec(Path(__file__).parents[1] / "examples" / "campaign_lag.toml")
    assert spec.filter == (("t_delay", 0.5), ("t_lag", 0.25))
    for i in range(0, 30, 7):
        a = tomllib.loads(generate_flight(load_spec(), i).toml)
        b = tomllib.loads(generate_flight(spec, i).toml)
        assert b.pop("filter") == {"d_safe": 1.0, "t_delay": 0.5, "t_lag": 0.25}
        assert a.pop("filter") == {"d_safe": 1.0}
        a.pop("description"), b.pop("description")
        assert a == b
        assert generate_flight(spec, i).scenario().filter["t_lag"] == 0.25


def test_obstacles_have_every_orientation():
    spec = load_spec()
    axes = set()
    for i in range(60):
        for o in tomllib.loads(generate_flight(spec, i).toml)["obstacles"]:
            if o["type"] == "segment" and o["name"] in ("horizontal_pipe", "wire", "slanted_pipe"):
                d = np.subtract(o["b"], o["a"])
                d = np.abs(d / np.linalg.norm(d))
                axes.add("vertical" if d[2] > 0.9 else "horizontal" if d[2] < 1e-9 else "oblique")
            if o["type"] == "segment" and o["radius"] == 0.0025:
                axes.add("wire")
    assert axes >= {"horizontal", "oblique", "wire"}


# ---------------------------------------------------------------------- executors
def test_pool_and_dask_local_cluster_give_identical_tables(tmp_path):
    spec = short_spec()
    n = 20
    t0 = time.perf_counter()
    pool = execute(spec, range(n), jobs=2, chunk=5)
    t_pool = time.perf_counter() - t0
    t0 = time.perf_counter()
    dask = execute(spec, range(n), jobs=2, chunk=4, dask=True)  # another chunking
    t_dask = time.perf_counter() - t0
    tables = []
    for name, results in (("pool", pool), ("dask", dask)):
        store = ResultStore(tmp_path / name, spec, SHORT, resume=False)
        for r in results:
            store.add(r)
        store.save_table("parquet")
        tables.append(load_table(tmp_path / name))
    a, b = (deterministic(t) for t in tables)
    assert len(a) == n and list(a["flight"]) == list(range(n))
    assert a.equals(b), a.compare(b) if a.shape == b.shape else (a.shape, b.shape)
    assert (a["error"] == "").all()
    assert a["min_clearance"].notna().all()
    s = summarize(tables[0], spec)
    assert s.flights == n and s.collisions == int(a["collided"].sum())
    assert s.worst_clearance == a["min_clearance"].min()
    assert a["closest_elevation_deg"].between(-90.0, 90.0).all()
    assert a["closest_in_view"].isin([True, False]).all()
    failed_blind = (a["failed"].astype(bool) & (a["closest_in_view"] == False)).sum()  # noqa: E712
    assert s.failures_out_of_view == failed_blind
    assert a["closest_seen"].isin([True, False]).all()
    seen = a["closest_seen"].astype(bool)
    assert (a["closest_seen_range"][seen] > 0).all() and a["closest_seen_range"][~seen].isna().all()
    never = (a["failed"].astype(bool) & ~seen).sum()
    assert s.failures_never_seen == never
    print(f"20 short flights: pool {t_pool:.1f} s, Dask LocalCluster {t_dask:.1f} s")


def test_failing_flight_is_saved_and_refies_with_safefly_run(tmp_path):
    # the thesis' PID has no obstacle avoidance: full stick at obstacles collides
    spec_path = tmp_path / "pid.toml"
    spec_path.write_text(
        SHORT + 'algorithm = "pid"\n[pilot.kinds]\npush = 1.0\nslide = 0.0\nrandom = 0.0\n'
        "wall_follow = 0.0\nwaypoints = 0.0\n",
        encoding="utf-8",
    )
    out = tmp_path / "out"
    done = cli("campaign", str(spec_path), "--flights", "4", "--out", str(out), cwd=tmp_path)
    assert done.returncode == 1, done.stderr  # 1 = some flight failed
    assert "collisions" in done.stdout
    saved = sorted((out / "failures").glob("*.toml"))
    assert saved, done.stdout
    table = load_table(out)
    first = saved[0]
    row = table[table["flight"] == int(first.stem.split("-")[1])].iloc[0]
    assert bool(row["failed"])
    stored = json.loads(first.with_suffix(".json").read_text())
    rerun = cli("run", str(first), "--json", str(tmp_path / "m.json"), cwd=tmp_path)
    assert rerun.returncode == 0, rerun.stderr
    again = json.loads((tmp_path / "m.json").read_text())
    for key in stored:
        if key in ("sim_wall_s", "realtime_factor", "filter_us"):
            continue
        assert again[key] == stored[key], key
    assert again["min_clearance"] == row["min_clearance"]


def test_resume_and_output_directory_rules(tmp_path):
    out = tmp_path / "out"
    spec_path = tmp_path / "s.toml"
    spec_path.write_text(SHORT, encoding="utf-8")
    args = ("campaign", str(spec_path), "--out", str(out), "--no-progress")
    first = cli(*args, "--flights", "3", cwd=tmp_path)
    assert first.returncode in (0, 1), first.stderr  # 1: some flight failed
    again = cli(*args, "--flights", "3", cwd=tmp_path)
    assert again.returncode == 2
    assert again.stderr.strip().startswith("safefly: error: ")
    assert "--resume" in again.stderr and len(again.stderr.strip().splitlines()) == 1
    more = cli(
        *args, "--flights", "5", "--resume", "--format", "csv", "--save-flights", cwd=tmp_path
    )
    assert more.returncode in (0, 1), more.stderr
    failed = load_table(out / "results.csv")["failed"].any()
    assert more.returncode == (1 if failed else 0)
    assert "5 flights, 2 to fly" in more.stdout
    rows = (out / "rows.jsonl").read_text().splitlines()
    assert sorted(json.loads(r)["flight"] for r in rows) == [0, 1, 2, 3, 4]
    assert list(load_table(out / "results.csv")["flight"]) == [0, 1, 2, 3, 4]
    saved = sorted(p.name for p in (out / "flights").glob("*.toml"))
    assert saved == ["flight-000003.toml", "flight-000004.toml"]  # the flights of that run
    assert load_scenario(out / "flights" / saved[0]).name == "flight-000003"
    spec_path.write_text(SHORT.replace("seed = 7", "seed = 8"), encoding="utf-8")
    other = cli(*args, "--flights", "5", "--resume", cwd=tmp_path)
    assert other.returncode == 2 and "another spec" in other.stderr


def test_cli_errors_are_one_line(tmp_path):
    for args in (
        ("campaign", "nope.toml"),
        ("campaign", "--flights", "0"),
        ("campaign", "--jobs", "0", "--flights", "1"),
        ("fuzz", "--examples", "0"),
    ):
        done = cli(*args, cwd=tmp_path)
        assert done.returncode == 2, (args, done.stdout, done.stderr)
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("safefly: error: "), done.stderr


@pytest.mark.slow
def test_ctrl_c_keeps_results_and_resume_finishes(tmp_path):
    out = tmp_path / "out"
    spec_path = tmp_path / "s.toml"
    spec_path.write_text(SHORT, encoding="utf-8")
    args = [sys.executable, "-m", "safefly.cli", "campaign", str(spec_path), "--out", str(out)]
    proc = subprocess.Popen(
        [*args, "--flights", "40", "--jobs", "2", "--chunk", "1", "--no-progress"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    rows = out / "rows.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and (not rows.exists() or len(rows.read_text().splitlines()) < 3):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (stdout, stderr)
    assert "interrupted" in stderr and "--resume" in stderr
    kept = len(rows.read_text().splitlines())
    assert 3 <= kept < 40
    assert len(load_table(out)) == kept
    done = subprocess.run(
        [*args, "--flights", "40", "--jobs", "2", "--resume", "--no-progress"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode in (0, 1), done.stderr
    assert list(load_table(out)["flight"]) == list(range(40))


@pytest.mark.slow
def test_existing_dask_scheduler_gives_the_same_table(tmp_path):
    sched_file = tmp_path / "scheduler.json"
    dask_cli = [sys.executable, "-m"]
    procs = [
        subprocess.Popen(
            [*dask_cli, "distributed.cli.dask_scheduler", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(sched_file)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
    ]  # fmt: skip
    try:
        deadline = time.time() + 60
        while not sched_file.exists() and time.time() < deadline:
            time.sleep(0.2)
        procs.append(
            subprocess.Popen(
                [*dask_cli, "distributed.cli.dask_worker", "--scheduler-file", str(sched_file),
                 "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )
        )  # fmt: skip
        address = json.loads(sched_file.read_text())["address"]
        spec_path = tmp_path / "s.toml"
        spec_path.write_text(SHORT, encoding="utf-8")
        common = ("campaign", str(spec_path), "--flights", "4", "--no-progress")
        time.sleep(5)  # let the worker register
        remote = cli(*common, "--scheduler", address, "--out", str(tmp_path / "r"), cwd=tmp_path)
        local = cli(*common, "--out", str(tmp_path / "l"), cwd=tmp_path)
        assert remote.returncode in (0, 1) and local.returncode in (0, 1), remote.stderr
        a, b = (deterministic(load_table(tmp_path / d)) for d in ("r", "l"))
        assert len(a) == 4 and a.equals(b)
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=30)


# ---------------------------------------------------------------------- fuzz
def test_fuzz_short_fixed_seed_finds_no_property_failure():
    report = run_fuzz(150, seed=0)
    assert report.failures == 0, report.message
    assert report.run >= 150
    assert report.bad > 0  # bad values were tried, and each raised InputError
    assert sum(n for _, n in report.statuses) + report.bad == report.run


def test_fuzz_can_fail(monkeypatch):
    import safefly.campaign.fuzz as fuzz

    monkeypatch.setattr(fuzz, "ROW_TOL", -1.0)  # an impossible property must be reported
    report = fuzz.run_fuzz(10, seed=0, shrink=False)
    assert report.failures == 1 and "Falsifying example" in report.message


def test_fuzz_cli(tmp_path):
    done = cli("fuzz", "--examples", "20", "--seed", "3", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "0 property failures" in done.stdout


def _blas_threads() -> str | None:
    import os

    return os.environ.get("OPENBLAS_NUM_THREADS")


def test_pool_workers_start_with_one_blas_thread(monkeypatch) -> None:
    """The pool's workers get WORKER_THREADS where the caller set nothing; a caller's own
    value is kept, and the parent's environment is as it was afterwards."""
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    from safefly.campaign.execute import WORKER_THREADS, _worker_environment

    for key in WORKER_THREADS:
        monkeypatch.delenv(key, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=ctx) as pool:
        with _worker_environment():
            future = pool.submit(_blas_threads)
            assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
            assert os.environ["MKL_NUM_THREADS"] == "3"
        assert future.result() == "1"
    assert "OPENBLAS_NUM_THREADS" not in os.environ
    assert os.environ["MKL_NUM_THREADS"] == "3"
