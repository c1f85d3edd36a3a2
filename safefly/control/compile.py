"""Optional C compilation of casadi Functions, with an on-disk cache.

The casadi virtual machine runs the ~40k-instruction low-level tick in ~100 µs; compiled
with ``gcc -O2`` it takes ~20 µs.  Shared libraries are cached (``$SAFEFLY_CACHE`` or
``~/.cache/safefly``), so each configuration is compiled once (~5–10 s) per machine.
A library is named by a key computed before any graph is built (:func:`config_key`: the
configuration values, the source of the modules that build the graph and casadi's
version) and by the compiler flags, so that a cache hit costs neither building the graph
nor generating its code. Writes are atomic (compile to a temporary name, then rename), so
concurrent processes can share the cache.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np

from safefly.errors import ConfigError


def cache_dir() -> Path:
    """Directory of compiled Functions (``$SAFEFLY_CACHE`` or ``~/.cache/safefly``)."""
    env = os.environ.get("SAFEFLY_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "safefly"


def find_compiler() -> str | None:
    """Path of a C compiler (``$CC``, ``cc``, ``gcc`` or ``clang``), or None."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def config_key(values: tuple, sources: tuple[Path, ...]) -> str:
    """Hash of ``values`` (dataclasses, arrays, numbers, strings; floats exactly), of the
    text of the files ``sources`` and of casadi's version (16 hex digits)."""

    def exact(obj: object) -> object:
        if isinstance(obj, np.ndarray):
            return {"array": obj.tolist(), "dtype": str(obj.dtype)}
        if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
            fields = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
            return {"class": type(obj).__qualname__, **fields}
        raise TypeError(f"cannot key {type(obj).__name__}")

    text = json.dumps([ca.__version__, *values], default=exact, sort_keys=True)
    h = hashlib.sha256(text.encode())
    for path in sources:
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def compile_cached(
    name: str, key: str, build: Callable[[], ca.Function], flags: tuple[str, ...] = ("-O2",)
) -> ca.Function:
    """The compiled library of ``name`` for ``key`` (from :func:`config_key`), loaded as a
    casadi ``external``; ``build()`` makes the Function only when it is not cached yet.

    Raises
    ------
    ConfigError
        If no C compiler is found or the compilation fails.
    """
    target = cache_dir() / f"{name}_key_{key}_{_flags_digest(flags)}.so"
    if not target.exists():
        _compile(build(), target, flags)
    return ca.external(name, str(target))


def _flags_digest(flags: tuple[str, ...]) -> str:
    return hashlib.sha256(" ".join(flags).encode()).hexdigest()[:8]


def _compile(function: ca.Function, target: Path, flags: tuple[str, ...]) -> None:
    """Generate ``function``'s C source and compile it into the library ``target``."""
    compiler = find_compiler()
    if compiler is None:
        raise ConfigError("compile=True needs a C compiler (set $CC); none found")
    name = function.name()
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        gen.add(function)
        gen.generate(tmp + os.sep)
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_suffix(f".{os.getpid()}.tmp")
        source = str(Path(tmp, f"{name}.c"))
        cmd = [compiler, *flags, "-shared", "-fPIC", "-o", str(partial), source]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise ConfigError(f"compiling {name} failed: {proc.stderr[-500:]}")
        os.replace(partial, target)
