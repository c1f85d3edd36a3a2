"""The numba caches are cleared when a compiled module's source changes, and only then."""

from __future__ import annotations

from pathlib import Path

from safefly.jit import clear_stale_caches, kernel_sources_digest


def _caches(root: Path) -> list[str]:
    return sorted(p.name for p in root.rglob("*.nb[ic]"))


def test_caches_go_when_a_compiled_module_changes(tmp_path: Path) -> None:
    pkg = tmp_path / "pkg"
    (pkg / "sub" / "__pycache__").mkdir(parents=True)
    kernel = pkg / "sub" / "kernel.py"
    kernel.write_text("from safefly.jit import jit\n\n@jit\ndef f(x):\n    return x\n")
    plain = pkg / "plain.py"
    plain.write_text("X = 1\n")
    cache = pkg / "sub" / "__pycache__"
    for name in ("kernel.f-3.py311.nbi", "kernel.f-3.py311.1.nbc"):
        (cache / name).write_text("")
    assert clear_stale_caches(pkg)  # no stamp yet: the caches cannot be trusted
    assert _caches(pkg) == []
    (cache / "kernel.f-3.py311.nbi").write_text("")
    assert not clear_stale_caches(pkg)  # nothing changed since the stamp
    plain.write_text("X = 2\n")  # a module without kernels
    assert not clear_stale_caches(pkg)
    assert _caches(pkg) == ["kernel.f-3.py311.nbi"]
    kernel.write_text(kernel.read_text() + "\nY = 1\n")
    digest = kernel_sources_digest(pkg)
    assert clear_stale_caches(pkg)
    assert _caches(pkg) == []
    assert (pkg / "__pycache__" / "numba-sources.sha256").read_text() == digest
