"""The ``safefly`` command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from safefly.cli import main


def test_list(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "pid-step" in out and "pid-wall-override" in out and "8.65" in out
    assert "algorithms:" in out and "pid" in out


def test_run_writes_json_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    js, png = tmp_path / "m.json", tmp_path / "p.png"
    code = main(
        ["run", "pid-wall-override", "--duration", "3", "--json", str(js), "--plot", str(png)]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "min clearance" in out
    m = json.loads(js.read_text())
    for key in (
        "collided",
        "min_clearance",
        "d_safe_violation",
        "time_to_goal",
        "path_length",
        "mean_intervention",
        "filter_us",
        "sim_wall_s",
        "realtime_factor",
        "wall_distance_rms",
    ):
        assert key in m
    assert m["duration"] == pytest.approx(3.0)
    assert m["collided"] is False
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["run", "no-such-scenario"], "unknown scenario"),
        (["run", "missing/file.toml"], "no such scenario file"),
        (["run", "pid-step", "--algorithm", "bogus"], "unknown algorithm 'bogus'"),
        (["run", "pid-step", "--duration", "-2"], "--duration"),
    ],
)
def test_errors_exit_2_with_one_line(
    argv: list[str], words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_bad_toml_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[tank]\nsize = [1, 2]\n')
    assert main(["run", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.toml: tank.size: expected 3 numbers" in err


def test_demo(tmp_path: Path) -> None:
    assert main(["demo", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "pid-step.png").stat().st_size > 10_000
    m = json.loads((tmp_path / "pid-step.json").read_text())
    assert m["time_to_goal"] is not None


def test_subprocess_entry_point(tmp_path: Path) -> None:
    bad = tmp_path / "nope.toml"
    res = subprocess.run(
        [sys.executable, "-m", "safefly.cli", "run", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert res.returncode == 2
    assert "no such scenario file" in res.stderr and "Traceback" not in res.stderr
    res = subprocess.run(
        [sys.executable, "-m", "safefly.cli", "list"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert res.returncode == 0 and "pid-step" in res.stdout


def test_output_into_a_closed_pipe_is_not_a_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    """``safefly list | head -1``: when the reader has gone, exit 0 instead of a traceback."""

    class ClosedPipe:
        def write(self, text: str) -> int:
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self) -> None:
            raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    assert main(["list"]) == 0
