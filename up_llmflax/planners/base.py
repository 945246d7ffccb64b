"""What every sub-task planner shares: the outcome record and the interface.

A sub-task planner solves a :class:`~up_llmflax.task.model.Task` (usually a pruned or relaxed
one) within a wall-clock limit and says what happened in one :class:`PlanOutcome`, whose status
is one of ``SOLVED``, ``UNSOLVABLE_PROVEN``, ``UNSOLVABLE_INCOMPLETE``, ``TIMEOUT``, ``MEMOUT``,
``ERROR`` of :class:`~up_llmflax.results.Status`.  It must honour the limit, clean up after
itself and leave no process behind.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

from ..results import Status
from ..task.model import Task

#: Below this many seconds a call is not started at all (FD's start-up alone costs ~0.1 s).
MIN_CALL_SECONDS = 0.05


@dataclass(frozen=True)
class PlanOutcome:
    status: Status
    plan: tuple[tuple[str, ...], ...] | None
    seconds: float
    exit_code: int | None
    log: str
    #: what the call cost, where the planner tells (None: not reached or not known); a phase's
    #: seconds are wall-clock seconds less pauses, or its processes' CPU seconds when the call ran
    #: under a CPU cap (:mod:`.cpu_cap`, the loop's ``cpu_caps``)
    ground_operators: int | None = None
    translate_seconds: float | None = None
    search_seconds: float | None = None
    #: the goal is unreachable even in the delete relaxation (a proof the task is unsolvable)
    relaxed_unsolvable: bool = False
    #: whose result this is when the planner ran more than one search ("main", "companion"; see
    #: ``FastDownward``'s ``fd_companion``), else None
    settled_by: str | None = None

    @property
    def proven(self) -> bool:
        """True when the planner proved the task unsolvable (it exhausted the state space)."""
        return self.status == Status.UNSOLVABLE_PROVEN

    def log_tail(self, lines: int = 20) -> str:
        return "\n".join(self.log.splitlines()[-lines:])


class SubtaskPlanner(ABC):
    """A planner the loop can hand (sub-)tasks to; registered in :data:`up_llmflax.planners.PLANNERS`."""

    name = "planner"
    #: True when :meth:`solve` also takes ``stop`` (a :class:`threading.Event`; set, it ends the
    #: call at once, which then counts as timed out), as ``parallel=2`` uses
    stoppable = False

    @abstractmethod
    def solve(self, task: Task, time_limit: float) -> PlanOutcome:
        """Plan for ``task`` within ``time_limit`` wall-clock seconds."""

    def prepare(self) -> None:
        """Load what the first call would otherwise load (once per process); nothing is planned."""

    def cost_priors(self, task: Task) -> dict[str, float]:
        """Priors of the cost model (fields of :class:`.cost.CostModel`) for calls on ``task`` and
        its sub-tasks; empty: the model's own, measured on Fast Downward's translator."""
        return {}
