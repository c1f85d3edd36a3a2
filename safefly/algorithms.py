"""Registry of high-level controllers: name -> factory ``(scenario) -> HighLevelController``.

Factories are referenced by dotted path (``"module:attribute"``) and imported
only when used, so a controller whose module is missing or broken does not stop
the others from working. This module wires scenarios to controllers (it sits with
the scenarios and the CLI, above the simulation): the ``"safefly"`` factories below
pick the controller from the scenario's pilot and give the hybrid controller its
known-map radar predictor.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

from safefly.controller import HighLevelController
from safefly.errors import ConfigError

ALGORITHMS: Mapping[str, str] = MappingProxyType(
    {
        "safefly": "safefly.algorithms:make_safefly",
        "safefly-global": "safefly.algorithms:make_global",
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


def _hybrid(scenario: Any, global_only: bool) -> HighLevelController:
    """A :class:`~safefly.hybrid.HybridController` with its known-map predictor."""
    from safefly.hybrid.controller import HybridController

    predictor = None
    if getattr(scenario, "radar", None) is not None and not global_only:
        from safefly.radar.array import RadarArray
        from safefly.radar.config import RadarFaults

        predictor = RadarArray(scenario.radar, RadarFaults(), scenario.world.known_only())
    return HybridController(scenario, global_only=global_only, predictor=predictor)


def make_safefly(scenario: Any) -> HighLevelController:
    """Factory of ``"safefly"``: the hybrid controller for waypoint pilots, else the filter's."""
    from safefly.sim.pilots import WaypointSpec

    if isinstance(getattr(scenario, "pilot", None), WaypointSpec):
        return _hybrid(scenario, global_only=False)
    from safefly.filter.controller import SafetyController

    return SafetyController(scenario)


def make_global(scenario: Any) -> HighLevelController:
    """Factory of ``"safefly-global"``: the pure NSB-as-HQP on the known map."""
    return _hybrid(scenario, global_only=True)
