"""Named built-in scenarios: the ``*.toml`` files shipped in this package."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from safefly.errors import ScenarioError
from safefly.scenarios.loader import load_scenario_file
from safefly.scenarios.model import Scenario


def _files() -> dict[str, Path]:
    root = resources.files("safefly.scenarios")
    out: dict[str, Path] = {}
    for entry in root.iterdir():
        if entry.name.endswith(".toml"):
            out[entry.name[: -len(".toml")]] = Path(str(entry))
    return dict(sorted(out.items()))


def scenario_names() -> list[str]:
    """Names of the built-in scenarios, sorted."""
    return list(_files())


def scenario_path(name: str) -> Path:
    """File of the built-in scenario ``name``.

    Raises
    ------
    ScenarioError
        No such built-in scenario (the message lists the known ones).
    """
    files = _files()
    if name not in files:
        raise ScenarioError(
            f"unknown scenario {name!r}: not a file and not a built-in scenario "
            f"(built-in: {', '.join(files)})"
        )
    return files[name]


def describe_scenarios() -> dict[str, str]:
    """Built-in scenario name -> one-line description (the file's ``description``)."""
    out: dict[str, str] = {}
    for name, path in _files().items():
        with path.open("rb") as fh:
            data = tomllib.load(fh)
        out[name] = str(data.get("description", data.get("name", "")))
    return out


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Load a scenario from a TOML file path or by built-in name.

    Parameters
    ----------
    path_or_name : str or Path
        A path to a ``.toml`` file, or the name of a built-in scenario
        (see :func:`scenario_names`).

    Raises
    ------
    ScenarioError
        Missing file, unknown name, bad TOML, unknown key or bad value.
    """
    p = Path(path_or_name)
    if p.is_file():
        return load_scenario_file(p)
    text = str(path_or_name)
    if p.suffix == ".toml" or "/" in text or "\\" in text:
        raise ScenarioError(f"{text}: no such scenario file")
    return load_scenario_file(scenario_path(text))
