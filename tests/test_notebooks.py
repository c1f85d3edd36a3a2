"""Every notebook in notebooks/ runs end to end (nbclient, kernel python3) and is stored
without outputs; the documentation site builds without warnings from the executed copies.

Each notebook is executed once per session (:func:`executed`); the site build
(``mkdocs build --strict``, see mkdocs.yml) renders those copies instead of executing the
notebooks again.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
#: Per-notebook budget [s]; a notebook over it is too slow for the suite (target ≤ 20 s).
BUDGET_S = 90.0
#: Executed notebooks of this session: name -> (notebook, seconds).
_EXECUTED: dict[str, tuple[nbformat.NotebookNode, float]] = {}


@pytest.fixture(scope="module")
def executed_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Folder ``notebooks/`` where :func:`executed` writes the executed copies."""
    folder = tmp_path_factory.mktemp("site_src") / "notebooks"
    folder.mkdir()
    return folder


def executed(path: Path, folder: Path) -> tuple[nbformat.NotebookNode, float]:
    """``path`` executed (once per session) and written to ``folder``; its run time [s]."""
    if path.name not in _EXECUTED:
        nb = nbformat.read(path, as_version=4)
        client = NotebookClient(
            nb,
            timeout=120,
            kernel_name="python3",
            resources={"metadata": {"path": str(path.parent)}},
        )
        # the kernel inherits the environment: let it use its inline (headless) backend
        env_backend = os.environ.pop("MPLBACKEND", None)
        t0 = time.perf_counter()
        try:
            client.execute()  # raises CellExecutionError on the first failing cell
        finally:
            if env_backend is not None:
                os.environ["MPLBACKEND"] = env_backend
        _EXECUTED[path.name] = (nb, time.perf_counter() - t0)
    nb, seconds = _EXECUTED[path.name]
    if not (folder / path.name).exists():
        nbformat.write(nb, folder / path.name)
    return nb, seconds


def test_there_are_notebooks():
    names = {p.stem for p in NOTEBOOKS}
    assert {"01_quickstart", "02_demonstrations", "03_priorities", "04_solvers"} <= names


def test_solver_notebook_data_is_committed():
    assert (ROOT / "notebooks" / "data" / "solver_results.json").is_file()


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_is_stripped(path: Path):
    nb = nbformat.read(path, as_version=4)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [], f"{path.name} cell {i} has outputs"
            assert cell.execution_count is None, f"{path.name} cell {i} has an execution count"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path: Path, executed_dir: Path):
    nb, elapsed = executed(path, executed_dir)
    errors = [
        out
        for cell in nb.cells
        if cell.cell_type == "code"
        for out in cell.outputs
        if out.get("output_type") == "error"
    ]
    assert not errors
    assert elapsed < BUDGET_S, f"{path.name} took {elapsed:.0f} s"


def test_docs_site_builds(executed_dir: Path, tmp_path: Path):
    """``mkdocs build --strict`` (warnings are errors) from the executed notebooks."""
    figures = 0
    for path in NOTEBOOKS:
        nb, _ = executed(path, executed_dir)
        figures += sum(
            "image/png" in out.get("data", {})
            for cell in nb.cells
            if cell.cell_type == "code"
            for out in cell.outputs
        )
    assert figures >= len(NOTEBOOKS), f"only {figures} figures in {len(NOTEBOOKS)} notebooks"
    site = tmp_path / "site"
    env = {**os.environ, "SAFEFLY_DOCS_NOTEBOOKS": str(executed_dir), "NO_MKDOCS_2_WARNING": "1"}
    cmd = [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(site)]
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    for page in ("index.html", "architecture/index.html", "api/filter/index.html"):
        assert (site / page).is_file(), page
    quickstart = (site / "notebooks" / "01_quickstart" / "index.html").read_text()
    assert "data:image/png;base64" in quickstart  # the figures are rendered
    api = (site / "api" / "filter" / "index.html").read_text()
    assert "safefly.filter.core.SafetyFilter" in api
