"""What the loop's steps share during one ``solve`` (:class:`Context`): the time, the tried sets, the
cost model's advice and the calls to the sub-task planner, each recorded as an attempt."""

from __future__ import annotations

import dataclasses
import logging
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from ..errors import UnsupportedProblemError
from ..planners import MIN_CALL_SECONDS, PlanOutcome, SubtaskPlanner, cpu_cap
from ..planners.cost import CostModel
from ..planners.fast_downward import COMPANION, LEAD, MAIN, RACE
from ..planners.gate import PausableCall
from ..results import Attempt, Status
from ..rules import RuleSet
from ..task import Task
from ..task.explore import border_objects, explore
from ..task.instantiate import GroundingTimeout
from ..task.relaxed import missing_objects
from ..task.validate import check_plan
from .budget import (CAP_FACTOR, CAP_WALL_FACTOR, CAP_WALL_SLACK, FULL_INSTEAD_MIN_SECONDS, RESERVE_FACTOR,
                     RETRY_GROWTH, RETRY_SHARE, SKIP_FACTOR, WALK_SECONDS, WALK_STATES, Budget)

log = logging.getLogger(__package__)  # the loop's one logger, as before its modules were split


#: the outcome of a call that was not made because it was predicted not to finish
_SKIPPED = PlanOutcome(Status.SKIPPED, None, 0.0, None, "")


@dataclass
class Cut:
    """A pruned set whose call was cut in its search (``Budget.cut_retries``)."""

    #: the seconds its last call had (CPU seconds when it was CPU-capped)
    limit: float
    #: the further tries it has had
    retries: int = 0


@dataclass
class Context:
    """What the steps share during one ``solve``."""

    task: Task
    #: object scores, or a function that makes them (with the attempts to record for it): called
    #: on first use, so a task solved before any step needs scores never pays for scoring
    given_scores: Mapping[str, float] | Callable[[], tuple[Mapping[str, float], Sequence[Attempt]]]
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
    rough_order: tuple[str, ...] = ()  # the same, in the order the rough plan first uses them
    relaxed_away: frozenset[str] = frozenset()  # the objects the relaxation that gave it removed
    step1_timed_out: frozenset[str] = frozenset()  # the set Step 1 timed out on (what Stage 2 recovery reacts to)
    step2_min_seconds: float = 0.0        # Step 2 runs at least this long, past its deadline if need be
    errors: list[str] = field(default_factory=list)
    last_log: str = ""
    plan_cost: float | None = None  # the accepted plan's cost (tasks with action costs)
    clock: Callable[[], float] = time.monotonic
    #: our cost-aware loop (False: the paper's, which plans every set it meets with the time there is)
    aware: bool = True
    cost: CostModel | None = None
    #: the last pruned set tried, and how its attempt ended
    last: frozenset[str] = frozenset()
    last_outcome: PlanOutcome | None = None
    #: True while another process plans on the full task beside the loop (``parallel``): the loop
    #: then keeps no time for the full task and makes no full-task attempt of its own
    full_elsewhere: Callable[[], bool] | None = None
    #: True once the loop must end (the run beside it has answered): no time is left from then on
    stop: Callable[[], bool] | None = None
    #: pruned sets in a row whose call timed out in search (see ``Budget.search_bound_full``)
    search_timeouts: int = 0
    #: objects of the last pruned set that timed out in search (``Budget.search_bound_carry``)
    search_timeout_size: int = 0
    #: True once the full task had its share after search time-outs (``Budget.search_bound_share``)
    #: and timed out: no time is kept for it from then on
    full_share_spent: bool = False
    #: the full task's one call when it is resumed (``Budget.full_task_resume``), and what makes it
    full_run: PausableCall | None = None
    pausable: Callable[..., PausableCall] = PausableCall
    #: True when the last call ``plan_on`` made was a turn of the paused full task that ended paused
    paused: bool = False
    #: the attempt of the full task's last turn that ended paused (it gets the call's costs at the end)
    paused_turn: int | None = None
    #: pruned sets whose last call was cut in its search, and what it had (``Budget.cut_retries``)
    cut: dict[frozenset[str], Cut] = field(default_factory=dict)
    #: True once a border walk was made (``Budget.border_walk``: one per problem)
    walked: bool = False
    _missing: dict[frozenset[str], frozenset[str]] = field(default_factory=dict)

    def __post_init__(self):
        if self.cost is None:
            priors = getattr(self.planner, "cost_priors", None)  # a planner of a test may lack the hook
            self.cost = CostModel(self.task, **(priors(self.task) if priors else {}), strict=self.budget.cost_strict,
                                  proofs_apart=self.budget.cost_proofs_apart)

    @property
    def deadline(self) -> float:
        return self.start + self.timeout

    @property
    def everything(self) -> frozenset[str]:
        return frozenset(self.task.objects)

    def at_fraction(self, fraction: float) -> float:
        return min(self.deadline, self.start + fraction * self.timeout)

    def time_left(self, until: float | None = None) -> float:
        if self.stop is not None and self.stop():
            return 0.0
        return min(until or self.deadline, self.deadline) - self.clock()

    def full_is_elsewhere(self) -> bool:
        return self.full_elsewhere is not None and self.full_elsewhere()

    def resumes_full(self) -> bool:
        """True when full-task attempts resume one paused call (``Budget.full_task_resume``)."""
        return self.aware and self.budget.full_task_resume and getattr(self.planner, "stoppable", False) \
            and not self.full_is_elsewhere() and not (self.full_run is not None and self.full_run.done)

    def finish(self) -> None:
        """End what the loop left running (the paused full task); its processes are gone after.
        A paused call's costs are known only at its end: its last turn's attempt gets them."""
        run = self.full_run
        if run is None:
            return
        ended_here = not run.done  # else the turn it ended in has its costs already
        run.finish()
        out, i = run.outcome, self.paused_turn
        if ended_here and out is not None and i is not None:
            self.attempts[i] = dataclasses.replace(
                self.attempts[i], detail=self.attempts[i].detail + "; ended unfinished when the loop ended",
                ground_operators=out.ground_operators, translate_seconds=out.translate_seconds,
                search_seconds=out.search_seconds)

    # ------------------------------------------------------------------ the cost model's advice
    def full_reserve(self) -> float:
        """Seconds kept for the full task: its predicted cost (with a margin) when that fits in the
        time left, else nothing (then it only gets what is left at the end)."""
        if not self.aware or self.tried.get(self.everything) == float("inf") or self.full_is_elsewhere() \
                or self.full_share_spent:
            return 0.0
        need = RESERVE_FACTOR * self.cost.predict(self.everything)
        return need if need <= self.time_left() else 0.0

    def _dominated(self, kept: frozenset[str]) -> bool:
        """True when planning on ``kept`` would cost nearly what the full task costs
        (``Budget.full_instead_share``), the full task has not had its chance, it fits in the time
        left and no other process plans it: then the full task is the better call."""
        if not self.aware or self.full_is_elsewhere() or self.everything in self.tried:
            return False
        full = self.cost.predict(self.everything)
        base = self.cost.start_up  # paid by every call: small sets are not "nearly the full task" by it
        return (RESERVE_FACTOR * full <= self.time_left() and full - base >= FULL_INSTEAD_MIN_SECONDS
                and self.cost.predict(kept) - base >= self.budget.full_instead_share * (full - base))

    def search_bound(self) -> bool:
        """True when the last pruned sets timed out in search (``Budget.search_bound_full``) and
        the full task, not planned elsewhere and not yet tried with the time left now (a first
        short try of a task predicted cheap does not count), is predicted to fit in that time."""
        if not (self.aware and self.budget.search_bound_full and self.search_timeouts >= self.budget.search_bound_run):
            return False
        if self.tried.get(self.everything, -1.0) >= self.time_left() - 0.5:
            return False
        need = self.full_reserve()  # > 0: predicted to fit, and not planned elsewhere
        return need > 0 and self.budget.search_bound_room * need <= self.time_left()

    def pruned_cap(self, keep: frozenset[str]) -> float:
        """The cap of a pruned call on ``keep``: CAP_FACTOR times its predicted seconds, at least
        ``Budget.cap_min`` (and, with ``Budget.search_sized_caps``, RETRY_GROWTH times what it
        would take with a search as long as the cut calls' were)."""
        cap = max(self.budget.cap_min, CAP_FACTOR * self.cost.predict(keep))
        if self.budget.search_sized_caps:
            searching = self.cost.predict_searching(keep)
            if searching is not None:
                cap = max(cap, RETRY_GROWTH * searching)
        return cap

    def pruned_until(self, until: float) -> float:
        """``until`` for a pruned call: not into the time kept for the full task."""
        return min(until, self.deadline - self.full_reserve()) if self.aware else until

    def pruned_left(self) -> float:
        """The seconds left for pruned sets: up to the time kept for the full task."""
        return self.time_left(self.pruned_until(self.deadline))

    def share_cap(self, keep: frozenset[str], share: float) -> float:
        """The cap of a pruned call on ``keep`` that gets at least ``share`` of :meth:`pruned_left`."""
        return max(self.pruned_cap(keep), share * self.pruned_left())

    def missing(self, keep: frozenset[str]) -> frozenset[str]:
        """The excluded objects a relaxed plan of the full task needs (cached per set)."""
        if keep not in self._missing:
            limit = max(0.1, min(2.0, self.time_left() / 10))
            self._missing[keep] = missing_objects(self.task, keep, limit)[0]
        return self._missing[keep]

    # ------------------------------------------------------------------ attempts
    def record(self, stage: str, objects: int, status: Status, seconds: float, detail: str = "",
               llm_seconds: float = 0.0, kept: frozenset[str] | None = None,
               outcome: PlanOutcome | None = None) -> None:
        costs = {} if outcome is None else {"ground_operators": outcome.ground_operators,
                                            "translate_seconds": outcome.translate_seconds,
                                            "search_seconds": outcome.search_seconds}
        a = Attempt(stage, objects, status, seconds, detail, llm_seconds, **costs, kept=kept)
        self.attempts.append(a)
        log.info("%s: %d/%d objects -> %s in %.2fs%s%s", stage, objects, len(self.task.objects), status,
                 seconds, f" ({detail})" if detail else "", a.cost_text())

    def searches(self, full: bool) -> str | None:
        """Which searches a call of a planner with a companion search runs (None: the planner has
        none): on a pruned set both, raced (a small set the main search cannot settle in its cap
        is often one whose state space the companion exhausts at once); on the full task the main
        search alone (where the companion would slow the search that has to solve the problem), or
        with a lead search (``fd_lead``) that search first for its share, then the main one."""
        if full and getattr(self.planner, "leads", False):
            return LEAD
        if not getattr(self.planner, "races", False):
            return None
        return MAIN if full else RACE

    def plan_on(self, stage: str, task: Task, until: float, detail: str = "",
                cpu: float | None = None) -> PlanOutcome:
        """Run the sub-task planner on ``task`` until the absolute time ``until``, and until its
        processes have used ``cpu`` CPU seconds when that is given (:mod:`~up_llmflax.planners.cpu_cap`)."""
        t0 = self.clock()
        limit = self.time_left(until)
        self.paused = False
        full = len(task.objects) == len(self.task.objects)
        searches = self.searches(full)
        options = {} if searches is None else {"searches": searches}
        if limit < MIN_CALL_SECONDS:  # a planner is never handed a limit it cannot start with
            out = PlanOutcome(Status.TIMEOUT, None, 0.0, None, "not started: no time left")
        elif full and self.resumes_full():
            if self.full_run is None:  # its hard limit is the deadline: it only runs in its turns
                self.full_run = self.pausable(self.planner, task, self.time_left(), clock=self.clock,
                                              **({"options": options} if options else {}))
            run = self.full_run
            out = run.run_for(limit)
            self.paused = not run.done
            if self.paused:
                detail = (f"{detail}; " if detail else "") + out.log
            elif run.slices > 1:
                detail = (f"{detail}; " if detail else "") + (
                    f"ended in its turn {run.slices}, {run.given:.1f}s given in all")
        else:
            with cpu_cap.capped(cpu) as cap:
                out = self.planner.solve(task, limit, **options)
            if cap is not None and cap.reached and out.status == Status.TIMEOUT:
                detail = (f"{detail}; " if detail else "") + f"its CPU cap of {cpu:.1f}s reached"
        if searches == RACE and out.settled_by == COMPANION and out.status in (Status.SOLVED, Status.UNSOLVABLE_PROVEN):
            detail = (f"{detail}; " if detail else "") + "settled by the companion search"
        elif searches == LEAD and out.settled_by == LEAD:
            detail = (f"{detail}; " if detail else "") + "settled by the lead search"
        self.record(stage, len(task.objects), out.status, self.clock() - t0, detail, kept=frozenset(task.objects),
                    outcome=out)
        if self.paused:
            self.paused_turn = len(self.attempts) - 1
        if out.status in (Status.ERROR, Status.MEMOUT):
            tail = out.log_tail(15)
            name = self.planner.name
            self.errors.append(f"{stage}: {name} {out.status} (exit code {out.exit_code}):\n{tail}")
            self.last_log = tail
            log.warning("%s: %s %s (exit code %s); last lines of its log:\n%s",
                        stage, name, out.status, out.exit_code, tail)
        return out

    @property
    def scores(self) -> Mapping[str, float]:
        if callable(self.given_scores):
            values, attempts = self.given_scores()
            self.attempts.extend(attempts)
            self.given_scores = values or dict.fromkeys(self.task.objects, 0.5)
        return self.given_scores

    @property
    def scored(self) -> bool:
        """True once the scores exist (a lazy scorer has run)."""
        return not callable(self.given_scores)

    def accept(self, stage: str, steps) -> bool:
        """True if ``steps`` solves the full task; otherwise log and record why not."""
        check = check_plan(self.task, steps)
        self.plan_cost = check.cost
        if not check:
            self.record(stage, len(self.task.objects), Status.INVALID_PLAN, 0.0, check.message)
            log.error("%s: plan rejected on the full task: %s", stage, check.message)
        return check.valid

    def subtask_attempt(self, stage: str, keep: frozenset[str], until: float, detail: str = "",
                        cap_seconds: float | None = None, aside: bool = False):
        """Plan on the sub-task over ``keep``; returns (outcome, plan): the outcome is None when the
        set was already tried with as much time, ``SKIPPED`` when it is predicted not to finish.
        ``cap_seconds`` replaces a pruned call's cap; a set tried ``aside`` (a cut set's next try,
        :meth:`retry_cut`, or Step 3's room) is not the loop's last set (Grow grows from the set
        before it)."""
        sub = self.task.restrict(keep, name_suffix="_pruned")
        kept = frozenset(sub.objects)
        full = len(kept) == len(self.task.objects)
        if not full and self._dominated(kept):
            predicted = self.cost.predict(kept)
            detail = (f"{detail}, " if detail else "") + (
                f"the full task instead of {len(kept)} objects predicted {predicted:.1f}s of its "
                f"{self.cost.predict(self.everything):.1f}s")
            sub, kept, full, until = self.task, self.everything, True, self.deadline
        if full and self.full_is_elsewhere():
            self.record(stage, len(kept), Status.SKIPPED, 0.0, "the full task runs beside the loop")
            return _SKIPPED, None
        cpu = None
        if not full:
            until = self.pruned_until(until)
        resumed = full and self.full_run is not None and self.resumes_full()
        if self.tried.get(kept, -1.0) >= self.time_left(until) - 0.5 and not resumed:
            return None, None  # (a paused full task goes on from where it was: never the same call again)
        if self.aware:
            predicted = self.cost.predict(kept)
            available = self.time_left(until)
            if not full and predicted > SKIP_FACTOR * available:
                self.record(stage, len(kept), Status.SKIPPED, 0.0,
                            f"predicted {predicted:.1f}s > {available:.1f}s it would get")
                self.tried[kept] = available
                return _SKIPPED, None
            if not full:
                cap = self.pruned_cap(kept) if cap_seconds is None else cap_seconds
                if self.budget.cpu_caps and cpu_cap.available():
                    cpu = cap
                    until = min(until, self.clock() + CAP_WALL_FACTOR * cap + CAP_WALL_SLACK)
                else:
                    until = min(until, self.clock() + cap)
            detail = f"{detail}, " if detail else ""
            detail += f"predicted {predicted:.1f}s"
        limit = self.time_left(until)
        if cpu is not None:
            limit = min(limit, cpu)  # what the call had: a set is tried again only with more
        self.tried[kept] = limit
        out = self.plan_on(stage, sub, until, detail, cpu=cpu)
        if self.aware and self.clock() < self.deadline and not self.paused:
            # only a loop that predicts learns, and only while it can still use what it learns:
            # the estimate of a set never predicted (the full task in `pure`) costs seconds
            self.cost.observe(kept, out, limit)
        if out.status != Status.TIMEOUT:
            self.tried[kept] = float("inf")
        if not full:
            if not aside:
                self.last, self.last_outcome = kept, out
            if self.aware and timed_out_in_search(out):
                self.cut[kept] = Cut(limit, self.cut[kept].retries if kept in self.cut else 0)
            else:
                self.cut.pop(kept, None)
            if timed_out_in_search(out):
                if (out.search_seconds or 0.0) >= self.budget.search_bound_min:
                    self.search_timeouts, self.search_timeout_size = self.search_timeouts + 1, len(kept)
            elif not (self.budget.search_bound_carry and out.proven and len(kept) < self.search_timeout_size):
                self.search_timeouts = 0
        if out.status == Status.SOLVED and self.accept(stage, out.plan):
            return out, out.plan
        if out.proven and full:
            self.proven_unsolvable = True
        return out, None


    # ------------------------------------------------------------------ border walk
    def border_walk(self, stage: str, keep: frozenset[str], until: float):
        """From the pruned set ``keep`` (proven unsolvable), grow the set by what its own states
        say it lacks (``Budget.border_walk``), until a set has a plan or ``until``; returns the plan
        or None.  Each set's reachable states are enumerated (:func:`~up_llmflax.task.explore.explore`): a
        plan found there is checked on the full task and returned; an exhausted search proves the
        set unsolvable, and the cheaper half of its border objects
        (:func:`~up_llmflax.task.explore.border_objects`) is added.  The walk ends at a set with more states
        than the exploration's bound: the planner could settle it only at a cost (lama cannot
        prove a MazeNamo set with a few movable boxes unsolvable in seconds), and the loop's own
        sets go on from there.  One walk per problem, in half the time left until ``until``."""
        if not (self.aware and self.budget.border_walk and self.task.strips) or self.walked:
            return None
        self.walked = True
        until = self.pruned_until(until)
        until = self.clock() + self.time_left(until) / 2
        current = frozenset(self.task.restrict(keep).objects)
        while self.time_left(until) >= MIN_CALL_SECONDS:
            sub = self.task.restrict(current, name_suffix="_pruned")
            seconds = min(WALK_SECONDS, self.time_left(until) / 2)
            try:
                e = explore(sub, WALK_STATES, seconds)
            except (UnsupportedProblemError, GroundingTimeout):
                return None
            how = f"border walk: {e.states} states explored" + ("" if e.exhausted or e.plan else ", not all")
            if e.plan is not None:
                self.record(stage, len(current), Status.SOLVED, e.seconds, how, kept=current)
                self.tried[current] = float("inf")
                return e.plan if self.accept(stage, e.plan) else None
            if e.exhausted:
                self.record(stage, len(current), Status.UNSOLVABLE_PROVEN, e.seconds, how, kept=current)
                self.tried[current] = float("inf")
            else:  # past what the walk settles cheaply: the loop's own sets take over
                self.record(stage, len(current), Status.TIMEOUT, e.seconds, how, kept=current)
                return None
            try:
                border = border_objects(self.task, current, e.reached, deadline=time.monotonic() + self.time_left(until))
            except GroundingTimeout:
                return None
            if not border:
                return None
            median = statistics.median(border.values())
            current = current | {o for o, added in border.items() if added <= median}
        return None

    # ------------------------------------------------------------------ cut sets
    def retry_seconds(self, keep: frozenset[str]) -> float:
        """What the next try of the cut set ``keep`` gets (``Budget.cut_retries``)."""
        return RETRY_GROWTH * max(self.cut[keep].limit, self.budget.cap_min)

    def retry_due(self, move: float, exclude: frozenset[str] = frozenset()) -> frozenset[str] | None:
        """The cut set to try again before a call worth ``move`` seconds: the largest one with
        tries left whose next try gets no more than RETRY_SHARE of that and half the time left for
        pruned sets; None when there is none (``Budget.cut_retries``)."""
        if not self.aware or self.budget.cut_retries <= 0 or not self.cut:
            return None
        room = self.pruned_left() / 2
        due = [s for s, c in self.cut.items()
               if s != exclude and c.retries < self.budget.cut_retries
               and self.retry_seconds(s) <= min(RETRY_SHARE * move, room)]
        return max(due, key=len) if due else None

    def retry_cut(self, stage: str, keep: frozenset[str]):
        """The next try of the cut set ``keep``, with RETRY_GROWTH times the time its last call had."""
        cut = self.cut[keep]
        seconds = self.retry_seconds(keep)
        cut.retries += 1
        return self.subtask_attempt(stage, keep, self.deadline,
                                    f"try {cut.retries + 1} of a set cut after {cut.limit:.1f}s, {seconds:.1f}s now",
                                    cap_seconds=seconds, aside=True)


def timed_out_in_search(out: PlanOutcome) -> bool:
    """True when a call timed out after its translation, in a search that took most of the call."""
    return (out.status == Status.TIMEOUT and out.ground_operators is not None and out.search_seconds is not None
            and out.search_seconds >= (out.translate_seconds or 0.0))
