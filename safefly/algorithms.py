"""Registry of high-level controllers: name -> factory ``(scenario) -> HighLevelController``.

Factories are referenced by dotted path (``"module:attribute"``) and imported
only when used, so a controller whose module is missing or broken does not stop
the others from working.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

from safefly.errors import ConfigError
from safefly.sim.protocol import HighLevelController

ALGORITHMS: Mapping[str, str] = MappingProxyType(
    {
        "safefly": "safefly.hybrid.controller:make_safefly",
        "safefly-global": "safefly.hybrid.controller:make_global",
        "pid": "safefly.baselines.pid:make_pid",
        "nsb": "safefly.baselines.nsb:make_nsb",
        "reactive": "safefly.baselines.reactive:make_reactive",
        "vo": "safefly.baselines.vo:make_vo",
    }
)
"""Built-in controllers: name -> ``"module:attribute"`` of the factory."""


def algorithm_names(registry: Mapping[str, str] | None = None) -> list[str]:
    """Known controller names, sorted."""
    return sorted(ALGORITHMS if registry is None else registry)


def resolve(name: str, registry: Mapping[str, str] | None = None) -> Callable[[Any], Any]:
    """Import and return the factory registered as ``name``.

    Raises
    ------
    ConfigError
        Unknown name (the message lists the known ones), or the module or
        attribute cannot be imported.
    """
    reg = ALGORITHMS if registry is None else registry
    if name not in reg:
        raise ConfigError(f"unknown algorithm {name!r} (known: {', '.join(sorted(reg))})")
    target = reg[name]
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(
            f"algorithm {name!r}: cannot import {module_name} ({exc}); is it installed yet?"
        ) from None
    factory = getattr(module, attr, None)
    if factory is None or not callable(factory):
        raise ConfigError(f"algorithm {name!r}: {module_name} has no factory {attr!r}")
    return factory


def make_controller(
    name: str, scenario: Any, registry: Mapping[str, str] | None = None
) -> HighLevelController:
    """Build the controller ``name`` for ``scenario``.

    Parameters
    ----------
    name : str
        Registry name, e.g. ``"safefly"`` or ``"pid"``.
    scenario : Scenario
        Passed to the factory.
    registry : Mapping, optional
        Alternative name -> ``"module:attribute"`` table (default :data:`ALGORITHMS`).
    """
    factory = resolve(name, registry)
    return factory(scenario)
