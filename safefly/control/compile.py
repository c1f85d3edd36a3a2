"""Optional C compilation of casadi Functions, with an on-disk cache.

The casadi virtual machine runs the ~40k-instruction low-level tick in ~100 µs; compiled
with ``gcc -O2`` it takes ~20 µs.  The generated C source is hashed and the shared
library is cached (``$SAFEFLY_CACHE`` or ``~/.cache/safefly``), so each configuration is
compiled once (~5–10 s) per machine.  Writes are atomic (compile to a temporary name,
then rename), so concurrent processes can share the cache.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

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


def compile_function(function: ca.Function, flags: tuple[str, ...] = ("-O2",)) -> ca.Function:
    """Compile ``function`` to C and load it back as a casadi ``external``.

    Raises
    ------
    ConfigError
        If no C compiler is found or the compilation fails.
    """
    compiler = find_compiler()
    if compiler is None:
        raise ConfigError("compile=True needs a C compiler (set $CC); none found")
    name = function.name()
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        gen.add(function)
        gen.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_text()
        digest = hashlib.sha256((source + " ".join(flags)).encode()).hexdigest()[:16]
        target = cache_dir() / f"{name}_{digest}.so"
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            partial = target.with_suffix(f".{os.getpid()}.tmp")
            cmd = [
                compiler,
                *flags,
                "-shared",
                "-fPIC",
                "-o",
                str(partial),
                str(Path(tmp, f"{name}.c")),
            ]
            proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                raise ConfigError(f"compiling {name} failed: {proc.stderr[-500:]}")
            os.replace(partial, target)
    return ca.external(name, str(target))
