"""LLM-Flax: an object-pruning task planner, shipped as the ``llmflax`` UP OneshotPlanner.

Importing the package registers the engine with unified-planning's factory::

    import up_llmflax
    from unified_planning.shortcuts import OneshotPlanner
    with OneshotPlanner(name="llmflax", params={"rules": "manual"}) as planner:
        result = planner.solve(problem, timeout=30)
"""

from __future__ import annotations

import logging

from .errors import (ConfigError, LLMFlaxError, PDDLParseError, PlannerError, RuleError,
                     UnsupportedProblemError)
from .loop import Budget, PlanningResult

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())


def register(environment=None) -> None:
    """Add the engine to UP's factory (idempotent; done on import for the global environment)."""
    from unified_planning.environment import get_environment

    env = environment or get_environment()
    if "llmflax" not in env.factory.engines:
        env.factory.add_engine("llmflax", "up_llmflax.engine", "LLMFlaxEngine")


register()

__all__ = ["register", "Budget", "PlanningResult", "LLMFlaxError", "ConfigError", "PDDLParseError",
           "PlannerError", "RuleError", "UnsupportedProblemError", "__version__"]
