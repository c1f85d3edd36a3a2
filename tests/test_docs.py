"""Every ```python block in README.md and docs/*.md runs.

Blocks of one file run in order in one namespace (like a tutorial), in a temporary
working directory with matplotlib's Agg backend. Blocks that are not meant to run must
not be marked ``python`` (use ``text``, ``toml`` or ``bash``).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import matplotlib
import pytest

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)
DOC_FILES = sorted([*(ROOT / "docs").glob("*.md"), ROOT / "README.md"])


def python_blocks(text: str) -> list[tuple[int, str]]:
    """``(line number, code)`` of every fenced ``python`` block in ``text``."""
    return [(text.count("\n", 0, m.start()) + 2, m.group(1)) for m in FENCE.finditer(text)]


def test_block_extraction_finds_python_blocks_only():
    text = "intro\n```python\nx = 1\n```\n```toml\na = 2\n```\n```python\ny = x\n```\n"
    blocks = python_blocks(text)
    assert [code for _, code in blocks] == ["x = 1\n", "y = x\n"]
    assert [line for line, _ in blocks] == [3, 9]


def test_the_readme_starts_with_the_one_call_in_five_lines():
    """The first example: imports, then at most five lines that filter one scan."""
    _, code = python_blocks((ROOT / "README.md").read_text())[0]
    lines = [ln for ln in code.splitlines() if ln.strip()]
    body = [ln for ln in lines if not ln.startswith(("import ", "from "))]
    assert lines[: len(lines) - len(body)] == [ln for ln in lines if ln not in body]
    assert len(body) <= 5 and any(".filter(" in ln for ln in body), body


def test_there_are_docs_with_code():
    found = [p for p in DOC_FILES if p.is_file() and python_blocks(p.read_text())]
    assert len(found) >= 4, found


@pytest.mark.parametrize("path", [p for p in DOC_FILES if p.is_file()], ids=lambda p: p.name)
def test_doc_code_blocks_run(path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    blocks = python_blocks(path.read_text())
    if not blocks:
        pytest.skip(f"{path.name} has no python blocks")
    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict[str, object] = {"__name__": "__doc_test__"}
    for line, code in blocks:
        try:
            exec(compile(code, f"{path.name}:{line}", "exec"), namespace)
        except Exception as exc:
            raise AssertionError(
                f"{path.relative_to(ROOT)} block at line {line} failed: {exc!r}"
            ) from exc
    import matplotlib.pyplot as plt

    plt.close("all")
    assert os.getcwd() == str(tmp_path)
