"""The compiler of safefly's kernels: numba's ``njit`` with the project's settings.

Every compiled function of the package (the braking law's root, the target and
blind-point rows, the detection memory's and the free-space memory's per-scan passes,
the simulated radar's geometry) is decorated with :data:`jit` or :data:`jit_inline`:

* numpy's error model (a division by zero gives ``inf`` or ``nan``, as in numpy, it
  does not raise);
* cached: the machine code of a function is written beside its module (``__pycache__``)
  or to ``NUMBA_CACHE_DIR``, so only the first process compiles (seconds); without a
  writable cache directory the kernels are compiled in every process, with a warning.

numba invalidates a function's cache only when that function's own file changes. A
kernel that calls a kernel of another module keeps the machine code of the callee it
was compiled with: after editing such a callee (``braking_law.root``, the radar's
:mod:`~safefly.radar.geometry.pairs`), delete the caches
(``find safefly -name '*.nb[ic]' -delete``). An installed release replaces every file,
which invalidates them all.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable

import numba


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
"""Decorator of a kernel that takes function arguments (inlined into its callers)."""
