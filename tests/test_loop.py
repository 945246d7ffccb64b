"""The Flax loop's control flow and budgets, with a scripted planner on a fake clock,
and end to end with real Fast Downward on the fixtures."""

from __future__ import annotations

import pytest

from conftest import FakeClock, DATA, MAZE_DOMAIN, REPO
from up_llmflax.loop import Budget, decay_sets, run_loop
from up_llmflax.planners import PlanOutcome, SubtaskPlanner
from up_llmflax.planners import fast_downward as fd
from up_llmflax.results import Status
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.rules import load_rules
from up_llmflax.task.validate import check_plan

MAZE_RULES = REPO / "domains" / "mazenamo" / "rules" / "manual.json"
#: the fixtures are tiny, so our loop would plan on the full task first; these tests look at the steps
STEPS = Budget(full_first_seconds=0)


class ScriptedPlanner(SubtaskPlanner):
    """Answers from a script keyed by the number of objects (the plan too, when ``plan`` is a
    function of it); advances the fake clock."""

    name = "scripted"

    def __init__(self, clock, script, plan=None, cost=0.5):
        self.clock, self.script, self.plan_steps, self.cost = clock, script, plan, cost
        self.calls: list[tuple[int, float, float]] = []  # (objects, start, time_limit)

    def solve(self, task, time_limit):
        n = len([o for o in task.objects if o not in task.constants])
        self.calls.append((n, self.clock.now, time_limit))
        status = self.script(n)
        if status == Status.TIMEOUT:
            self.clock.now += time_limit
            return PlanOutcome(Status.TIMEOUT, None, time_limit, None, "")
        self.clock.now += self.cost
        if status == Status.SOLVED:
            steps = self.plan_steps(n) if callable(self.plan_steps) else self.plan_steps
            return PlanOutcome(Status.SOLVED, steps, self.cost, 0, "")
        return PlanOutcome(status, None, self.cost, 12 if status == Status.UNSOLVABLE_INCOMPLETE else 1, "")


@pytest.fixture
def maze3():
    return task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")


def known_plan():
    return fd.parse_plan((DATA / "maze3" / "plan.txt").read_text())


def test_decay_sets_grow_and_end_with_everything(maze3):
    scores = {o: 0.1 * i for i, o in enumerate(sorted(maze3.objects))}
    sets = list(decay_sets(maze3, scores, maze3.protected_objects, 0.81, 0.9))
    sizes = [len(s) for _, s in sets]
    assert sizes == sorted(set(sizes)) and sets[-1][1] == set(maze3.objects)
    assert all(maze3.protected_objects <= s for _, s in sets)
    assert sets[0][0] == 0.81


@pytest.mark.parametrize("rough_solves,stages", [(True, ["step1", "step2"]), (False, ["step1", "step2", "step3"])])
def test_step1_is_capped_at_a_sixth_then_step2_and_step3_follow(maze3, rough_solves, stages):
    clock = FakeClock()
    n_all = len(maze3.objects)
    # Step 2's relaxed task (the light box relaxed away: all objects but one) gets the known plan, which
    # solves the full task too, or the known plan cut short, a rough plan the full task refuses; then
    # Step 3 plans on the rough plan's objects and gets the known plan
    plan = known_plan() if rough_solves else known_plan()[:-1]
    planner = ScriptedPlanner(clock, lambda n: (Status.UNSOLVABLE_INCOMPLETE if n < 4 else Status.TIMEOUT if n == n_all
                                                else Status.SOLVED),
                              plan=lambda n: plan if n == n_all - 1 else known_plan())
    scores = dict.fromkeys(maze3.objects, 0.5)
    res = run_loop(maze3, config="flax", scores=scores, rules=load_rules(MAZE_RULES), planner=planner,
                   timeout=12.0, clock=clock, budget=STEPS)
    assert res.status == Status.SOLVED and res.stage == stages[-1], res.trace()
    assert check_plan(maze3, res.plan).valid
    first = planner.calls[0]
    assert first[2] <= 12.0 / 6 + 1e-9
    assert [a.stage for a in res.attempts] == stages, res.trace()
    step2 = [c for c, a in zip(planner.calls, res.attempts) if a.stage == "step2"][0]
    assert step2[1] + step2[2] <= 12.0 / 2 + 1e-9  # the rough plan's deadline is T/2


def test_fallback_grows_the_set_down_to_the_full_task(maze3):
    clock = FakeClock()
    n_all = len(maze3.objects)
    # only the full task is solvable
    planner = ScriptedPlanner(clock, lambda n: Status.SOLVED if n == n_all else Status.UNSOLVABLE_INCOMPLETE, plan=known_plan())
    scores = {o: (0.9 if o in ("p3", "p6") else 0.05) for o in maze3.objects}
    res = run_loop(maze3, config="flax", scores=scores, rules=load_rules(MAZE_RULES), planner=planner,
                   timeout=30.0, clock=clock, budget=STEPS)
    assert res.status == Status.SOLVED and res.stage == "fallback"
    stages = [a.stage for a in res.attempts]
    assert stages[:4] == ["step1", "step2", "step2", "step3"] and set(stages[4:]) == {"fallback"}
    sizes = [n for n, _, _ in planner.calls]
    assert sizes[-1] == n_all and n_all not in sizes[:-1]  # Step 1 left the full task to the fallback
    fallback_sizes = [a.objects for a in res.attempts if a.stage == "fallback"]
    assert fallback_sizes == sorted(set(fallback_sizes)) and len(fallback_sizes) >= 2  # rings grow


def test_flax_step1_may_try_the_full_task_when_asked(maze3):
    clock = FakeClock()
    n_all = len(maze3.objects)
    planner = ScriptedPlanner(clock, lambda n: Status.SOLVED if n == n_all else Status.UNSOLVABLE_INCOMPLETE, plan=known_plan())
    res = run_loop(maze3, config="flax", scores=dict.fromkeys(maze3.objects, 0.5), rules=load_rules(MAZE_RULES),
                   planner=planner, timeout=30.0, clock=clock, budget=Budget(step1_full_task=True, full_first_seconds=0))
    assert res.status == Status.SOLVED and res.stage == "step1"


def test_neighbours_are_objects_sharing_a_fact(maze3):
    assert maze3.neighbours(frozenset({"p6"})) == {"p3", "r"}
    assert maze3.neighbours(frozenset({"p3"})) == {"p0", "p4", "p6", "o1"}


def test_an_invalid_plan_is_never_returned(maze3):
    clock = FakeClock()
    planner = ScriptedPlanner(clock, lambda n: Status.SOLVED, plan=(("moveforwardwhenup", "r", "p6", "p3"),))
    res = run_loop(maze3, config="flax", scores=dict.fromkeys(maze3.objects, 0.5),
                   rules=load_rules(MAZE_RULES), planner=planner, timeout=10.0, clock=clock, budget=STEPS)
    assert res.plan is None and res.status != Status.SOLVED
    assert any(a.status == Status.INVALID_PLAN for a in res.attempts)


def test_pruned_unsolvable_is_not_a_proof(maze3):
    clock = FakeClock()
    n_all = len(maze3.objects)
    planner = ScriptedPlanner(clock, lambda n: Status.UNSOLVABLE_INCOMPLETE if n < n_all else Status.TIMEOUT)
    res = run_loop(maze3, config="ploi", scores=dict.fromkeys(maze3.objects, 0.5), planner=planner,
                   timeout=10.0, clock=clock)
    assert res.status == Status.TIMEOUT


def test_full_task_proof_is_reported_and_pruned_failures_are_incomplete():
    task = task_from_pddl(DATA / "unsolvable" / "domain.pddl", DATA / "unsolvable" / "problem.pddl")
    for config in ("pure", "ploi", "flax"):
        res = run_loop(task, config=config, timeout=30.0)
        assert res.status == Status.UNSOLVABLE_PROVEN, (config, res.trace())
    clock = FakeClock()
    planner = ScriptedPlanner(clock, lambda n: Status.UNSOLVABLE_INCOMPLETE)  # exit code 12: not proven
    res = run_loop(task, config="flax", planner=planner, timeout=30.0, clock=clock)
    assert res.status == Status.UNSOLVABLE_INCOMPLETE


@pytest.mark.parametrize("config", ["pure", "ploi", "flax"])
def test_real_fast_downward_on_fixtures(config):
    for domain, problem in [(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl"),
                            (DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")]:
        task = task_from_pddl(domain, problem)
        rules = load_rules(MAZE_RULES) if domain == MAZE_DOMAIN else None
        res = run_loop(task, config=config, timeout=30.0, **({"rules": rules} if rules else {}))
        assert res.status == Status.SOLVED, res.trace()
        assert check_plan(task, res.plan).valid
        assert res.to_up_metrics()["status"] == Status.SOLVED and res.attempts


def test_budget_parameters_are_checked():
    from up_llmflax.errors import ConfigError

    with pytest.raises(ConfigError, match="gamma"):
        Budget(gamma=1.5)
    with pytest.raises(ConfigError, match="step1_fraction"):
        Budget(step1_fraction=0)


def test_step3_tries_goal_plus_rough_objects_before_the_larger_set(maze3):
    clock = FakeClock()
    n_all = len(maze3.objects)
    rough = (("moveforwardwhenup", "r", "p6", "p3"), ("moveforwardwhenup", "r", "p3", "p0"))  # invalid: o1 on p3
    planner = ScriptedPlanner(clock, lambda n: Status.SOLVED if n == n_all - 1 else Status.UNSOLVABLE_INCOMPLETE,
                              plan=rough)
    scores = {o: (0.9 if o in ("p4", "p5", "p2") else 0.05) for o in maze3.objects}
    res = run_loop(maze3, config="flax", scores=scores, rules=load_rules(MAZE_RULES), planner=planner,
                   timeout=30.0, clock=clock, budget=STEPS)
    step3 = [a.objects for a in res.attempts if a.stage == "step3"]
    # Comp({r, p0} ∪ {p6, p3}) = {r, p0, p6, p3, o1}; after it failed, the growth goes up in the
    # smallest steps worth a call (its ring first) and reaches Comp(O1 ∪ rough), with p2, p4, p5 and
    # o2, before the full task
    assert step3 == [5]
    grown = [a for a in res.attempts if a.stage == "fallback"]
    assert grown[0].objects < 9 and "ring" in grown[0].detail
    o1_rough = {"r", "p0", "p6", "p3", "o1", "p2", "p4", "p5", "o2"}
    first_with = next(i for i, a in enumerate(grown) if a.kept is not None and o1_rough <= a.kept)
    assert grown[first_with].objects < n_all
    n, started, limit = next(c for c in planner.calls if c[0] == 5)
    assert limit <= (30.0 - started) / 2 + 1e-9  # not the last attempt: half of the time left
