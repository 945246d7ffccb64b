"""Anytime planning: the loop's first plan as soon as it has one, then better ones until the timeout.

:func:`solutions` runs the Flax loop (:meth:`LLMFlaxPlanner.solve_task`) and yields its result;
then, with the time left, it runs the sub-task planner's anytime search (Fast Downward's
``seq-sat-lama-2011``, :meth:`~up_llmflax.planners.fast_downward.FastDownward.improve`) first on
the object set the plan came from (cheap to ground, and it holds the plan), then on the full task.
Every plan found is checked on the full task, and only one strictly better than the best so far
(lower cost under the task's action costs, else fewer steps) is yielded, so the quality of the
yielded plans always increases.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Iterator
from dataclasses import replace

from .planner import LLMFlaxPlanner
from .planners import MIN_CALL_SECONDS
from .results import Attempt, PlanningResult, Status
from .task import Task
from .task.graph import bfs, object_graph
from .task.validate import check_plan

log = logging.getLogger(__name__)

#: the stage name of plans found after the loop's first
STAGE = "anytime"


def quality(task: Task, plan, cost: float | None) -> float:
    """What "better" means: the plan's cost when the task has action costs, else its length."""
    return cost if task.has_costs and cost is not None else float(len(plan))


#: rings of neighbours around the plan's and the goal's objects in the grown set
RINGS = 2
#: each set's share of the time left when its turn comes (the full task takes all that is left)
SHARES = (0.25, 0.5, 1.0)


def _sets(task: Task, first: PlanningResult) -> list[frozenset[str]]:
    """Where to look for better plans, smallest first: the set the first plan came from, that set
    grown by :data:`RINGS` rings of neighbours (in the object graph) around the objects the plan
    and the goal name, then the full task."""
    everything = frozenset(task.objects)
    found = next((a.kept for a in reversed(first.attempts) if a.status == Status.SOLVED and a.kept), None)
    if not found or found == everything:
        return [everything]
    named = {a for step in first.plan for a in step[1:]} | set(task.goal_objects)
    near = bfs(object_graph(task), sorted(named & everything))
    grown = found | {o for o, d in near.items() if d <= RINGS}
    return list(dict.fromkeys(s for s in (found, grown, everything) if s))


def solutions(planner: LLMFlaxPlanner, task: Task, timeout: float | None = None,
              start: float | None = None) -> Iterator[tuple[PlanningResult, bool]]:
    """``(result, final)`` pairs: the loop's result as soon as it is there, then one per strictly
    better plan, then the best again with every attempt in its trace as the final answer; until
    ``timeout`` from ``start``.  Closing the iterator stops the search in progress.

    One generator: its phases (loop, anytime search on the plan's set, a grown set, the full task)
    share the best plan and the deadline, and a generator cannot hand its yields to helpers cheaply."""
    start = time.monotonic() if start is None else start
    total = planner.timeout if timeout is None else float(timeout)
    first = planner.solve_task(task, total, start)
    improve = getattr(planner.subtask_planner, "improve", None)
    if first.plan is None or improve is None:
        yield first, True
        return
    yield first, False
    best, best_q = first, quality(task, first.plan, first.plan_cost)
    deadline = start + total - planner.margin
    attempts = list(first.attempts)
    sets = _sets(task, first)
    for i, keep in enumerate(sets):
        share = 1.0 if i == len(sets) - 1 else SHARES[min(i, len(SHARES) - 1)]
        left = (deadline - time.monotonic()) * share
        if left < MIN_CALL_SECONDS:
            break
        sub = task if len(keep) == len(task.objects) else task.restrict(keep, name_suffix="_anytime")
        found: queue.Queue = queue.Queue()
        stop = threading.Event()
        outcome: list = []
        worker = threading.Thread(target=lambda: outcome.append(improve(sub, left, found.put, stop)),
                                  name="llmflax-anytime", daemon=True)
        t0 = time.monotonic()
        worker.start()
        better = 0
        try:
            while worker.is_alive() or not found.empty():
                try:
                    plan = found.get(timeout=0.1)
                except queue.Empty:
                    continue
                check = check_plan(task, plan)
                if not check.valid:
                    log.debug("anytime: a plan on %d objects does not hold on the full task: %s",
                              len(sub.objects), check.message)
                    continue
                q = quality(task, plan, check.cost)
                if q >= best_q:
                    continue
                better += 1
                best_q = q
                best = replace(best, plan=tuple(plan), stage=STAGE, plan_cost=check.cost,
                               seconds=time.monotonic() - start,
                               message=f"a better plan ({'cost' if task.has_costs else 'length'} {q:g}) on "
                                       f"{len(sub.objects)} objects",
                               attempts=tuple(attempts))
                yield best, False
        finally:
            stop.set()
            worker.join()
        out = outcome[0] if outcome else None
        attempts.append(Attempt(STAGE, len(sub.objects), out.status if out else Status.ERROR, time.monotonic() - t0,
                                f"{better} better plan(s)", kept=frozenset(sub.objects)))
        log.info("anytime on %d objects: %d better plan(s) in %.2fs", len(sub.objects), better, time.monotonic() - t0)
    yield replace(best, attempts=tuple(attempts), seconds=time.monotonic() - start), True


__all__ = ["STAGE", "quality", "solutions"]
