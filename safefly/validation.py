"""Checks shared by the configuration dataclasses: finite, signed numbers with named errors."""

from __future__ import annotations

import math
from collections.abc import Iterable

from safefly.errors import ConfigError


def check_numbers(
    obj: object, prefix: str, positive: Iterable[str] = (), nonneg: Iterable[str] = ()
) -> None:
    """Require attributes of ``obj`` to be finite real numbers (``bool`` is not one).

    Parameters
    ----------
    obj : object
        Usually a dataclass in its ``__post_init__``.
    prefix : str
        Names the table or class in messages: ``"{prefix}.{name} must be ..."``.
    positive : iterable of str
        Attributes that must be ``> 0``.
    nonneg : iterable of str
        Attributes that must be ``>= 0``.

    Raises
    ------
    ConfigError
        At the first attribute (``positive`` first, in order) that is not a finite number
        or has the wrong sign, naming it and its value.
    """
    for names, strict in ((positive, True), (nonneg, False)):
        for name in names:
            val = getattr(obj, name)
            if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
                raise ConfigError(f"{prefix}.{name} must be a finite number, got {val!r}")
            if strict and val <= 0:
                raise ConfigError(f"{prefix}.{name} must be > 0, got {val!r}")
            if not strict and val < 0:
                raise ConfigError(f"{prefix}.{name} must be >= 0, got {val!r}")
