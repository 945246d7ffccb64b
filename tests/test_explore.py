"""Breadth-first exploration of small tasks and the border objects of a pruned set
(``task/explore.py``), and the loop's border walk built on them.

The exploration is checked against a reference search over an independent grounding (every typed
binding of the schemas, written out by hand in ``test_relaxed_exploration``): the same verdict, a
plan of the same (shortest) length, accepted by our checker and by UP's validator.  The border is
checked against its definition, evaluated on that grounding."""

from __future__ import annotations

import itertools
import tempfile
import time
from collections import deque
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from conftest import DATA, MAZE_DOMAIN, REPO, FakeClock, shared_path, up_problem, up_validate
from test_relaxed_exploration import ACTIONS, DOMAIN, STATIC, tasks
from up_llmflax.errors import ConfigError, UnsupportedProblemError
from up_llmflax.loop import Budget, run_loop
from up_llmflax.planners import PlanOutcome, SubtaskPlanner
from up_llmflax.results import Status
from up_llmflax.rules import load_rules
from up_llmflax.task.explore import border_objects, explore
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.from_up import task_from_up
from up_llmflax.task.instantiate import GroundingTimeout
from up_llmflax.task.validate import check_plan

MAZE_RULES = REPO / "domains" / "mazenamo" / "rules" / "manual.json"


def reference_actions(objects: dict[str, str]):
    """(name, args, pre, add, del) of every typed binding of the ``mix`` domain's schemas."""
    by_type = {t: sorted(o for o, ot in objects.items() if ot == t) + (["depot"] if t == "place" else [])
               for t in ("truck", "package", "place")}
    out = []
    for name, params, pre, add, dele in ACTIONS:
        for combo in itertools.product(*(by_type[t] for _, t in params)):
            b = dict(zip((p for p, _ in params), combo))

            def atom(lit):
                return (lit[0],) + tuple(a[1:] if a.startswith("=") else b[a] for a in lit[1:])
            out.append((name, combo, [atom(x) for x in pre], [atom(x) for x in add], [atom(x) for x in dele]))
    return out


def reference_plan_length(objects, init, goal) -> int | None:
    """The shortest plan's length by breadth-first search over the reference grounding."""
    acts = reference_actions(objects)
    start = frozenset(init)
    seen, queue = {start: 0}, deque([start])
    while queue:
        s = queue.popleft()
        if goal <= s:
            return seen[s]
        for _, _, pre, add, dele in acts:
            if all(p in s for p in pre):
                t = (s - set(dele)) | set(add)
                if t not in seen:
                    seen[t] = seen[s] + 1
                    queue.append(t)
    return None


def parsed(objects, init, goal):
    objs = " ".join(f"{o} - {t}" for o, t in sorted(objects.items()))
    facts = " ".join("(" + " ".join(f) + ")" for f in sorted(init))
    goals = " ".join("(" + " ".join(f) + ")" for f in sorted(goal))
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "domain.pddl").write_text(DOMAIN)
        (Path(tmp) / "problem.pddl").write_text(
            f"(define (problem r) (:domain mix) (:objects {objs}) (:init {facts}) (:goal (and {goals})))\n")
        return task_from_pddl(Path(tmp) / "domain.pddl", Path(tmp) / "problem.pddl")


@st.composite
def tasks_with_goals(draw):
    """Random ``mix`` tasks small enough for the reference search (a few thousand states), with goals."""
    objects, init = draw(tasks(places=3, trucks=2, packages=3))
    packages = sorted(o for o, t in objects.items() if t == "package")
    places = ["depot"] + sorted(o for o, t in objects.items() if t == "place")
    goal = {("at", k, draw(st.sampled_from(places))) for k in packages if draw(st.booleans())}
    if draw(st.booleans()):
        goal.add(("done", draw(st.sampled_from(packages))))
    return objects, init, goal


@settings(max_examples=100, deadline=None)
@given(tasks_with_goals(), st.randoms(use_true_random=False))
def test_exploration_agrees_with_a_search_over_an_independent_grounding(case, rnd):
    objects, init, goal = case
    task = parsed(objects, init, goal)
    keep = rnd.sample(sorted(objects), rnd.randint(0, len(objects)))
    for sub in (task, task.restrict(keep)):
        sub_init = {f for f in sub.init}
        expected = reference_plan_length(dict(sub.objects), sub_init, goal)
        e = explore(sub, max_states=10**6, max_seconds=60.0)
        if expected is None:
            assert e.plan is None and e.exhausted
        else:
            assert e.plan is not None and len(e.plan) == expected and not e.exhausted
            assert check_plan(task, e.plan).valid  # a plan of the sub-task is one of the task
        assert set(sub_init) - {f for f in sub_init if f[0] in STATIC} <= e.reached


@settings(max_examples=100, deadline=None)
@given(tasks_with_goals(), st.randoms(use_true_random=False))
def test_border_objects_are_exactly_those_of_actions_applicable_at_the_border(case, rnd):
    objects, init, goal = case
    task = parsed(objects, init, goal)
    kept = frozenset(rnd.sample(sorted(objects), rnd.randint(0, len(objects)))) | task.protected_objects
    e = explore(task.restrict(kept), max_states=10**6, max_seconds=60.0)
    expected = set()
    for _, args, pre, _, _ in reference_actions(dict(task.objects)):
        if not any(a in kept for a in args) or all(a in kept for a in args):
            continue
        if all((f in e.reached or f in task.init) if set(f[1:]) <= kept else f in task.init for f in pre):
            expected |= {a for a in args if a not in kept}
    border = border_objects(task, kept, e.reached)
    assert set(border) == expected
    assert list(border.values()) == sorted(border.values()) and all(v >= 0 for v in border.values())


def test_a_shortest_plan_of_a_maze_is_found_and_validated():
    task = task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    e = explore(task)
    assert e.plan is not None and len(e.plan) == 3  # the fixture's known plan has 3 steps
    assert check_plan(task, e.plan).valid
    problem = up_problem(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    _, mapping = task_from_up(problem)
    assert up_validate(problem, mapping.to_up_plan(problem, e.plan))


def test_the_border_of_a_boxed_in_robot_is_the_box_and_its_cell():
    task = task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    keep = {"r", "p0", "p6"}  # the robot at p6 can only turn: o1 on p3 is outside the set
    e = explore(task.restrict(keep))
    assert e.plan is None and e.exhausted and e.states == 4
    assert set(border_objects(task, keep, e.reached)) == {"o1", "p3"}


def test_bounds_end_an_exploration_without_a_proof():
    task = task_from_pddl(shared_path("benchmarks", "mazenamo", "domain.pddl"),
                          shared_path("benchmarks", "mazenamo", "train_10x10", "problem_300.pddl"))
    e = explore(task, max_states=50, max_seconds=30.0)
    assert e.plan is None and not e.exhausted and e.states >= 50


def test_non_strips_tasks_are_refused():
    task = task_from_pddl(DATA / "features" / "adl_domain.pddl", DATA / "features" / "adl_problem.pddl")
    assert not task.strips
    with pytest.raises(UnsupportedProblemError):
        explore(task)


class ProvingPlanner(SubtaskPlanner):
    """Proves every pruned set unsolvable (a scripted answer, no search), solves nothing."""

    name = "proving"

    def __init__(self, clock):
        self.clock, self.calls = clock, []

    def solve(self, task, time_limit):
        self.calls.append(len(task.objects))
        self.clock.now += 0.1
        return PlanOutcome(Status.UNSOLVABLE_PROVEN, None, 0.1, 1, "")


@pytest.mark.parametrize("walk", [True, False])
def test_step1_walks_from_a_proven_unsolvable_set_to_a_plan(walk):
    task = task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    clock = FakeClock()
    planner = ProvingPlanner(clock)
    scores = {o: (0.9 if o in ("p6",) else 0.0) for o in task.objects}  # Step 1's first set: r, p0, p6
    res = run_loop(task, config="flax", scores=scores, rules=load_rules(MAZE_RULES), planner=planner,
                   timeout=10.0, clock=clock, budget=Budget(full_first_seconds=0, border_walk=walk))
    walked = [a for a in res.attempts if a.detail.startswith("border walk")]
    if not walk:
        assert not walked and res.status != Status.SOLVED
        return
    assert res.status == Status.SOLVED and res.stage == "step1", res.trace()
    assert check_plan(task, res.plan).valid
    assert walked[0].objects == 3 and walked[0].status == Status.UNSOLVABLE_PROVEN
    assert walked[-1].status == Status.SOLVED and walked[-1].kept >= {"o1", "p3"}
    assert planner.calls == [3]  # the walk's sets were settled by their exploration, not the planner


def test_border_walk_must_be_true_or_false():
    with pytest.raises(ConfigError, match="border_walk"):
        Budget(border_walk="yes")


def test_a_border_past_its_deadline_is_cut_short():
    task = task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    keep = {"r", "p0", "p6"}
    e = explore(task.restrict(keep))
    with pytest.raises(GroundingTimeout):
        border_objects(task, keep, e.reached, deadline=time.monotonic() - 1.0)
    assert border_objects(task, keep, e.reached, deadline=time.monotonic() + 60.0) == \
        border_objects(task, keep, e.reached)
