"""The cost model's predictions and how the loop's Grow step uses them to choose its next set."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import pytest

from conftest import MAZE_DOMAIN, shared_path
from up_llmflax.errors import ConfigError
from up_llmflax.loop import Budget, Grow
from up_llmflax.planners import PlanOutcome
from up_llmflax.planners.cost import START_UP, CostModel
from up_llmflax.results import Status
from up_llmflax.task.from_pddl import task_from_pddl


@pytest.fixture(scope="module")
def maze10():
    return task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_10x10_easy", "problem_0.pddl"))


def growing_sets(task, n=4):
    """Sets of the task's objects that grow, the protected objects in each."""
    others = sorted(o for o in task.objects if o not in task.protected_objects)
    step = len(others) // n
    return [frozenset(others[: step * (i + 1)]) | task.protected_objects for i in range(n)]


def test_predictions_grow_with_the_set_and_start_at_the_start_up(maze10):
    model = CostModel(maze10)
    sets = growing_sets(maze10)
    seconds = [model.predict(s) for s in sets]
    assert seconds == sorted(seconds) and seconds[0] >= START_UP
    assert model.predict(frozenset(maze10.objects)) >= seconds[-1]
    # the pessimistic prediction takes the generous count at its word: never below the calibrated one
    assert all(model.predict(s, pessimistic=True) >= model.predict(s) for s in sets)


def test_observed_calls_calibrate_speed_and_overcount(maze10):
    model = CostModel(maze10)
    big = growing_sets(maze10)[-1]
    est = model.estimate(big)
    before = model.predict(big)
    # FD ground a tenth of the estimate, at twice the prior speed: the same set is predicted from that
    ops = max(500, est // 10)
    translate = START_UP + ops * 2 * model.seconds_per_operator
    model.observe(big, PlanOutcome(Status.UNSOLVABLE_INCOMPLETE, None, translate, 12, "", ops, translate, 0.0), 30.0)
    assert model.operators(big) == pytest.approx(ops)
    assert model.speed() == pytest.approx(2 * model.seconds_per_operator)
    assert model.predict(big) == pytest.approx(START_UP + model.speed() * ops, rel=0.01) != before


@pytest.mark.parametrize("strict", [True, False])
def test_calls_that_are_mostly_start_up_or_cut_off_teach_no_speed_and_no_search_share(maze10, strict):
    model = CostModel(maze10, strict=strict)
    big = growing_sets(maze10)[-1]
    # 1 000 operators in less than the start-up (our grounding of a small MazeNamo set), then a
    # search cut off after 0.6 s on a set whose translator took 0.1 s
    model.observe(big, PlanOutcome(Status.UNSOLVABLE_PROVEN, None, 0.15, 12, "", 1000, 0.9 * START_UP, 0.05), 5.0)
    model.observe(growing_sets(maze10)[0], PlanOutcome(Status.TIMEOUT, None, 0.7, None, "", 1000, 0.1, 0.6), 0.75)
    if strict:
        assert model.speed() == model.seconds_per_operator  # the prior, untouched
        assert model.predict(big) >= START_UP + model.seconds_per_operator * model.operators(big)
        assert len(model._shares) == 1  # the proven set's share only
    else:  # before: the operators look free, and the cut-off search's share counts
        assert model.speed() == pytest.approx(1e-6)
        assert len(model._shares) == 2
    # a call whose translator took well over the start-up teaches the speed either way
    model.observe(big, PlanOutcome(Status.SOLVED, None, 2.0, 0, "", 10_000, 1.2, 0.1), 30.0)
    assert (1.2 - START_UP) / 10_000 in model._speeds


@pytest.mark.parametrize("apart", [True, False])
def test_a_proof_of_unsolvability_teaches_the_full_task_no_search_share_when_proofs_are_apart(maze10, apart):
    model = CostModel(maze10, strict=True, proofs_apart=apart)
    small, big = growing_sets(maze10)[0], growing_sets(maze10)[-1]
    everything = frozenset(maze10.objects)
    before = model.predict(everything)
    # a small set proven unsolvable after a search 20 times its translation (lama exhausting it),
    # then a large set solved with a search a fifth of its translation
    model.observe(small, PlanOutcome(Status.UNSOLVABLE_PROVEN, None, 2.2, 12, "", 1800, 0.1, 2.0), 5.0)
    proof_share = model.predict(everything)
    model.observe(big, PlanOutcome(Status.SOLVED, None, 1.2, 0, "", 4000, 1.0, 0.2), 5.0)
    if apart:  # the full task: the prior share until a plan was found, then the plan's share
        assert proof_share == pytest.approx(before)
        expected = START_UP + model.speed() * model.operators(everything) * 1.2
        assert model.predict(everything) == pytest.approx(expected)
    else:  # the proof's share of 20 counts (the median of 20 and 0.2)
        assert proof_share > 5 * before
        expected = START_UP + model.speed() * model.operators(everything) * (1 + (20 + 0.2) / 2)
        assert model.predict(everything) == pytest.approx(expected)
    # a pruned set learns from both either way
    assert model.predict(big) == pytest.approx(START_UP + model.speed() * model.operators(big) * (1 + (20 + 0.2) / 2))


def test_a_timed_out_set_is_predicted_to_cost_at_least_its_limit(maze10):
    model = CostModel(maze10)
    small = growing_sets(maze10)[0]
    assert model.predict(small) < 5.0
    model.observe(small, PlanOutcome(Status.TIMEOUT, None, 5.0, None, ""), 5.0)
    assert model.predict(small) >= 5.0


class Seconds:
    """A cost model that predicts from a table of set sizes (a stand-in: Grow only asks ``predict``)."""

    def __init__(self, by_size):
        self.by_size = by_size

    def predict(self, keep, pessimistic=False):
        return self.by_size[len(keep)]


def grow_context(task, cost, time_left, budget=Budget()):
    clock = SimpleNamespace(now=0.0)
    return SimpleNamespace(
        everything=frozenset(task.objects), cost=cost, aware=True, budget=budget,
        time_left=lambda until=None: time_left if until is None else min(time_left, until - clock.now),
        pruned_until=lambda until: until, full_is_elsewhere=lambda: False, clock=lambda: clock.now, deadline=time_left)


@pytest.mark.parametrize("full_seconds,chosen", [
    (12.0, "everything"),   # the full task may finish in the 10 s left (within full_task_factor 2): it gets them
    (120.0, "large"),       # it cannot: the largest proposal predicted to finish in them gets them instead
])
def test_grow_gives_the_rest_to_the_full_task_only_when_it_can_finish(maze10, full_seconds, chosen):
    task = maze10
    small, medium, large = growing_sets(task, 3)
    everything = frozenset(task.objects)
    # no proposal fits in half the time left (5 s), so the choice is between the full task and the rest
    cost = Seconds({len(small): 6.0, len(medium): 8.0, len(large): 9.5, len(everything): full_seconds})
    ctx = grow_context(task, cost, time_left=10.0)
    proposals = {"ring": medium, "two rings": large, "next threshold": small}
    keep = Grow._choose(ctx, small, proposals)
    assert keep == {"everything": everything, "large": large}[chosen]


def test_the_full_task_factor_can_restore_the_full_task_always(maze10):
    small, medium, large = growing_sets(maze10, 3)
    everything = frozenset(maze10.objects)
    cost = Seconds({len(medium): 8.0, len(large): 9.5, len(everything): 120.0})
    ctx = grow_context(maze10, cost, time_left=10.0, budget=Budget(full_task_factor=float("inf")))
    assert Grow._choose(ctx, small, {"ring": medium, "two rings": large}) == everything
    # and a pruned proposal predicted past the whole time left is no bet either
    cost = Seconds({len(medium): 18.0, len(large): 19.5, len(everything): 120.0})
    assert Grow._choose(grow_context(maze10, cost, time_left=10.0), small,
                        {"ring": medium, "two rings": large}) == everything


def test_the_full_task_factor_must_be_positive():

    with pytest.raises(ConfigError, match="full_task_factor must be positive"):
        Budget(full_task_factor=0)


class Recorder:
    """A sub-task planner that records the size of every task it is handed and finds no plan."""

    name = "recorder"

    def __init__(self):
        self.sizes = []

    def solve(self, task, time_limit):
        self.sizes.append(len(task.objects))
        return PlanOutcome(Status.UNSOLVABLE_INCOMPLETE, None, 0.1, 12, "")


class Table:
    """A cost model that predicts ``full`` seconds for the full task and ``pruned`` for any other."""

    start_up = 0.2

    def __init__(self, task, pruned, full):
        self.n, self.pruned, self.full = len(task.objects), pruned, full

    def predict(self, keep, pessimistic=False):
        return self.full if len(keep) == self.n else self.pruned

    def observe(self, keep, outcome, time_limit):
        pass


ON = Budget(full_instead_share=0.75)


@pytest.mark.parametrize("pruned, full, budget, tried_full, planned", [
    (8.0, 10.0, ON, False, "full"),                                      # 80 % of the full task: plan that instead
    (5.0, 10.0, ON, False, "pruned"),                                    # half of it: worth the bet
    (0.2, 0.25, ON, False, "pruned"),                                    # both the start-up alone: no saving to weigh
    (85.0, 90.0, ON, False, "pruned"),                                   # the full task does not fit in the 100 s
    (8.0, 10.0, Budget(), False, "pruned"),                              # off, the default
    (8.0, 10.0, ON, True, "pruned"),                                     # the full task had its chance
])
def test_a_pruned_set_that_costs_nearly_the_full_task_is_replaced_by_it(maze10, pruned, full, budget,
                                                                         tried_full, planned):
    from up_llmflax.loop import Context
    from up_llmflax.rules import EMPTY_RULES

    recorder = Recorder()
    ctx = Context(task=maze10, given_scores=dict.fromkeys(maze10.objects, 0.5), rules=EMPTY_RULES,
                  planner=recorder, budget=budget, start=0.0, timeout=100.0, clock=lambda: 0.0,
                  cost=Table(maze10, pruned, full))
    if tried_full:
        ctx.tried[ctx.everything] = 50.0
    keep = growing_sets(maze10)[-1]
    ctx.subtask_attempt("step1", keep, 100.0)
    expected = len(maze10.objects) if planned == "full" else len(maze10.restrict(keep).objects)
    assert recorder.sizes == [expected]
    assert ("instead of" in ctx.attempts[-1].detail) == (planned == "full")


def test_the_full_instead_share_must_be_positive():

    with pytest.raises(ConfigError, match="full_instead_share must be positive"):
        Budget(full_instead_share=0)


@pytest.mark.parametrize("score, full_seconds, share, planned", [
    (0.9, 10.0, float("inf"), ["full"]),  # every object above the first threshold: the full task at once
    (0.9, 90.0, 0.75, []),               # ... unless it does not fit in the time left (the rules go first)
    (0.5, 10.0, 0.75, ["pruned"]),       # the scores prune: Step 1 as usual, on the goal objects first
])
def test_step1_plans_the_full_task_at_once_when_the_scores_prune_nothing(maze10, score, full_seconds, share,
                                                                          planned):
    from up_llmflax.loop import Context, ThresholdDecay
    from up_llmflax.rules import EMPTY_RULES

    recorder = Recorder()
    ctx = Context(task=maze10, given_scores=dict.fromkeys(maze10.objects, score), rules=EMPTY_RULES,
                  planner=recorder, budget=Budget(full_instead_share=share), start=0.0, timeout=100.0,
                  clock=lambda: 0.0, cost=Table(maze10, 0.5, full_seconds))
    ThresholdDecay(1 / 6, full_task=False).run(ctx)
    n = len(maze10.objects)
    assert ["full" if size == n else "pruned" for size in recorder.sizes[:1]] == planned


def _grow_ctx(task, budget, scores, last_outcome=None):
    from up_llmflax.loop import Context
    from up_llmflax.rules import EMPTY_RULES

    ctx = Context(task=task, given_scores=scores, rules=EMPTY_RULES, planner=Recorder(), budget=budget,
                  start=0.0, timeout=100.0, clock=lambda: 0.0)
    ctx.last_outcome = last_outcome
    return ctx


def test_grow_offers_parts_of_the_ring_best_scored_neighbours_first(maze10):
    robot_cells = {o for o in maze10.objects if maze10.objects[o] == "pos"}
    current = maze10.protected_objects | frozenset(sorted(robot_cells)[:10])
    around = maze10.neighbours(current)
    assert len(around) >= 8
    # score the neighbours against their names' order: the quarter ring must hold the best quarter
    ranked = sorted(around, reverse=True)
    scores = {o: 0.1 for o in maze10.objects}
    scores.update({o: 0.9 - 0.01 * i for i, o in enumerate(ranked)})
    proposals = Grow._proposals(_grow_ctx(maze10, Budget(), scores), current, 0.5)
    quarter, half, ring = proposals["quarter ring"], proposals["half ring"], proposals["ring"]
    assert current < quarter < half < ring == current | around
    assert quarter - current == frozenset(ranked[: len(ranked) // 4])
    assert half - current == frozenset(ranked[: len(ranked) // 2])
    # off: only whole rings, as before
    off = Grow._proposals(_grow_ctx(maze10, Budget(partial_rings=False), scores), current, 0.5)
    assert "quarter ring" not in off and "half ring" not in off and off["ring"] == ring


def test_parts_of_the_ring_are_built_on_the_diagnosed_objects(maze10, monkeypatch):
    import up_llmflax.loop.context as loop

    current = maze10.protected_objects | frozenset(sorted(o for o in maze10.objects if maze10.objects[o] == "pos")[:6])
    far = sorted(o for o in maze10.objects if o not in current and o not in maze10.neighbours(current))
    missing = frozenset(far[:3])
    monkeypatch.setattr(loop, "missing_objects", lambda task, keep, limit: (missing, None))
    relaxed_unsolvable = PlanOutcome(Status.UNSOLVABLE_PROVEN, None, 0.1, 12, "", 0, 0.1, 0.0, relaxed_unsolvable=True)
    ctx = _grow_ctx(maze10, Budget(), dict.fromkeys(maze10.objects, 0.5), relaxed_unsolvable)
    proposals = Grow._proposals(ctx, current, 0.5)
    assert proposals["diagnosis"] == current | missing
    assert missing <= proposals["quarter ring"] and missing <= proposals["half ring"]
    assert not missing <= proposals["ring"]   # the whole ring stays the ring of the last set


@pytest.mark.parametrize("value, expected", [(False, False), ("false", False), ("True", True), ("off", False),
                                             (1, True), (0, False)])
def test_flag_parameters_read_true_and_false(value, expected):
    from up_llmflax.planner import LLMFlaxPlanner

    assert LLMFlaxPlanner(partial_rings=value).budget.partial_rings is expected


@pytest.mark.parametrize("params, message", [({"partial_rings": "maybe"}, "partial_rings: must be true or false"),
                                             ({"gamma": "fast"}, "gamma: must be a number"),
                                             ({"gamma": True}, "gamma: must be a number")])
def test_budget_parameters_of_the_wrong_type_are_named(params, message):
    from up_llmflax.planner import LLMFlaxPlanner

    with pytest.raises(ConfigError, match=message):
        LLMFlaxPlanner(**params)


class SearchBound:
    """A sub-task planner whose pruned calls all time out in search and whose full-task call finds no plan."""

    name = "search-bound"

    def __init__(self, task, translate=0.2, search=1.5):
        self.n, self.sizes, self.translate, self.search = len(task.objects), [], translate, search

    def solve(self, task, time_limit):
        self.sizes.append(len(task.objects))
        if len(task.objects) == self.n:
            return PlanOutcome(Status.UNSOLVABLE_INCOMPLETE, None, 0.1, 12, "", 1000, 0.1, 0.0)
        seconds = self.translate + self.search
        return PlanOutcome(Status.TIMEOUT, None, seconds, None, "", 500, self.translate, self.search)


@pytest.mark.parametrize("budget, translate, search, full_seconds, tried_full, calls_before_full", [
    (Budget(), 0.2, 1.5, 5.0, None, 1),                              # a search time-out: the full task next
    (Budget(search_bound_run=2), 0.2, 1.5, 5.0, None, 2),            # or after two in a row
    (Budget(), 0.2, 1.5, 5.0, 1.5, 1),                               # a first short try of it does not count
    (Budget(), 0.2, 1.5, 5.0, 100.0, None),                          # it had as much time as is left
    (Budget(search_bound_full=False), 0.2, 1.5, 5.0, None, None),    # off: Grow keeps growing
    (Budget(), 1.5, 0.2, 5.0, None, None),                           # time-outs in translation are no sign
    (Budget(), 0.05, 0.6, 5.0, None, 1),                             # a search cut after 0.6 s counts by default
    (Budget(search_bound_min=1.0), 0.05, 0.6, 5.0, None, None),       # not with search_bound_min 1 s
    (Budget(search_bound_min=1.0), 0.05, 1.2, 5.0, None, 1),          # while a longer one still does
    (Budget(), 0.2, 1.5, 500.0, None, None),                         # the full task does not fit in the time left
    (Budget(search_bound_room=20), 0.2, 1.5, 5.0, None, None),       # it fits, but leaves too little room to search
    (Budget(search_bound_room=20), 0.2, 1.5, 5.0 / 1.3, None, 1),    # it leaves room enough
])
def test_sets_that_time_out_in_search_hand_over_to_the_full_task(maze10, budget, translate, search, full_seconds,
                                                                 tried_full, calls_before_full):
    from up_llmflax.loop import Context
    from up_llmflax.rules import EMPTY_RULES

    planner = SearchBound(maze10, translate, search)
    now = SimpleNamespace(t=0.0)
    budget = dataclasses.replace(budget, cut_retries=0)  # what a cut set's next try changes: tested below
    ctx = Context(task=maze10, given_scores=dict.fromkeys(maze10.objects, 0.5), rules=EMPTY_RULES, planner=planner,
                  budget=budget, start=0.0, timeout=100.0, clock=lambda: now.t, cost=Table(maze10, 1.0, full_seconds))
    ctx.last = growing_sets(maze10, 8)[0]
    if tried_full is not None:
        ctx.tried[ctx.everything] = tried_full
    Grow().run(ctx)
    n = len(maze10.objects)
    if calls_before_full is None:
        assert planner.sizes[:3] == [s for s in planner.sizes[:3] if s < n] and len(planner.sizes) > 3
        assert not any("timed out in search" in a.detail for a in ctx.attempts)
    else:
        assert planner.sizes[calls_before_full] == n and all(s < n for s in planner.sizes[:calls_before_full])
        said = "a pruned set" if calls_before_full == 1 else f"{calls_before_full} pruned sets in a row"
        assert f"{said} timed out in search" in ctx.attempts[calls_before_full].detail


class SmallerUnsolvable(SearchBound):
    """Pruned sets of the sizes in ``unsolvable`` are proven to have no plan, others time out in
    search; the full task finds none either."""

    def __init__(self, task, unsolvable):
        super().__init__(task)
        self.unsolvable = unsolvable

    def solve(self, task, time_limit):
        if len(task.objects) not in self.unsolvable:
            return super().solve(task, time_limit)
        self.sizes.append(len(task.objects))
        return PlanOutcome(Status.UNSOLVABLE_PROVEN, None, 0.1, 12, "", 100, 0.05, 0.05)


@pytest.mark.parametrize("carry, order, full_next", [
    (True, "big, small", True),     # a smaller set without a plan says nothing about the big one's search
    (False, "big, small", False),   # off: the run of search time-outs ends there
    (True, "big, small, bigger-unsolvable", False),  # a set as large as the one that timed out ends it
    (True, "small", False),         # no time-out before it: nothing to carry
])
def test_a_smaller_set_proven_unsolvable_carries_the_search_time_out(maze10, carry, order, full_next):
    from up_llmflax.loop import Context
    from up_llmflax.rules import EMPTY_RULES

    sets = growing_sets(maze10, 4)
    small, big, bigger = sets[0], sets[2], sets[3]
    planner = SmallerUnsolvable(maze10, {len(small), len(bigger)})
    now = SimpleNamespace(t=0.0)
    ctx = Context(task=maze10, given_scores=dict.fromkeys(maze10.objects, 0.5), rules=EMPTY_RULES, planner=planner,
                  budget=Budget(search_bound_carry=carry), start=0.0, timeout=100.0, clock=lambda: now.t,
                  cost=Table(maze10, 1.0, 5.0))
    for name in order.split(", "):
        ctx.subtask_attempt("step3", {"big": big, "small": small, "bigger-unsolvable": bigger}[name], 50.0)
    assert ctx.search_bound() is full_next
    assert ctx.search_timeouts == (1 if full_next else 0)


class SearchBoundClocked(SearchBound):
    """SearchBound on a clock: every call takes its seconds (the full task uses all its limit and times out)."""

    def __init__(self, task, now):
        super().__init__(task)
        self.now, self.limits = now, []

    def solve(self, task, time_limit):
        self.limits.append(time_limit)
        if len(task.objects) == self.n:
            self.sizes.append(self.n)
            self.now.t += time_limit
            return PlanOutcome(Status.TIMEOUT, None, time_limit, None, "", 1000, 0.1, time_limit - 0.1)
        out = super().solve(task, time_limit)
        self.now.t += out.seconds
        return out


@pytest.mark.parametrize("share", [1.0, 0.5])
def test_the_full_task_after_a_search_time_out_gets_its_share_and_pruned_sets_the_rest(maze10, share):
    from up_llmflax.loop import Context
    from up_llmflax.rules import EMPTY_RULES

    now = SimpleNamespace(t=0.0)
    planner = SearchBoundClocked(maze10, now)
    ctx = Context(task=maze10, given_scores=dict.fromkeys(maze10.objects, 0.5), rules=EMPTY_RULES, planner=planner,
                  budget=Budget(search_bound_share=share, cut_retries=0), start=0.0, timeout=100.0, clock=lambda: now.t,
                  cost=Table(maze10, 1.0, 5.0))
    ctx.last = growing_sets(maze10, 8)[0]
    Grow().run(ctx)
    n = len(maze10.objects)
    first = planner.sizes.index(n)
    assert first == 1  # one pruned search time-out, then the full task
    left = 100.0 - 1.7  # the pruned call took translate + search
    assert planner.limits[first] == pytest.approx(share * left, abs=1e-6)
    after = planner.sizes[first + 1:]
    if share == 1.0:
        assert after == [] and planner.sizes.count(n) == 1
    else:
        assert after and all(s < n for s in after)  # the rest went to pruned sets, the full task not again
        assert f"{share:g} of the time left" in ctx.attempts[first].detail
        assert ctx.full_reserve() == 0.0
    with pytest.raises(ConfigError, match="search_bound_share"):
        Budget(search_bound_share=0)


class CutThenSettled(SearchBound):
    """Pruned calls time out in search unless they get ``needs`` seconds: then the set is proven to
    have no plan; the full task finds none.  Records (size, time limit) of every call."""

    def __init__(self, task, needs):
        super().__init__(task, translate=0.05, search=0.7)
        self.needs, self.calls = needs, []

    def solve(self, task, time_limit):
        self.calls.append((len(task.objects), time_limit))
        if len(task.objects) < self.n and time_limit >= self.needs:
            self.sizes.append(len(task.objects))
            return PlanOutcome(Status.UNSOLVABLE_PROVEN, None, self.needs, 12, "", 500, 0.05, self.needs - 0.05)
        return super().solve(task, time_limit)


def _cut_ctx(task, planner, budget, full_seconds=5.0):
    from up_llmflax.loop import Context
    from up_llmflax.rules import EMPTY_RULES

    return Context(task=task, given_scores=dict.fromkeys(task.objects, 0.5), rules=EMPTY_RULES, planner=planner,
                   budget=dataclasses.replace(budget, cpu_caps=False), start=0.0, timeout=100.0,
                   clock=lambda: 0.0, cost=Table(task, 0.1, full_seconds))


@pytest.mark.parametrize("needs, retries, full_seconds, first_after", [
    (1.2, 1, 10.0, "retry, proven"),     # a set cut at cap_min gets a second try first: it settles, Grow goes on
    (9.0, 1, 10.0, "retry, full"),       # the try is cut too: the run of search time-outs goes on, the full task next
    (1.2, 0, 10.0, "full"),              # off: the full task next, as before
    (1.2, 1, 5.0, "full"),               # the try would cost over a quarter of the full task's prediction
])
def test_a_set_cut_in_search_gets_another_try_before_a_larger_call(maze10, needs, retries, full_seconds, first_after):
    from up_llmflax.loop import RETRY_GROWTH

    small = growing_sets(maze10, 8)[0]
    planner = CutThenSettled(maze10, needs)
    ctx = _cut_ctx(maze10, planner, Budget(cut_retries=retries), full_seconds)
    ctx.subtask_attempt("step3", small, 50.0)
    assert planner.calls == [(len(small), Budget().cap_min)]   # cut at the least cap
    assert small in ctx.cut and ctx.search_timeouts == 1
    ctx.last = small
    planner.calls.clear()
    Grow().run(ctx)
    n = len(maze10.objects)
    sizes = [size for size, _ in planner.calls]
    if first_after == "full":
        assert sizes[0] == n
        assert not any("a set cut after" in a.detail for a in ctx.attempts)
        return
    assert planner.calls[0] == (len(small), pytest.approx(RETRY_GROWTH * Budget().cap_min))
    retry = ctx.attempts[1]
    assert retry.objects == len(small) and "try 2 of a set cut after 0.8s, 1.5s now" in retry.detail
    if first_after == "retry, proven":
        assert small not in ctx.cut
        assert sizes[1] < n  # no search time-out left to send the full task its share: Grow grows
        assert len(small) not in sizes[1:]  # and the settled set is not tried again
    else:
        assert sizes[1] == n and "timed out in search" in ctx.attempts[2].detail
        assert ctx.cut[small].retries == 1  # one try more, no further one
    assert sizes.count(len(small)) == 1  # one more try of it, and no other


def test_a_cut_set_gets_as_many_tries_as_the_budget_says_each_with_more_time(maze10):
    from up_llmflax.loop import RETRY_GROWTH

    small = growing_sets(maze10, 8)[0]
    planner = CutThenSettled(maze10, needs=99.0)
    ctx = _cut_ctx(maze10, planner, Budget(cut_retries=2), full_seconds=60.0)
    ctx.subtask_attempt("step3", small, 50.0)
    ctx.last = small
    Grow().run(ctx)
    limits = [limit for size, limit in planner.calls if size == len(small)]
    cap = Budget().cap_min
    assert limits == pytest.approx([cap, RETRY_GROWTH * cap, RETRY_GROWTH ** 2 * cap])


def test_a_try_that_would_cost_too_much_against_the_next_call_waits(maze10):
    """A next try goes first only when it gets at most half the time left and a quarter of what the
    next call is worth."""
    small = growing_sets(maze10, 8)[0]
    planner = CutThenSettled(maze10, needs=99.0)
    ctx = _cut_ctx(maze10, planner, Budget(cut_retries=1))
    ctx.subtask_attempt("step3", small, 50.0, cap_seconds=30.0)
    assert ctx.cut[small].limit == 30.0
    assert ctx.retry_due(move=1000.0) is None         # 60 s > half the 100 s left
    ctx.cut[small].limit = 0.5
    assert ctx.retry_due(move=5.0) is None            # 2 x cap_min = 1.5 s > a quarter of a 5 s call
    assert ctx.retry_due(move=6.0) == small
    assert ctx.retry_due(move=6.0, exclude=small) is None  # the set Grow is about to plan anyway


@pytest.mark.parametrize("value", [-1, 1.5, True, "1"])
def test_cut_retries_must_be_a_whole_number(value):
    with pytest.raises(ConfigError, match="cut_retries"):
        Budget(cut_retries=value)


def test_cost_proofs_apart_must_be_true_or_false():
    with pytest.raises(ConfigError, match="cost_proofs_apart"):
        Budget(cost_proofs_apart="yes")


def test_a_call_cut_in_its_search_gives_a_lower_bound_on_the_search_share_and_predict_ignores_it(maze10):
    model = CostModel(maze10, strict=True)
    small, big = growing_sets(maze10)[0], growing_sets(maze10)[-1]
    before = model.predict(big)
    assert model.cut_search_share() is None and model.predict_searching(big) is None
    # cut in the translator (no operators) or below 500 operators: no bound
    model.observe(small, PlanOutcome(Status.TIMEOUT, None, 1.0, None, "", None, 1.0, None), 1.0)
    model.observe(small, PlanOutcome(Status.TIMEOUT, None, 1.0, None, "", 400, 0.05, 0.9), 1.0)
    assert model.cut_search_share() is None
    # a 1 800-operator set cut after 0.1 s of translation and 1.5 s of search: a share of at least 15
    model.observe(small, PlanOutcome(Status.TIMEOUT, None, 1.6, None, "", 1800, 0.1, 1.5), 1.6)
    assert model.cut_search_share() == pytest.approx(15.0)
    assert model.predict(big) == pytest.approx(before)  # strict: a cut search teaches predict nothing
    expected = START_UP + model.speed() * model.operators(big) * 16.0
    assert model.predict_searching(big) == pytest.approx(expected) and expected > 5 * before
    # a settled call with a larger share wins over the bound
    model.observe(big, PlanOutcome(Status.UNSOLVABLE_PROVEN, None, 3.0, 12, "", 4000, 0.1, 2.9), 5.0)
    model.observe(big, PlanOutcome(Status.UNSOLVABLE_PROVEN, None, 3.0, 12, "", 4000, 0.1, 2.9), 5.0)
    assert model.predict_searching(big) == pytest.approx(START_UP + model.speed() * model.operators(big) * 30.0)


@pytest.mark.parametrize("on", [True, False])
def test_search_sized_caps_raise_a_pruned_calls_cap_after_a_cut_search(maze10, on):
    from up_llmflax.loop import Context
    from up_llmflax.loop.budget import CAP_FACTOR, RETRY_GROWTH
    from up_llmflax.rules import EMPTY_RULES

    ctx = Context(task=maze10, given_scores=dict.fromkeys(maze10.objects, 0.5), rules=EMPTY_RULES,
                  planner=Recorder(), budget=Budget(search_sized_caps=on), start=0.0, timeout=100.0,
                  clock=lambda: 0.0)
    small, big = growing_sets(maze10)[0], growing_sets(maze10)[-1]
    usual = max(Budget().cap_min, CAP_FACTOR * ctx.cost.predict(big))
    assert ctx.pruned_cap(big) == pytest.approx(usual)  # no cut yet: the translator's cap either way
    ctx.cost.observe(small, PlanOutcome(Status.TIMEOUT, None, 1.6, None, "", 1800, 0.1, 1.5), 1.6)
    if on:
        assert ctx.pruned_cap(big) == pytest.approx(RETRY_GROWTH * ctx.cost.predict_searching(big))
        assert ctx.pruned_cap(big) > usual
    else:
        assert ctx.pruned_cap(big) == pytest.approx(usual)


def test_search_sized_caps_must_be_true_or_false():
    with pytest.raises(ConfigError, match="search_sized_caps"):
        Budget(search_sized_caps=1)
