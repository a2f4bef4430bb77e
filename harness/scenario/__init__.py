"""Scenario files (TOML), pass criteria and metrics for ``sitl run``.

``harness.scenario`` imports nothing else of ours beyond itself (pure: TOML, numpy).
"""

from harness.scenario.criteria import Criterion, CriterionResult, parse_criterion
from harness.scenario.errors import ScenarioError
from harness.scenario.metrics import METRICS, RunData, SetpointSchedule, evaluate_metric
from harness.scenario.schema import EVENT_TYPES, Event, Scenario, load_scenario, loads_scenario

__all__ = [
    "EVENT_TYPES",
    "METRICS",
    "Criterion",
    "CriterionResult",
    "Event",
    "RunData",
    "Scenario",
    "ScenarioError",
    "SetpointSchedule",
    "evaluate_metric",
    "load_scenario",
    "loads_scenario",
    "parse_criterion",
]
