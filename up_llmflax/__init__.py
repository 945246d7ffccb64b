"""LLM-Flax: an object-pruning task planner, shipped as the ``llmflax`` UP OneshotPlanner.

Importing the package registers the engine with unified-planning's factory::

    import up_llmflax
    from unified_planning.shortcuts import OneshotPlanner
    with OneshotPlanner(name="llmflax", params={"rules": "manual"}) as planner:
        result = planner.solve(problem, timeout=30)

The package is built in floors, each importing only from the floors below it (checked by the
import-linter contract in ``pyproject.toml``): the task model, rules, sub-task planners and LLM
clients (:mod:`.task`, :mod:`.rules`, :mod:`.planners`, :mod:`.llm`, with :mod:`.errors`,
:mod:`.results`, :mod:`.registry`, :mod:`.shipped`); then the ``scorers`` and ``rulegen`` packages;
then the loop, recovery, planner and engine; then the command line, bench and problem generators.
"""

from __future__ import annotations

import logging

from unified_planning.environment import get_environment

from .errors import (ConfigError, LLMError, LLMFlaxError, PDDLParseError, PlannerError, RuleError, ScorerError,
                     UnsupportedProblemError)
from .results import Attempt, PlanningResult, Status

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())


def register(environment=None) -> None:
    """Add the engine to UP's factory (idempotent; done on import for the global environment)."""
    env = environment or get_environment()
    if "llmflax" not in env.factory.engines:
        env.factory.add_engine("llmflax", "up_llmflax.engine", "LLMFlaxEngine")


register()

__all__ = ["register", "Attempt", "PlanningResult", "Status", "LLMFlaxError", "ConfigError", "LLMError",
           "PDDLParseError", "PlannerError", "RuleError", "ScorerError", "UnsupportedProblemError", "__version__"]
