"""``parallel=2``: plain Fast Downward on the full task beside the loop; the first answer wins.

On a machine with a second core the loop's guesses no longer cost the problems plain planning
solves: :class:`FullTaskRun` plans on the whole task in a thread of its own (Fast Downward runs in
its own process group, so the thread only waits) while the loop plans on pruned sets.  Whichever
gives a plan that is valid on the full task first wins, and the other is stopped at once:

* the run beside the loop proves the task unsolvable or returns a valid plan: it sets
  :attr:`FullTaskRun.won`; the loop's clock reads "no time left" from then on, and its sub-task
  planner call in flight is ended through the same event (:class:`StoppableSubtasks`);
* the loop finds a plan first: :meth:`FullTaskRun.finish` stops Fast Downward and waits for its
  process group to be gone.

While the run is going the loop keeps no time back for the full task and makes no full-task
attempt of its own (both would repeat the run beside it).  The run's outcome is one attempt of
stage ``parallel`` in the trace.
"""

from __future__ import annotations

import threading
import time

from .errors import ConfigError
from .planners import PlanOutcome, SubtaskPlanner
from .planners.fast_downward import FastDownward
from .planners.gate import PausableCall
from .results import Attempt, Status
from .task import Task
from .task.validate import check_plan

STAGE = "parallel"


class FullTaskRun:
    """Fast Downward on all of ``task`` in a background thread, for at most ``time_limit`` seconds
    (a :class:`~.planners.gate.PausableCall` that is never paused)."""

    def __init__(self, task: Task, planner: FastDownward, time_limit: float):
        self.task = task
        self.planner = planner
        self.time_limit = time_limit
        #: set when the run has a definitive answer (a valid plan, or the task proven unsolvable)
        self.won = threading.Event()
        self.plan_cost: float | None = None
        self.rejected = ""  # why a plan Fast Downward returned is not valid on the full task
        self.seconds = 0.0
        self._call = PausableCall(planner, task, time_limit, on_end=self._judge)

    def start(self) -> "FullTaskRun":
        self._t0 = time.monotonic()
        self._call.start()
        return self

    def _judge(self, out: PlanOutcome) -> None:
        """In the run's thread, as it ends: check its plan on the full task and say if it won."""
        if out.status == Status.SOLVED:
            check = check_plan(self.task, out.plan)
            if check.valid:
                self.plan_cost = check.cost
            else:
                self.rejected = check.message
        self.seconds = time.monotonic() - self._t0
        if (out.status == Status.SOLVED and not self.rejected) or out.status == Status.UNSOLVABLE_PROVEN:
            self.won.set()

    @property
    def outcome(self) -> PlanOutcome | None:
        return self._call.outcome

    @property
    def running(self) -> bool:
        """True until the run has ended (however it ended)."""
        return not self._call.done

    @property
    def plan(self) -> tuple[tuple[str, ...], ...] | None:
        """The run's plan when it is valid on the full task."""
        out = self.outcome
        return out.plan if out is not None and out.status == Status.SOLVED and not self.rejected else None

    def wait(self, until: float) -> None:
        """Wait for the run's end, at most until the absolute time ``until``."""
        self._call.wait(until - time.monotonic())

    def finish(self) -> None:
        """Stop the run if it is still going and wait until Fast Downward is gone."""
        self._call.finish()

    def attempt(self, stopped_by_loop: bool) -> Attempt:
        out = self.outcome
        status = Status.INVALID_PLAN if self.rejected else out.status
        detail = "plain Fast Downward on the full task beside the loop"
        if self.rejected:
            detail += f"; plan rejected on the full task: {self.rejected}"
        elif stopped_by_loop and out.status == Status.TIMEOUT:
            detail += "; stopped: the loop found a plan first"
        return Attempt(STAGE, len(self.task.objects), status, self.seconds, detail,
                       ground_operators=out.ground_operators, translate_seconds=out.translate_seconds,
                       search_seconds=out.search_seconds, kept=frozenset(self.task.objects))


class StoppableSubtasks(SubtaskPlanner):
    """The loop's sub-task planner, whose call in flight ends when ``stop`` is set (a planner that
    is :attr:`~.planners.SubtaskPlanner.stoppable` through its ``stop`` event; another runs its
    call out, and the loop then stops)."""

    def __init__(self, inner: SubtaskPlanner, stop: threading.Event):
        self.inner = inner
        self.stop = stop
        self.name = inner.name

    def solve(self, task: Task, time_limit: float, **options) -> PlanOutcome:
        """``options`` (such as Fast Downward's ``searches``) go to the wrapped planner's ``solve``."""
        if self.inner.stoppable:
            return self.inner.solve(task, time_limit, stop=self.stop, **options)
        return self.inner.solve(task, time_limit, **options)

    def prepare(self) -> None:
        self.inner.prepare()

    def cost_priors(self, task: Task) -> dict[str, float]:
        return self.inner.cost_priors(task)

    def __getattr__(self, name: str):  # cost hooks and options of the planner it wraps
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)


def check_parallel(value) -> int:
    """The ``parallel`` parameter: 1 (the loop alone) or 2 (plain Fast Downward beside it)."""
    if isinstance(value, bool) or not isinstance(value, int) or value not in (1, 2):
        raise ConfigError(f"parallel: 1 (the loop alone) or 2 (plain Fast Downward on the full task beside "
                          f"the loop), got {value!r}")
    return value


__all__ = ["STAGE", "FullTaskRun", "StoppableSubtasks", "check_parallel"]
