"""Sub-task planners (floor 1): what the loop hands its pruned and relaxed tasks to.

:data:`PLANNERS` is the registry (entry-point group ``llmflax.planners``); ``fast-downward``
(the bundled Fast Downward of ``up-fast-downward``; ``lama-first`` by default, the engine's
``lama-first-typed``) is the default,
``mimir`` is Mimir's lifted GBFS with FF (the optional extra ``mimir``, GPL-3).
:func:`make_planner` builds any of them by name, and ``up:<engine>`` for any installed
unified-planning OneshotPlanner (:mod:`.up_engine`).
"""

from typing import Any

from ..errors import ConfigError
from ..registry import Registry
from .base import MIN_CALL_SECONDS, PlanOutcome, SubtaskPlanner

#: ``up:<engine>``: the installed unified-planning OneshotPlanner ``engine`` (:mod:`.up_engine`, which
#: loads UP's engines, seconds of imports, only when such a planner is asked for)
UP_PREFIX = "up:"


def installed_oneshot_planners() -> list[str]:
    """The unified-planning OneshotPlanners installed here (see :mod:`.up_engine`)."""
    from .up_engine import installed_oneshot_planners as installed

    return installed()


def __getattr__(name: str):
    if name == "UPEnginePlanner":
        from .up_engine import UPEnginePlanner

        return UPEnginePlanner
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

PLANNERS = Registry("planners", {"fast-downward": "up_llmflax.planners.fast_downward:FastDownward",
                                 "mimir": "up_llmflax.planners.mimir:MimirPlanner"},
                    what="sub-task planner", error=ConfigError)


def make_planner(name: str, /, **options: Any) -> SubtaskPlanner:
    """The sub-task planner called ``name`` built with ``options``: ``up:<engine>`` is the
    installed unified-planning OneshotPlanner ``engine`` (option ``params``, the engine's own),
    any other name one of :data:`PLANNERS`."""
    if not isinstance(name, str):
        raise ConfigError(f"planner: expected a planner's name, got {name!r}")
    if name.startswith(UP_PREFIX):
        from .up_engine import UPEnginePlanner

        return UPEnginePlanner(name[len(UP_PREFIX):], **options)
    if name not in PLANNERS:
        installed = [UP_PREFIX + n for n in installed_oneshot_planners() if n != "llmflax"]
        raise ConfigError(f"planner: unknown sub-task planner {name!r}; choose one of: {', '.join(PLANNERS.names())}, "
                          f"or up:<engine> for an installed unified-planning OneshotPlanner "
                          f"({', '.join(installed) or 'none installed'})")
    return PLANNERS.create(name, **options)


__all__ = ["MIN_CALL_SECONDS", "PLANNERS", "PlanOutcome", "SubtaskPlanner", "UPEnginePlanner", "make_planner"]
