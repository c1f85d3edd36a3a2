"""The compiler of safefly's kernels: numba's ``njit`` with the project's settings.

Every compiled function of the package (the braking law's root, the target and
blind-point rows, the detection memory's and the free-space memory's per-scan passes,
the simulated radar's geometry) is decorated with :data:`jit` or :data:`jit_inline`:

* numpy's error model (a division by zero gives ``inf`` or ``nan``, as in numpy, it
  does not raise);
* cached: the machine code of a function is written beside its module (``__pycache__``)
  or to ``NUMBA_CACHE_DIR``, so only the first process compiles (seconds); without a
  writable cache directory the kernels are compiled in every process, with a warning.

numba invalidates a function's cache only when that function's own file changes, but a
kernel that calls a kernel of another module (``braking_law.root``, the radar's
:mod:`~safefly.radar.geometry.pairs`) keeps the machine code of the callee it was
compiled with. So on import :func:`clear_stale_caches` deletes the package's caches
whenever any module that uses this decorator changed since they were written (a digest of
those modules' sources in ``__pycache__/numba-sources.sha256``); the next process
compiles them again.

numba compiles a function once per argument *type*, and an array's layout (C, Fortran or
strided) and writeability are part of it: the Python callers pass arrays that reach a
kernel from outside (a scan's ranges and rotation, bearings, points) through
:func:`kernel_array`, so that each kernel has one specialisation, compiled (or loaded)
before it is needed in flight rather than on the first tick that happens to bring a
transposed matrix.
"""

from __future__ import annotations

import functools
import hashlib
import warnings
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np

#: Text that marks a module whose functions this decorator compiles.
_USES_JIT = b"from safefly.jit import"


def kernel_array(a: object, dtype: type = np.float64) -> np.ndarray:
    """``a`` as the kernels take it: a C-contiguous, writeable array of ``dtype`` (``a``
    itself when it is one, else a copy)."""
    if type(a) is np.ndarray and a.dtype == dtype and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=dtype, order="C")


def is_kernel_output(a: object, shape: tuple[int, ...]) -> bool:
    """``a`` is a C-contiguous, writeable float64 array of ``shape``: a kernel can write
    into it (numba does not check bounds, so callers check before they pass one)."""
    if type(a) is not np.ndarray or a.dtype != np.float64 or a.shape != shape:
        return False
    flags = a.flags
    return bool(flags.c_contiguous and flags.writeable)


def _compiler(**options: object) -> Callable[[Callable], Callable]:
    """``numba.njit`` with numpy's error model, cached where numba can write its cache."""

    def compile_(func: Callable) -> Callable:
        try:
            return numba.njit(cache=True, error_model="numpy", **options)(func)
        except RuntimeError:  # numba found no writable cache directory
            _warn_uncached()
            return numba.njit(error_model="numpy", **options)(func)

    return compile_


@functools.cache
def _warn_uncached() -> None:
    warnings.warn(
        "numba has no writable cache directory (the package's __pycache__, NUMBA_CACHE_DIR "
        "or the user cache directory): safefly's kernels are compiled in every process",
        RuntimeWarning,
        stacklevel=4,
    )


jit = _compiler()
"""Decorator of a compiled kernel."""
jit_inline = _compiler(inline="always")
"""Decorator of a kernel inlined into its callers: one that takes function arguments, or
a small step that several kernels share."""


def kernel_sources_digest(package: Path) -> str:
    """SHA-256 over the sources of this module and of every module of ``package`` that
    imports from it (relative path and bytes, in path order)."""
    h = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        data = path.read_bytes()
        if _USES_JIT in data or path.name == "jit.py":
            h.update(path.relative_to(package).as_posix().encode())
            h.update(data)
    return h.hexdigest()


def clear_stale_caches(package: Path) -> bool:
    """Delete ``package``'s numba caches (``*.nbi``, ``*.nbc``) when the sources of its
    compiled modules changed since the caches were written; True when it deleted them.

    Nothing happens (False) where the package cannot be written (an installed release,
    whose files all change together, which numba notices itself).
    """
    stamp = package / "__pycache__" / "numba-sources.sha256"
    digest = kernel_sources_digest(package)
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        for pattern in ("*.nbi", "*.nbc"):
            for cache in package.rglob(pattern):
                cache.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        return False
    return True


clear_stale_caches(Path(__file__).resolve().parent)
