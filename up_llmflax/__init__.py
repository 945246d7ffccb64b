"""LLM-Flax: an object-pruning task planner, shipped as the ``llmflax`` UP OneshotPlanner.

Importing the package registers the engine with unified-planning's factory (with the global
environment's, and with every environment made afterwards)::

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

import functools
import logging

import unified_planning.environment as _up_environment

from .errors import (ConfigError, LLMError, LLMFlaxError, PDDLParseError, PlannerError, RuleError, ScorerError,
                     UnsupportedProblemError)
from .results import Attempt, PlanningResult, Status

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())


def register(environment=None) -> None:
    """Add the engine to UP's factory (idempotent; done on import, see :func:`_register_lazily`)."""
    env = environment or _up_environment.get_environment()
    if "llmflax" not in env.factory.engines:
        env.factory.add_engine("llmflax", "up_llmflax.engine", "LLMFlaxEngine")


def _register_lazily() -> None:
    """Register with every UP environment as it is made, and with the global one if it exists.

    Making UP's first environment builds its engine factory, which imports every engine UP knows
    and their dependencies (ConfigSpace, SciPy): seconds, which ``llmflax solve`` and ``rules
    validate`` never need.  So importing this package does not make it; the engine is added when
    the environment is made (``OneshotPlanner(name="llmflax")`` finds it as before)."""
    env_class = _up_environment.Environment
    if not getattr(env_class, "_llmflax_registers", False):
        made = env_class.__init__

        @functools.wraps(made)
        def __init__(self, *args, **kwargs):
            made(self, *args, **kwargs)
            register(self)

        env_class.__init__ = __init__
        env_class._llmflax_registers = True
    if _up_environment.GLOBAL_ENVIRONMENT is not None:
        register(_up_environment.GLOBAL_ENVIRONMENT)


_register_lazily()

__all__ = ["register", "Attempt", "PlanningResult", "Status", "LLMFlaxError", "ConfigError", "LLMError",
           "PDDLParseError", "PlannerError", "RuleError", "ScorerError", "UnsupportedProblemError", "__version__"]
