"""Sub-task planners (floor 1): what the loop hands its pruned and relaxed tasks to.

:data:`PLANNERS` is the registry (entry-point group ``llmflax.planners``); ``fast-downward``
(the bundled Fast Downward of ``up-fast-downward``, ``lama-first`` by default) is the default.
"""

from ..errors import ConfigError
from ..registry import Registry
from .base import MIN_CALL_SECONDS, PlanOutcome, SubtaskPlanner

PLANNERS = Registry("planners", {"fast-downward": "up_llmflax.planners.fast_downward:FastDownward"},
                    what="sub-task planner", error=ConfigError)

__all__ = ["MIN_CALL_SECONDS", "PLANNERS", "PlanOutcome", "SubtaskPlanner"]
