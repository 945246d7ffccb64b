"""The variants unified-planning builds around ``llmflax`` (``add_engine`` makes them): the
oversubscription planner and the replanner, on problems with known answers."""

from __future__ import annotations

from conftest import DATA, up_problem, up_validate
from unified_planning.engines import PlanGenerationResultStatus as UPStatus
from unified_planning.environment import get_environment
from unified_planning.model.metrics import Oversubscription
from unified_planning.shortcuts import OneshotPlanner, Replanner

import up_llmflax  # noqa: F401

DOORS = DATA / "doors"


def doors():
    problem = up_problem(DOORS / "domain.pddl", DOORS / "problem.pddl")
    rooms = {o.name: o for o in problem.all_objects}
    return problem, problem.fluent("at"), rooms


def test_up_builds_the_meta_engine_variants_we_test():
    names = {n for n in get_environment().factory.engines if "llmflax" in n}
    assert {"llmflax", "oversubscription[llmflax]", "replanner[llmflax]"} <= names


def test_oversubscription_takes_the_goal_worth_most():
    problem, at, rooms = doors()
    problem.clear_goals()
    # one agent: it ends in room b (locked behind a key, worth 10) or in d (worth 3), not both
    problem.add_quality_metric(Oversubscription({at(rooms["b"]): 10, at(rooms["d"]): 3}))
    with OneshotPlanner(name="oversubscription[llmflax]") as planner:
        result = planner.solve(problem, timeout=60)
    assert result.status in (UPStatus.SOLVED_OPTIMALLY, UPStatus.SOLVED_SATISFICING)
    assert [a.action.name for a in result.plan.actions][-1] == "move"
    assert str(result.plan.actions[-1].actual_parameters[-1]) == "b"


def test_the_replanner_follows_goal_changes():
    problem, at, rooms = doors()
    problem.clear_goals()
    problem.add_goal(at(rooms["c"]))
    with Replanner(problem, name="replanner[llmflax]") as replanner:
        first = replanner.resolve(timeout=30)
        assert first.status == UPStatus.SOLVED_SATISFICING and len(first.plan.actions) == 1
        replanner.remove_goal(at(rooms["c"]))
        replanner.add_goal(at(rooms["b"]))
        second = replanner.resolve(timeout=30)
    assert second.status == UPStatus.SOLVED_SATISFICING and len(second.plan.actions) == 4
    changed = problem.clone()
    changed.clear_goals()
    changed.add_goal(at(rooms["b"]))
    assert up_validate(changed, second.plan)
