"""The Flax planning loop: one loop, pluggable steps, one result type.

A configuration is a list of steps run in order on a shared :class:`Context` until one of them
returns a plan that validates on the full task, or time runs out:

* :class:`ThresholdDecay` (Step 1): plan on ``goal objects ∪ {o | s(o) ≥ q}``, q from 0.81
  decayed by γ = 0.9 whenever the pruned task is unsolvable, within a sub-budget (T/6).
* :class:`Relaxation` (Step 2): relaxation rules on the full task give a rough plan (deadline
  T/2) whose objects are merged into the current set.
* :class:`Complementary` (Step 3): complementary rules expand the set; plan with the time left.
* :class:`Fallback`: if that fails with time on the clock, grow the set — neighbours of the
  current set, the next threshold, complementary rules — ending with the full task; never
  return early with time left.
* :class:`FullTask`: plain Fast Downward on the whole task (the ``pure`` configuration).

``pure`` = [FullTask], ``ploi`` = [ThresholdDecay until the full task], ``flax`` = all four.
Step 1 hands on the largest set it *finished* (proven or reported unsolvable), not the one it
timed out on, so Steps 2–3 start from a set Fast Downward can still handle.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field

from .errors import ConfigError
from .planners import MIN_CALL_SECONDS, PlanOutcome, SubtaskPlanner
from .planners.fast_downward import FastDownward
from .results import Attempt, PlanningResult, Status
from .rules import EMPTY_RULES, RuleSet
from .rules.apply import apply_relaxation, complementary_expand
from .task import Task
from .task.validate import check_plan

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Budget:
    """Budget fractions of the total timeout T and the threshold schedule (all parameters)."""

    step1_fraction: float = 1 / 6
    step2_deadline_fraction: float = 1 / 2
    initial_threshold: float = 0.81
    gamma: float = 0.9
    #: Flax lets Step 1's decay reach the full task; by default we leave the full task to the
    #: fallback, so a problem too big for plain FD does not burn T/6 on it before the rules run
    step1_full_task: bool = False

    def __post_init__(self):
        if not 0 < self.step1_fraction <= 1:
            raise ConfigError(f"step1_fraction must be in (0, 1], got {self.step1_fraction}")
        if not 0 < self.step2_deadline_fraction <= 1:
            raise ConfigError(f"step2_deadline_fraction must be in (0, 1], got {self.step2_deadline_fraction}")
        if not 0 < self.gamma < 1:
            raise ConfigError(f"gamma must be in (0, 1), got {self.gamma}")
        if not 0 < self.initial_threshold <= 1:
            raise ConfigError(f"initial_threshold must be in (0, 1], got {self.initial_threshold}")


@dataclass
class Context:
    """What the steps share during one ``solve``."""

    task: Task
    scores: Mapping[str, float]
    rules: RuleSet
    planner: SubtaskPlanner
    budget: Budget
    start: float
    timeout: float
    attempts: list[Attempt] = field(default_factory=list)
    objects: frozenset[str] = frozenset()
    threshold: float = 1.0
    #: object set -> time limit it had (inf when FD finished): a set that timed out is tried
    #: again only with more time than before
    tried: dict[frozenset[str], float] = field(default_factory=dict)
    proven_unsolvable: bool = False
    rough: frozenset[str] = frozenset()  # objects of Step 2's rough plan
    step1_timed_out: frozenset[str] = frozenset()  # the set Step 1 timed out on (what Stage 2 recovery reacts to)
    step2_min_seconds: float = 0.0        # Step 2 runs at least this long, past its deadline if need be
    errors: list[str] = field(default_factory=list)
    last_log: str = ""
    clock: Callable[[], float] = time.monotonic

    @property
    def deadline(self) -> float:
        return self.start + self.timeout

    def at_fraction(self, fraction: float) -> float:
        return min(self.deadline, self.start + fraction * self.timeout)

    def time_left(self, until: float | None = None) -> float:
        return min(until or self.deadline, self.deadline) - self.clock()

    def record(self, stage: str, objects: int, status: Status, seconds: float, detail: str = "",
               llm_seconds: float = 0.0, kept: frozenset[str] | None = None) -> None:
        a = Attempt(stage, objects, status, seconds, detail, llm_seconds, kept)
        self.attempts.append(a)
        log.info("%s: %d/%d objects -> %s in %.2fs%s", stage, objects, len(self.task.objects), status,
                 seconds, f" ({detail})" if detail else "")

    def plan_on(self, stage: str, task: Task, until: float, detail: str = "") -> PlanOutcome:
        """Run the sub-task planner on ``task`` until the absolute time ``until``."""
        t0 = self.clock()
        out = self.planner.solve(task, self.time_left(until))
        self.record(stage, len(task.objects), out.status, self.clock() - t0, detail, kept=frozenset(task.objects))
        if out.status in (Status.ERROR, Status.MEMOUT):
            tail = out.log_tail(15)
            name = self.planner.name
            self.errors.append(f"{stage}: {name} {out.status} (exit code {out.exit_code}):\n{tail}")
            self.last_log = tail
            log.warning("%s: %s %s (exit code %s); last lines of its log:\n%s",
                        stage, name, out.status, out.exit_code, tail)
        return out

    def accept(self, stage: str, steps) -> bool:
        """True if ``steps`` solves the full task; otherwise log and record why not."""
        check = check_plan(self.task, steps)
        if not check:
            self.record(stage, len(self.task.objects), Status.INVALID_PLAN, 0.0, check.message)
            log.error("%s: plan rejected on the full task: %s", stage, check.message)
        return check.valid

    def subtask_attempt(self, stage: str, keep: frozenset[str], until: float, detail: str = ""):
        """Plan on the sub-task over ``keep``; returns (outcome or None if already tried, plan)."""
        sub = self.task.restrict(keep, name_suffix="_pruned")
        kept = frozenset(sub.objects)
        if self.tried.get(kept, -1.0) >= self.time_left(until) - 0.5:
            return None, None
        self.tried[kept] = self.time_left(until)
        out = self.plan_on(stage, sub, until, detail)
        if out.status != Status.TIMEOUT:
            self.tried[kept] = float("inf")
        if out.status == Status.SOLVED and self.accept(stage, out.plan):
            return out, out.plan
        if out.proven and len(kept) == len(self.task.objects):
            self.proven_unsolvable = True
        return out, None


class Step:
    """A step of the loop: returns a validated plan, or None to hand over to the next step."""

    name = "step"

    def run(self, ctx: Context):  # pragma: no cover - interface
        raise NotImplementedError


def decay_sets(task: Task, scores: Mapping[str, float], base: frozenset[str], q: float,
               gamma: float) -> Iterator[tuple[float, frozenset[str]]]:
    """Distinct object sets ``base ∪ {o | s(o) ≥ q}`` for q, qγ, qγ², …, ending with all objects."""
    everything = frozenset(task.objects)
    previous = None
    while True:
        chosen = base | {o for o, s in scores.items() if s >= q and o in task.objects}
        if q < 1e-6:
            chosen = everything
        if chosen != previous:
            yield q, chosen
            previous = chosen
        if chosen == everything:
            return
        q *= gamma


class FullTask(Step):
    name = "pure"

    def run(self, ctx: Context):
        out, plan = ctx.subtask_attempt(self.name, frozenset(ctx.task.objects), ctx.deadline)
        return plan


class ThresholdDecay(Step):
    """Step 1; with ``fraction=None`` it runs to the deadline and ends on the full task (PLOI)."""

    def __init__(self, fraction: float | None = None, name: str = "step1", full_task: bool = True):
        self.fraction = fraction
        self.name = name
        self.full_task = full_task

    def run(self, ctx: Context):
        until = ctx.deadline if self.fraction is None else ctx.at_fraction(self.fraction)
        base = ctx.task.protected_objects
        ctx.objects = frozenset(base)
        ctx.threshold = ctx.budget.initial_threshold
        for q, chosen in decay_sets(ctx.task, ctx.scores, base, ctx.budget.initial_threshold, ctx.budget.gamma):
            if ctx.time_left(until) < MIN_CALL_SECONDS:
                break
            if not self.full_task and len(chosen) == len(ctx.task.objects):
                break  # leave the full task to the fallback, after the rules had their turn
            out, plan = ctx.subtask_attempt(self.name, chosen, until, f"q={q:.3f}")
            if plan is not None:
                return plan
            if out is not None and out.status == Status.TIMEOUT:
                ctx.step1_timed_out = frozenset(chosen)
                break
            ctx.objects, ctx.threshold = chosen, q * ctx.budget.gamma
            if ctx.proven_unsolvable:
                break
        return None


class Relaxation(Step):
    """Step 2: rough plans on relaxed full tasks, one rule level after another."""

    name = "step2"

    def run(self, ctx: Context):
        levels = [lv for lv in ctx.rules.relaxation if lv]
        if not levels:
            ctx.record(self.name, len(ctx.objects), Status.SKIPPED, 0.0, "no relaxation rules")
            return None
        until = max(ctx.at_fraction(ctx.budget.step2_deadline_fraction),
                    min(ctx.deadline, ctx.clock() + ctx.step2_min_seconds))
        for n, level in enumerate(levels):
            if ctx.time_left(until) < MIN_CALL_SECONDS:
                break
            relaxed = apply_relaxation(ctx.task, level)
            out = ctx.plan_on(self.name, relaxed.task, until,
                              f"level {n}, {len(relaxed.removed)} objects relaxed away")
            if out.status == Status.SOLVED:
                if not check_plan(ctx.task, out.plan).valid:
                    rough = frozenset({a for step in out.plan for a in step[1:]} & ctx.task.objects.keys())
                    ctx.rough = rough
                    ctx.objects = ctx.objects | rough
                    return None
                return out.plan  # the rough plan happens to solve the real task
            if out.status == Status.TIMEOUT:
                break
        return None


class Complementary(Step):
    """Step 3: expand with complementary rules and plan.

    Flax plans on ``Comp(O1 ∪ rough)``.  When there is a rough plan, ``Comp(goal ∪ rough)`` is
    tried first: it is much smaller than O1 on large problems, so it fails or succeeds fast (a
    pruned task that is unsolvable can take FD long to prove so).  Every attempt but the last
    of the loop gets at most half of the time left.
    """

    name = "step3"

    def run(self, ctx: Context):
        full = complementary_expand(ctx.task, ctx.objects, ctx.rules.complementary)
        candidates = []
        if ctx.rough:
            small = complementary_expand(ctx.task, ctx.task.protected_objects | ctx.rough, ctx.rules.complementary)
            if small != full:
                candidates.append(small)
        candidates.append(full)
        ctx.objects = full
        for keep in candidates:
            until = ctx.clock() + ctx.time_left() / 2 if len(keep) < len(ctx.task.objects) else ctx.deadline
            out, plan = ctx.subtask_attempt(self.name, keep, until)
            if plan is not None:
                return plan
            if out is None:
                ctx.record(self.name, len(keep), Status.SKIPPED, 0.0, "same object set already tried")
        return None


class Fallback(Step):
    """Use the time left, growing the set until it is the full task.

    Each round adds the current set's neighbours (objects sharing an initial fact with a member:
    in MazeNamo the cells around the path and what stands on them) and the objects whose score
    reaches the next threshold, then applies the complementary rules.  When Step 3's set was
    too tight (a cleared cell needs room to put the box), one ring is usually enough, and a
    few rounds reach the full task.
    """

    name = "fallback"

    def run(self, ctx: Context):
        if ctx.proven_unsolvable:
            return None
        everything = frozenset(ctx.task.objects)
        current, q = frozenset(ctx.objects) | ctx.task.protected_objects, ctx.threshold
        while ctx.time_left() >= MIN_CALL_SECONDS:
            grown = current | ctx.task.neighbours(current)
            grown |= {o for o, s in ctx.scores.items() if s >= q and o in everything}
            grown = complementary_expand(ctx.task, grown, ctx.rules.complementary)
            if grown == current:
                grown = everything
            # a pruned task may be unsolvable and slow to prove so: it gets at most half of
            # the time left, so the full task always keeps a share
            until = ctx.deadline if grown == everything else ctx.clock() + ctx.time_left() / 2
            out, plan = ctx.subtask_attempt(self.name, grown, until, f"q={q:.3f}")
            if plan is not None:
                return plan
            if ctx.proven_unsolvable or grown == everything:
                break
            if out is not None and out.status == Status.TIMEOUT:
                grown = everything  # larger pruned tasks would only be slower: go to the full task
            current, q = grown, q * ctx.budget.gamma
        return None


def configuration(name: str, budget: Budget, recovery: Step | None = None) -> list[Step]:
    """The steps of a configuration; ``recovery`` (Stage 2) goes between Step 1 and Step 2."""
    if name == "pure":
        return [FullTask()]
    if name == "ploi":
        return [ThresholdDecay(None, name="ploi")]
    if name in ("flax", "full"):
        return [ThresholdDecay(budget.step1_fraction, full_task=budget.step1_full_task),
                *([recovery] if recovery is not None else []), Relaxation(), Complementary(), Fallback()]
    raise ConfigError(f"unknown config '{name}'; choose one of: {', '.join(CONFIGS)}")


#: ``full`` is ``flax`` with the LLM stages: generated rules, the LLM scorer and recovery (see planner)
CONFIGS = ("flax", "ploi", "pure", "full")


def run_loop(task: Task, *, config: str = "flax", scores: Mapping[str, float] | None = None,
             rules: RuleSet = EMPTY_RULES, planner: SubtaskPlanner | None = None,
             budget: Budget = Budget(), timeout: float = 60.0, start: float | None = None,
             steps: Sequence[Step] | None = None,
             clock: Callable[[], float] = time.monotonic, preface: Sequence[Attempt] = ()) -> PlanningResult:
    """Run one configuration on ``task`` within ``timeout`` seconds counted from ``start``.

    ``preface`` holds attempts made before the loop (object scoring), so they appear in the
    result's trace and metrics.
    """
    ctx = Context(task=task, scores=scores or dict.fromkeys(task.objects, 0.5), rules=rules,
                  planner=planner or FastDownward(), budget=budget,
                  start=clock() if start is None else start, timeout=timeout, clock=clock,
                  attempts=list(preface))
    plan, stage = None, None
    for step in steps if steps is not None else configuration(config, budget):
        if ctx.time_left() < MIN_CALL_SECONDS or ctx.proven_unsolvable:
            break
        plan = step.run(ctx)
        if plan is not None:
            stage = step.name
            break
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
                          ctx.last_log, rules.source if not rules.empty else "", "", dict(ctx.scores))
