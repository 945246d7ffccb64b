"""The loop's steps: plain planning on the full task, Step 1's threshold decay, Step 2's relaxation,
Step 3's complementary expansion with the relaxation's room, and our Grow; each runs on the shared
:class:`~.context.Context` and returns a validated plan or None."""

from __future__ import annotations

import logging
from collections.abc import Iterator, Mapping

from ..planners import MIN_CALL_SECONDS, PlanOutcome
from ..results import Status
from ..rules.apply import apply_relaxation, complementary_expand
from ..task import Task
from ..task.validate import check_plan
from .budget import CAP_FACTOR, FIRST_SHARE, GROWTH, RESERVE_FACTOR, RING_PARTS
from .context import Context, timed_out_in_search

log = logging.getLogger(__package__)  # the loop's one logger, as before its modules were split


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


def _worth(ctx: Context, bigger: frozenset[str], last: frozenset[str]) -> bool:
    """A larger set is worth a call after ``last`` when it at least doubles the predicted cost, or
    adds a tenth more objects (small sets cost the planner's start-up whatever their size)."""
    if not last:
        return True
    return len(bigger) >= 1.1 * len(last) + 1 or ctx.cost.predict(bigger) >= GROWTH * ctx.cost.predict(last)


class FullTask(Step):
    """Plain planning on the whole task; with ``only_if_cheap`` (ours, first) only when it is
    predicted to take under a second and a tenth of T."""

    name = "pure"

    def __init__(self, only_if_cheap: bool = False, name: str = "pure"):
        self.only_if_cheap = only_if_cheap
        self.name = name

    def run(self, ctx: Context):
        if self.only_if_cheap:
            return cheap_full_try(ctx, self.name)
        out, plan = ctx.subtask_attempt(self.name, ctx.everything, ctx.deadline)
        return plan


def cheap_full_try(ctx: Context, stage: str, share: float | None = None):
    """A short try of the full task; a plan or None.  Without ``share`` (the first try) when it
    is predicted to take under ``Budget.full_first_seconds`` and FIRST_SHARE of T, the operator
    estimate taken at its word (no call has calibrated it yet), with CAP_FACTOR times that
    prediction.  With ``share``, when its calibrated prediction is at most that share of the time
    left and it has not been tried, with RESERVE_FACTOR times it (at most that share).  Either
    limit is at least ``Budget.cap_min``: a first try, not the last (with
    ``Budget.full_task_resume`` a later full-task attempt goes on from it)."""
    if not ctx.aware or (share is not None and (ctx.everything in ctx.tried or ctx.full_is_elsewhere())):
        return None
    predicted = ctx.cost.predict(ctx.everything, pessimistic=share is None)
    bound = min(ctx.budget.full_first_seconds, FIRST_SHARE * ctx.timeout) if share is None else share * ctx.time_left()
    if predicted > bound:
        log.debug("%s: the full task predicted %.1fs (above %.1fs): no short try of it", stage, predicted, bound)
        return None
    if share is None:
        limit = max(ctx.budget.cap_min, CAP_FACTOR * predicted)
    else:  # calibrated, so a smaller margin: the full task's reserve
        limit = min(max(ctx.budget.cap_min, RESERVE_FACTOR * predicted), bound)
    _, plan = ctx.subtask_attempt(stage, ctx.everything, min(ctx.deadline, ctx.clock() + limit),
                                  "" if share is None else "the full task, cheap by the calls so far, before the room")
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
        for n, (q, chosen) in enumerate(decay_sets(ctx.task, ctx.scores, base, ctx.budget.initial_threshold,
                                                    ctx.budget.gamma)):
            if ctx.time_left(until) < MIN_CALL_SECONDS:
                break
            if not self.full_task and len(chosen) == len(ctx.task.objects):
                if n == 0 and ctx.full_reserve() > 0:
                    # every object scores above the first threshold: the scores leave nothing to
                    # prune, and the full task is predicted to fit, so it is planned now (FreeCell:
                    # every card goes home) rather than after smaller sets the scores advise against
                    out, plan = ctx.subtask_attempt(self.name, chosen, ctx.deadline,
                                                    f"q={q:.3f}: every object scores above it")
                    return plan
                break  # leave the full task to the fallback, after the rules had their turn
            if ctx.aware and len(chosen) < len(ctx.task.objects) and not _worth(ctx, chosen, ctx.last):
                continue  # a coarser step: this set would cost hardly more than the last one
            out, plan = ctx.subtask_attempt(self.name, chosen, until, f"q={q:.3f}")
            if plan is not None:
                return plan
            if out is not None and out.status in (Status.TIMEOUT, Status.SKIPPED):
                ctx.step1_timed_out = frozenset(chosen)  # too big to finish in Step 1 (what recovery reacts to)
                break
            ctx.objects, ctx.threshold = chosen, q * ctx.budget.gamma
            if ctx.proven_unsolvable:
                break
            if ctx.aware and out is not None and out.relaxed_unsolvable:
                plan = self._diagnosed(ctx, chosen, until)
                if plan is not None:
                    return plan
            elif out is not None and out.proven:
                plan = ctx.border_walk(self.name, chosen, until)  # the first such set only
                if plan is not None:
                    return plan
        return None

    def _diagnosed(self, ctx: Context, chosen: frozenset[str], until: float):
        """After a relaxed-unsolvable set: the set with the objects the relaxed goal needs."""
        missing = ctx.missing(frozenset(ctx.task.restrict(chosen).objects))
        if not missing:
            return None
        keep = chosen | missing
        out, plan = ctx.subtask_attempt(self.name, keep, until, f"diagnosis: +{len(missing)} objects")
        if out is not None and out.status not in (Status.TIMEOUT, Status.SKIPPED):
            ctx.objects = keep
        return plan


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
            out = ctx.plan_on(self.name, relaxed.task, ctx.pruned_until(until),
                              f"level {n}, {len(relaxed.removed)} objects relaxed away")
            if out.status == Status.SOLVED:
                if not check_plan(ctx.task, out.plan).valid:
                    order = tuple(dict.fromkeys(a for step in out.plan for a in step[1:] if a in ctx.task.objects))
                    ctx.rough, ctx.rough_order, ctx.relaxed_away = frozenset(order), order, relaxed.removed
                    ctx.objects = ctx.objects | ctx.rough
                    return None
                return out.plan  # the rough plan happens to solve the real task
            if out.status == Status.TIMEOUT:
                break
        return None


class Complementary(Step):
    """Step 3: expand with complementary rules and plan.

    Flax plans on ``Comp(O1 ∪ rough)`` with the time left (``paper=True``).  Ours tries
    ``Comp(goal ∪ rough)`` first when there is a rough plan: it is much smaller than O1 on large
    problems, so it fails or succeeds fast; every attempt but the last gets at most half of the
    time left.
    """

    name = "step3"

    def __init__(self, paper: bool = False):
        self.paper = paper

    def run(self, ctx: Context):
        full = complementary_expand(ctx.task, ctx.objects, ctx.rules.complementary)
        candidates = []
        # the rough plan's objects with their complementary ones: Step 3's first set, and what the
        # room brings back
        small = complementary_expand(ctx.task, ctx.task.protected_objects | ctx.rough, ctx.rules.complementary) \
            if ctx.rough else frozenset()
        if ctx.rough and not self.paper and small != full:
            candidates.append(small)
        candidates.append(full)
        ctx.objects = full
        for n, keep in enumerate(candidates):
            last = n == len(candidates) - 1
            until = ctx.deadline if last or len(keep) == len(ctx.task.objects) else ctx.clock() + ctx.time_left() / 2
            if ctx.aware and not last and len(keep) < len(ctx.task.objects):
                until = ctx.pruned_until(until)
            out, plan = ctx.subtask_attempt(self.name, keep, until)
            if plan is not None:
                return plan
            if out is None:
                ctx.record(self.name, len(keep), Status.SKIPPED, 0.0, "same object set already tried")
            if out is not None and out.proven and not out.relaxed_unsolvable and len(keep) < len(ctx.task.objects):
                plan = ctx.border_walk(self.name, keep, ctx.deadline)
                if plan is not None:
                    return plan
            if ctx.aware and out is not None and out.status != Status.SKIPPED:
                break  # the first failure hands over to Grow (after the room, when it is on)
        return self._room(ctx, keep, small)

    def _room(self, ctx: Context, tried: frozenset[str], needed: frozenset[str]):
        """The relaxation's room (``Budget.room_share``) after the set ``tried`` failed: the objects
        the relaxation kept with ``needed`` (the rough plan's, with their complementary ones); a plan or None.
        With ``Budget.room_walls`` what the relaxation kept is tried alone first."""
        if not (ctx.aware and ctx.budget.room_share > 0 and ctx.rough and ctx.relaxed_away) or ctx.proven_unsolvable:
            return None
        walls = ctx.everything - ctx.relaxed_away
        keep = walls | needed
        if keep == ctx.everything or len(keep) <= len(tried):
            return None
        walls_out = None
        if ctx.budget.room_walls and walls != keep and not walls <= tried:
            # what the relaxation kept, alone: the objects it removed stand still (in SokomindPlus
            # every box off the goal is a wall), so only the goal's objects move and the search is small
            cap = ctx.share_cap(walls, ctx.budget.walls_share)
            walls_out, plan = ctx.subtask_attempt(self.name, walls, ctx.deadline,
                                                  f"the relaxation's kept objects, {len(ctx.relaxed_away)} objects left as they are",
                                                  cap_seconds=cap, aside=True)
            if plan is not None:
                return plan
        if ctx.budget.full_again_share > 0 and not ctx.proven_unsolvable:
            # the calls so far calibrated the cost model: a full task that looks cheap now goes
            # before the ladder and the room, whose searches can take seconds
            plan = cheap_full_try(ctx, self.name, ctx.budget.full_again_share)
            if plan is not None:
                return plan
        if walls_out is not None and walls_out.proven:
            # only above a settled set: where its search was cut, more objects that move make it harder
            plan = self._ladder(ctx, walls, keep)
            if plan is not None:
                return plan
        cap = ctx.share_cap(keep, ctx.budget.room_share)
        _, plan = ctx.subtask_attempt(self.name, keep, ctx.deadline,
                                      f"the relaxation's room, {len(ctx.relaxed_away - needed)} objects left as they are",
                                      cap_seconds=cap, aside=True)
        return plan

    @staticmethod
    def rungs(ctx: Context, walls: frozenset[str], room: frozenset[str]) -> list[frozenset[str]]:
        """The sets between ``walls`` (what the relaxation kept) and ``room`` (``Budget.room_ladder``):
        the relaxed-away objects of the room added one at a time, in the order the rough plan first
        needs them (each rough-plan object brings what the complementary rules bring with it).
        Neither end is a rung."""
        base, movable = ctx.task.protected_objects, room - walls
        extra: dict[str, None] = {}
        for o in ctx.rough_order:
            extra.update(dict.fromkeys(sorted(complementary_expand(ctx.task, base | {o}, ctx.rules.complementary) & movable)))
        extra.update(dict.fromkeys(sorted(movable - extra.keys())))
        added = list(extra)
        return [walls | frozenset(added[:j]) for j in range(1, len(added))]

    def _ladder(self, ctx: Context, walls: frozenset[str], room: frozenset[str]):
        """Plan on each rung between ``walls`` and ``room`` in turn (``Budget.room_ladder``) until one
        has a plan or the ladder's share of the time is spent; a plan or None."""
        share = ctx.budget.room_ladder
        if share <= 0 or not ctx.rough_order:
            return None
        budget = share * ctx.pruned_left()
        end = ctx.clock() + budget
        rungs = self.rungs(ctx, walls, room)
        for j, rung in enumerate(rungs, 1):
            left = end - ctx.clock()
            if left < max(MIN_CALL_SECONDS, ctx.budget.cap_min):
                break
            cap = min(left, max(ctx.pruned_cap(rung), budget / 2))
            out, plan = ctx.subtask_attempt(self.name, rung, ctx.deadline,
                                            f"the room's rung {j} of {len(rungs) + 1}, "
                                            f"{len(ctx.relaxed_away - rung)} objects left as they are",
                                            cap_seconds=cap, aside=True)
            if plan is not None:
                return plan
            if j == 1 and ctx.budget.ladder_first_cut and out is not None and timed_out_in_search(out):
                break  # one object more than a proven-unsolvable set is already past lama: on to the room
        return None


class Grow(Step):
    """Ours, after Step 3: grow the set until it is the full task, never returning early with
    time left.

    Each round looks at how the last pruned set failed and proposes larger sets: the objects a
    relaxed plan of the full task needs (when the goal was relaxed-unreachable), the set with its
    neighbours (objects sharing an initial fact with a member: in MazeNamo the cells around the
    path and what stands on them — a cleared cell needs room to put the box), a quarter and a half
    of that ring (its best-scored neighbours, with ``Budget.partial_rings``: the whole ring can
    multiply the ground operators), two rings, the set
    with Step 1's and Step 2's objects, the set with the objects of the next threshold — each with
    the complementary rules applied — and the full task.  It plans on the smallest proposal that
    at least doubles the last call's predicted cost and is predicted to fit in half the time left
    before the full task's reserve; when none fits, on the largest that does; when none does, on
    the full task with whatever time is left, unless the full task is predicted to need more than
    ``Budget.full_task_factor`` times that time: then on the largest proposal predicted to finish
    in it (the full task still comes last, with what is left after).
    """

    name = "fallback"

    def run(self, ctx: Context):
        if ctx.proven_unsolvable:
            return None
        everything = ctx.everything
        current, q = (ctx.last or frozenset(ctx.objects)) | ctx.task.protected_objects, ctx.threshold
        while ctx.time_left() >= MIN_CALL_SECONDS:
            until, share = ctx.deadline, 1.0
            if ctx.search_bound():
                n = ctx.search_timeouts
                keep, why = everything, ("a pruned set" if n == 1 else f"{n} pruned sets in a row") + " timed out in search"
                share = ctx.budget.search_bound_share
                if share < 1:
                    until = ctx.clock() + share * ctx.time_left()
                    why += f", {share:g} of the time left"
            else:
                proposals = self._proposals(ctx, current, q)
                keep = self._choose(ctx, current, proposals)
                why = "" if keep == everything else self._why(keep, proposals)
            full = keep == everything
            retry = ctx.retry_due(self._call_seconds(ctx, keep, until), exclude=keep) if ctx.budget.cut_retries else None
            if retry is not None:  # a cut set's next try costs a fraction of this call: it goes first
                _, plan = ctx.retry_cut(self.name, retry)
                if plan is not None:
                    return plan
                continue
            # a pruned set stops at the full task's reserve and at a few times its predicted cost
            out, plan = ctx.subtask_attempt(self.name, keep, until, why)
            if plan is not None:
                return plan
            if full and share < 1 and out is not None and out.status == Status.TIMEOUT:
                ctx.full_share_spent = True  # the rest goes to pruned sets
                continue
            if ctx.proven_unsolvable or full:
                break
            plan = self._full_turn(ctx, out)
            if plan is not None:
                return plan
            current, q = keep, q * ctx.budget.gamma
        return None

    @staticmethod
    def _call_seconds(ctx: Context, keep: frozenset[str], until: float) -> float:
        """What a call on ``keep`` until ``until`` is worth in seconds: the full task's predicted
        cost (it solves what it finishes) within the time it gets, a pruned set's cap."""
        if keep == ctx.everything:
            return min(ctx.time_left(until), ctx.cost.predict(keep))
        return min(ctx.pruned_cap(keep), ctx.time_left(ctx.pruned_until(until)))

    def _full_turn(self, ctx: Context, out: PlanOutcome | None):
        """After a pruned call, once the full task had its share and was paused: its turn, sized so
        that it keeps ``search_bound_share`` of the time (``Budget.full_task_resume``)."""
        share = ctx.budget.search_bound_share
        if not (ctx.full_share_spent and share < 1 and ctx.full_run is not None and ctx.resumes_full()) \
                or out is None or out.seconds <= 0 or ctx.proven_unsolvable:
            return None
        turn = min(ctx.time_left(), out.seconds * share / (1 - share))
        if turn < MIN_CALL_SECONDS:
            return None
        _, plan = ctx.subtask_attempt(self.name, ctx.everything, ctx.clock() + turn,
                                      f"the full task's turn: {share:g} of the time")
        return plan

    @staticmethod
    def _proposals(ctx: Context, current: frozenset[str], q: float) -> dict[str, frozenset[str]]:
        def comp(objects) -> frozenset[str]:
            return complementary_expand(ctx.task, frozenset(objects) | ctx.task.protected_objects,
                                        ctx.rules.complementary)

        out = {}
        around = ctx.task.neighbours(current)
        base = current
        if ctx.last_outcome is not None and ctx.last_outcome.relaxed_unsolvable:
            missing = ctx.missing(current)
            if missing:
                out["diagnosis"] = comp(current | missing)
                if ctx.budget.partial_rings:  # a part of a ring without them stays relaxed-unsolvable
                    base = out["diagnosis"]
        if ctx.budget.partial_rings:
            # parts of the ring, its best-scored neighbours first: the whole ring can multiply the
            # ground operators (every neighbouring cell brings what stands on it), so smaller
            # steps towards it are on offer for when the time left does not hold the whole ring
            ranked = sorted(around if base == current else ctx.task.neighbours(base), key=lambda o: (-ctx.scores.get(o, 0.0), o))
            for why, share in RING_PARTS:
                k = int(len(ranked) * share)
                if 0 < k < len(ranked):
                    out[why] = comp(base | frozenset(ranked[:k]))
        ring = current | around
        out["ring"] = comp(ring)
        out["two rings"] = comp(ring | ctx.task.neighbours(ring))
        out["step 1 and 2 objects"] = comp(current | ctx.objects | ctx.rough)
        out["next threshold"] = comp(current | {o for o, s in ctx.scores.items() if s >= q and o in ctx.task.objects})
        return {why: s for why, s in out.items() if len(s) > len(current) and ctx.tried.get(s) != float("inf")}

    @staticmethod
    def _choose(ctx: Context, current: frozenset[str], proposals: Mapping[str, frozenset[str]]) -> frozenset[str]:
        everything = ctx.everything
        candidates = sorted(set(proposals.values()), key=lambda s: (ctx.cost.predict(s), len(s)))
        if not ctx.aware:
            return candidates[0] if candidates else everything
        room = ctx.time_left(ctx.pruned_until(ctx.deadline)) / 2  # not pruned_left(): tests hand _choose a stand-in context
        if log.isEnabledFor(logging.DEBUG):
            log.debug("fallback proposals (room %.1fs): %s", room, "; ".join(
                f"{len(s)} objects {ctx.cost.predict(s):.1f}s ({Grow._why(s, proposals)})" for s in candidates))
        fitting = [s for s in candidates if ctx.cost.predict(s) <= room and s != everything]
        worth = [s for s in fitting if _worth(ctx, s, current)]
        if worth:
            return worth[0]
        if fitting:
            return fitting[-1]
        pruned = [s for s in candidates if s != everything]
        if pruned and ctx.full_is_elsewhere():  # the full task is planned beside the loop: the cheapest set
            return pruned[0]
        left = ctx.time_left()
        if pruned and ctx.cost.predict(everything) > ctx.budget.full_task_factor * left:
            # the full task cannot finish in the time left: a pruned set that can is the better bet
            in_time = [s for s in pruned if ctx.cost.predict(s) <= left]
            if in_time:
                return in_time[-1]
        return everything

    @staticmethod
    def _why(keep: frozenset[str], proposals: Mapping[str, frozenset[str]]) -> str:
        return " = ".join(why for why, s in proposals.items() if s == keep)
