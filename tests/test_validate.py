"""Our plan checker agrees with UP's on the fixtures' known plans and catches broken plans."""

from __future__ import annotations

from conftest import DATA, MAZE_DOMAIN, up_problem, up_validate
from up_llmflax.planners.fast_downward import parse_plan
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.from_up import task_from_up
from up_llmflax.task.validate import check_plan

FIXTURES = [(MAZE_DOMAIN, DATA / "maze3"), (DATA / "doors" / "domain.pddl", DATA / "doors")]


def test_known_plans_are_valid_for_us_and_for_up():
    for domain, folder in FIXTURES:
        task = task_from_pddl(domain, folder / "problem.pddl")
        steps = parse_plan((folder / "plan.txt").read_text())
        assert check_plan(task, steps).valid
        problem = up_problem(domain, folder / "problem.pddl")
        _, mapping = task_from_up(problem)
        assert up_validate(problem, mapping.to_up_plan(problem, steps))


def test_broken_plans_are_rejected_with_the_reason():
    task = task_from_pddl(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")
    steps = parse_plan((DATA / "doors" / "plan.txt").read_text())
    skip_unlock = steps[:2] + steps[3:]
    c = check_plan(task, skip_unlock)
    assert not c and c.failed_step == 2 and "not (locked a b)" in c.message
    c = check_plan(task, steps[:3])
    assert not c and "goal (at b)" in c.message
    assert "unknown action" in check_plan(task, [("fly", "h", "b")]).message
    assert "takes 2 arguments" in check_plan(task, [("move", "h")]).message
    assert "does not fit" in check_plan(task, [("move", "red", "a")]).message
    assert "unknown object" in check_plan(task, [("move", "h", "zz")]).message
    # equality: moving from a place to itself is forbidden by (not (= ?from ?to))
    looped = task.with_state(task.objects, task.init | {("link", "h", "h")})
    assert "not (= h h)" in check_plan(looped, [("move", "h", "h")]).message
    # a broken key cannot be picked up (negative precondition)
    assert "not (broken blue)" in check_plan(task, [("pick", "blue", "h")]).message
