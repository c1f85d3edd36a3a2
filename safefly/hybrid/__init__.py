"""Global, local and hybrid: NSB as a hierarchical QP on the known map, a local radar map,
a grid re-planner, the hybrid controller and the inspection-mission generator."""

from safefly.hybrid.controller import HybridController, HybridDiagnostics, HybridOptions
from safefly.hybrid.global_hqp import GlobalHQP, GlobalHQPConfig, GlobalStep, approach_limit
from safefly.hybrid.local_map import LocalMap, LocalMapConfig
from safefly.hybrid.planner import GridPlanner, Plan, PlannerConfig

__all__ = [
    "GlobalHQP",
    "GlobalHQPConfig",
    "GlobalStep",
    "GridPlanner",
    "HybridController",
    "HybridDiagnostics",
    "HybridOptions",
    "LocalMap",
    "LocalMapConfig",
    "Plan",
    "PlannerConfig",
    "approach_limit",
]
