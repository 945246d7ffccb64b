"""The Flax planning loop: one loop, pluggable steps, one result type.

A configuration is a list of steps run in order on a shared :class:`Context` until one of them
returns a plan that validates on the full task, or time runs out:

* :class:`ThresholdDecay` (Step 1): plan on ``goal objects ∪ {o | s(o) ≥ q}``, q from 0.81
  decayed by γ = 0.9 whenever the pruned task is unsolvable, within a sub-budget (T/6).
* :class:`Relaxation` (Step 2): relaxation rules on the full task give a rough plan (deadline
  T/2) whose objects are merged into the current set.
* :class:`Complementary` (Step 3): complementary rules expand the set; plan with the time left.
* :class:`Grow` (ours, after Step 3): grow the set until it is the full task, in steps sized to
  the time left, never returning early with time left.
* :class:`FullTask`: plain Fast Downward on the whole task (the ``pure`` configuration); in our
  loop also first, when the full task is predicted to be cheap.

``pure`` = [FullTask], ``ploi`` = [ThresholdDecay until the full task], ``paper`` = Steps 1–3 as
the LLM-Flax paper writes them, ``flax`` (ours, the default) = all of them with the deviations
below.

**Ours is cost-aware** (:class:`~up_llmflax.planners.cost.CostModel`): before every call the
planner's seconds on the set are predicted (a cheap count of its ground operators, calibrated by
this problem's earlier calls), and

* a call predicted not to finish in the time it would get is not made (the trace says so);
* a pruned set gets at most a few times its predicted cost, so an unsolvable set whose search
  stalls does not eat the budget (with ``Budget.cpu_caps``, counted in the CPU seconds of the
  call's own processes: :mod:`~up_llmflax.planners.cpu_cap`);
* Step 1 decays the threshold in steps that at least double the predicted cost (DifficultLogistics'
  many distinct scores no longer mean one call per object), and stops when the next set cannot
  finish in its sub-budget; when its first set is already every object (the scores leave nothing
  to prune) and the full task is predicted to fit, it plans the full task at once;
* a set whose goal is unreachable even in the delete relaxation is *diagnosed*: a relaxed plan of
  the full task that avoids excluded objects names the ones the goal needs, and they are added
  before any larger jump (:func:`~up_llmflax.task.relaxed.missing_objects`);
* with ``Budget.border_walk`` (off by default), the first set proven unsolvable although its
  relaxed goal is reachable starts a *border walk* (:meth:`Context.border_walk`): its reachable
  states are enumerated (:mod:`~up_llmflax.task.explore`), the excluded objects of the actions
  applicable at the border of what they reach are named, and the cheaper half of them is added,
  until a set has a plan (a MazeNamo robot boxed in by boxes gets the few cells and boxes it
  needs next, not a ring of every neighbour);
* after Step 3's first set fails, Step 3 plans on what the relaxation kept, alone
  (``Budget.room_walls``: in SokomindPlus every box but the goal boxes a wall); then, when the
  calls so far predict the full task at most a quarter of the time left, it gives the full task a
  short try (``Budget.full_again_share``: the first try's test, with a calibrated prediction);
  when the kept objects alone are proven unsolvable, it climbs a ladder that adds the relaxed-away objects of the rough plan's
  cells one at a time, in the order the rough plan reaches them (``Budget.room_ladder``); then it
  plans on the relaxation's room, all of them (``Budget.room_share``);
* after Step 3, :class:`Grow` takes the next set from the failure: the diagnosed objects, a ring of
  neighbours (room to move a box) or its best-scored part, Step 1's set, the next threshold — the
  smallest that at least doubles the predicted cost and fits half the time left;
* after a pruned set timed out in *search* (``Budget.search_bound_full``, ``search_bound_run``; the
  translator finished and search took most of the call: SokomindPlus), Grow plans the full task
  next with all the time left when it is predicted to fit, since a larger pruned set only makes
  the search harder; but it gets three quarters of the time left (``search_bound_share``), then
  Grow alternates pruned calls with turns of the full task in that proportion, a hedge for the
  tasks a mid-size set solves and the full search does not (``search_bound_room`` is another,
  off by default, see :class:`Budget`);
* with ``Budget.cut_retries`` (off by default), a pruned set cut in its search (its cap or its
  step's time ran out after the translator) gets another try with twice the time before Grow's
  next call, when that call is worth at least four times as much (a larger set's cap, the full
  task's predicted cost): a small set cut at the least cap may need only a little more search,
  and a try that proves it unsolvable ends the run of search time-outs above;
* the full task is one call, paused when its time is up (its processes stopped,
  :class:`~up_llmflax.planners.gate.PausableCall`) and resumed by every later full-task attempt
  (``Budget.full_task_resume``), so a short first try or a turn is never thrown away;
* the full task keeps the time it is predicted to need whenever that fits in the time left (a
  problem plain Fast Downward solves must not be lost to pruned attempts), goes first when it
  is predicted to be cheap (and, with ``Budget.full_instead_share``, off by default, replaces a
  pruned set predicted to cost nearly as much as it).

Other deviations from the paper, kept from earlier versions: Step 1 leaves the full task to the
end (a problem too big for plain FD does not burn T/6 on it); Steps 2–3 start from the largest set
Step 1 *finished*, not the one it timed out on; Step 3 tries ``Comp(goal ∪ rough)`` before
``Comp(O1 ∪ rough)``.  ``loop="paper"`` (``config="paper"``) runs the paper's Flax exactly, for
comparison.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence

from ..errors import ConfigError
from ..planners import MIN_CALL_SECONDS, SubtaskPlanner
from ..planners.fast_downward import FastDownward
from ..results import Attempt, PlanningResult, Status
from ..rules import EMPTY_RULES, RuleSet
from ..task import Task
from .budget import (CAP_FACTOR, CAP_WALL_FACTOR, CAP_WALL_SLACK, FIRST_SHARE, FULL_INSTEAD_MIN_SECONDS, GROWTH,
                     RESERVE_FACTOR, RETRY_GROWTH, RETRY_SHARE, RING_PARTS, SKIP_FACTOR, WALK_SECONDS, WALK_STATES,
                     Budget)
from .context import Context, Cut, timed_out_in_search
from .steps import Complementary, FullTask, Grow, Relaxation, Step, ThresholdDecay, decay_sets

__all__ = ["CAP_FACTOR", "CAP_WALL_FACTOR", "CAP_WALL_SLACK", "CONFIGS", "FIRST_SHARE", "FULL_INSTEAD_MIN_SECONDS",
           "GROWTH", "RESERVE_FACTOR", "RETRY_GROWTH", "RETRY_SHARE", "RING_PARTS", "SKIP_FACTOR", "WALK_SECONDS",
           "WALK_STATES", "Budget", "Complementary", "Context", "Cut", "FullTask", "Grow", "Relaxation", "Step",
           "ThresholdDecay", "configuration", "decay_sets", "run_loop", "timed_out_in_search"]


def configuration(name: str, budget: Budget, recovery: Step | None = None) -> list[Step]:
    """The steps of a configuration; ``recovery`` (Stage 2) goes between Step 1 and Step 2."""
    if name == "pure":
        return [FullTask()]
    if name == "ploi":
        return [ThresholdDecay(None, name="ploi")]
    rec = [recovery] if recovery is not None else []
    if name == "paper":
        return [ThresholdDecay(budget.step1_fraction, full_task=True), *rec, Relaxation(), Complementary(paper=True)]
    if name in ("flax", "full"):
        return [FullTask(only_if_cheap=True, name="pure"),
                ThresholdDecay(budget.step1_fraction, full_task=budget.step1_full_task),
                *rec, Relaxation(), Complementary(), Grow()]
    raise ConfigError(f"unknown config '{name}'; choose one of: {', '.join(CONFIGS)}")


#: ``full`` is ``flax`` with the LLM stages: generated rules, the LLM scorer and recovery (see
#: planner); ``paper`` is the LLM-Flax paper's loop, written as it is there (no cost model)
CONFIGS = ("flax", "ploi", "pure", "full", "paper")


def run_loop(task: Task, *, config: str = "flax",
             scores: Mapping[str, float] | Callable[[], tuple[Mapping[str, float], Sequence[Attempt]]] | None = None,
             rules: RuleSet = EMPTY_RULES, planner: SubtaskPlanner | None = None,
             budget: Budget = Budget(), timeout: float = 60.0, start: float | None = None,
             steps: Sequence[Step] | None = None,
             clock: Callable[[], float] = time.monotonic, preface: Sequence[Attempt] = (),
             full_elsewhere: Callable[[], bool] | None = None,
             stop: Callable[[], bool] | None = None) -> PlanningResult:
    """Run one configuration on ``task`` within ``timeout`` seconds counted from ``start``.

    ``scores`` may be a function returning (scores, attempts): it is called when a step first
    needs scores, and its attempts (object scoring) go into the trace there.  ``preface`` holds
    attempts made before the loop, so they appear in the result's trace and metrics.
    ``full_elsewhere`` and ``stop`` are for a run beside the loop (see :class:`Context`).
    """
    ctx = Context(task=task, given_scores=scores or dict.fromkeys(task.objects, 0.5), rules=rules,
                  planner=planner or FastDownward(), budget=budget,
                  start=clock() if start is None else start, timeout=timeout, clock=clock,
                  attempts=list(preface), aware=config in ("flax", "full"), full_elsewhere=full_elsewhere,
                  stop=stop)
    plan, stage = None, None
    try:
        for step in steps if steps is not None else configuration(config, budget):
            if ctx.time_left() < MIN_CALL_SECONDS or ctx.proven_unsolvable:
                break
            plan = step.run(ctx)
            if plan is not None:
                stage = step.name
                break
    finally:
        ctx.finish()
    seconds = ctx.clock() - ctx.start
    if plan is not None:
        status, message = Status.SOLVED, f"solved by {stage}"
    elif ctx.proven_unsolvable:
        status, message = Status.UNSOLVABLE_PROVEN, f"{ctx.planner.name} proved the full task unsolvable"
    elif ctx.time_left() < MIN_CALL_SECONDS or any(a.status == Status.TIMEOUT for a in ctx.attempts[-1:]):
        status, message = Status.TIMEOUT, f"no plan within {timeout:.1f}s"
    elif ctx.errors:
        status, message = Status.ERROR, ctx.errors[-1]
    else:
        status, message = Status.UNSOLVABLE_INCOMPLETE, "every attempted (pruned) task was unsolvable"
    return PlanningResult(status, plan, stage, tuple(ctx.attempts), seconds, len(task.objects), message,
                          ctx.last_log, rules.source if not rules.empty else "", "",
                          dict(ctx.scores) if ctx.scored else {},
                          plan_cost=ctx.plan_cost if plan is not None else None)
