"""The PDDL that real domains use, through every entry point: ``either`` types, types declared
before their parents, constants, ADL conditions and effects, action costs; and one clear
"unsupported: ..." for numeric fluents and durative actions.  Plans are checked by our validator
and by unified-planning's."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import DATA, REPO, up_validate
from unified_planning.engines import PlanGenerationResultStatus as UPStatus
from unified_planning.engines import ValidationResultStatus
from unified_planning.shortcuts import (BoolType, Fluent, Forall, InstantaneousAction, IntType, MinimizeActionCosts,
                                        Not, Object, OneshotPlanner, Or, PlanValidator, Problem, UserType, Variable)

import up_llmflax  # noqa: F401
from up_llmflax.errors import PDDLParseError, UnsupportedProblemError
from up_llmflax.planner import LLMFlaxPlanner
from up_llmflax.task.from_pddl import domain_task, task_from_pddl
from up_llmflax.task.from_up import task_from_up
from up_llmflax.task.to_pddl import domain_pddl, problem_pddl
from up_llmflax.task.to_up import read_pddl
from up_llmflax.task.validate import check_plan

FEATURES = DATA / "features"


def files(name):
    return FEATURES / f"{name}_domain.pddl", FEATURES / f"{name}_problem.pddl"


def cli(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "up_llmflax.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd)


def up_cost(problem, plan):
    """UP's validator's verdict and its value of the action-cost metric.  UP's reader marks cost
    functions declared without a default UNDEFINED_INITIAL_NUMERIC, a kind its validator does not
    list although it evaluates such plans, hence the skipped kind check."""
    with PlanValidator(name="sequential_plan_validator") as validator:
        validator.skip_checks = True
        out = validator.validate(problem, plan)
    return out.status == ValidationResultStatus.VALID, next(iter(out.metric_evaluations.values()), None)


# ----------------------------------------------------------------------------- reading
def test_either_types_compile_to_a_common_supertype_and_a_static_predicate():
    task = task_from_pddl(*files("adl"))
    walk = task.schema("walk")
    assert walk.parameters[0] == ("?a", "agent")  # closest common ancestor of person and robot
    pred = "either-person-robot"
    assert task.predicates[pred] == ("agent",)
    assert any(lit.fact == (pred, "?a") for lit in walk.preconditions)
    assert {f[1] for f in task.init if f[0] == pred} == {"ann", "bob", "r2"}


def test_types_in_any_order_and_constants():
    task = task_from_pddl(*files("adl"))
    assert task.types["cleaner"] == "person" and task.types["person"] == "agent" and task.types["robot"] == "agent"
    assert task.objects["hall"] == "room" and "hall" in task.constants
    assert task.is_subtype("manager", "agent")


def test_adl_forms_are_kept_exactly_and_a_strips_view_is_derived():
    task = task_from_pddl(*files("adl"))
    assert not task.strips and task.goal_condition is not None
    walk = task.schema("walk")
    assert walk.condition[0] == "and" and any(c[0] == "or" for c in walk.condition[1:])
    assert ("in", "?a", "?to") in walk.add_effects and ("locked", "?to") in walk.del_effects  # conditional delete
    switch = task.schema("switch-on-all").relaxed_view
    assert switch.parameters[-1] == ("?r", "room") and ("lit", "?r") in switch.add_effects
    assert domain_task(files("adl")[0]).objects == {"hall": "room"}


def test_written_pddl_reads_back_to_the_same_task():
    for name in ("adl", "costs"):
        task = task_from_pddl(*files(name))
        back = read_pddl(*files(name))
        again, _ = task_from_up(back)
        assert again.content_key() == task.content_key(), name
        assert {a.name: a.cost for a in again.actions} == {a.name: a.cost for a in task.actions}


def test_parse_errors_name_the_file_the_line_and_the_kind_of_file(tmp_path):
    bad = tmp_path / "d.pddl"
    bad.write_text("(define (domain x)\n (:predicates (p ?a))\n (:action a :parameters (?x) :precondition (q ?x)"
                   " :effect (p ?x)))")
    with pytest.raises(PDDLParseError, match=r"d\.pddl: cannot parse the domain: line 3: .*unknown predicate q"):
        domain_task(bad)
    bad.write_text("(define (domain x) (:types a - b b - a))")
    with pytest.raises(PDDLParseError, match="form a cycle"):
        domain_task(bad)


@pytest.mark.parametrize("name, feature", [("numeric", "numeric fluents"), ("durative", "durative actions")])
def test_unsupported_features_are_named_by_every_entry_point(name, feature, tmp_path):
    domain, problem = files(name)
    with pytest.raises(UnsupportedProblemError, match=f"{name}_domain.pddl: unsupported: {feature}"):
        task_from_pddl(domain, problem)
    out = cli("solve", domain, problem)
    assert out.returncode == 1 and f"{domain}: unsupported: {feature}" in out.stderr, out.stderr
    out = cli("rules", "generate", "--llm-backend", "analytic", domain, "-o", tmp_path / "r.json")
    assert out.returncode == 1 and f"unsupported: {feature}" in out.stderr, out.stderr
    with pytest.raises(UnsupportedProblemError, match=f"unsupported: {feature}"):
        read_pddl(domain, problem)


def test_the_engine_answers_unsupported_problem_for_numeric_conditions():
    pos = UserType("Pos")
    fuel = Fluent("fuel", IntType())
    at = Fluent("at", BoolType(), p=pos)
    move = InstantaneousAction("move", a=pos, b=pos)
    a, b = move.parameters
    move.add_precondition(at(a))
    move.add_precondition(fuel() >= 1)
    move.add_effect(at(a), False)
    move.add_effect(at(b), True)
    move.add_decrease_effect(fuel(), 1)
    problem = Problem("fuel")
    problem.add_fluent(at, default_initial_value=False)
    problem.add_fluent(fuel, default_initial_value=3)
    problem.add_action(move)
    p1, p2 = Object("p1", pos), Object("p2", pos)
    problem.add_objects([p1, p2])
    problem.set_initial_value(at(p1), True)
    problem.add_goal(at(p2))
    with OneshotPlanner(name="llmflax") as planner:
        result = planner.solve(problem, timeout=20)
    assert result.status == UPStatus.UNSUPPORTED_PROBLEM
    assert any("numeric" in m.message.lower() or "fluents_type" in m.message.lower() for m in result.log_messages)


# ----------------------------------------------------------------------------- solving
def test_adl_problem_solves_through_the_cli_and_the_engine():
    domain, problem = files("adl")
    out = cli("solve", domain, problem)
    assert out.returncode == 0, out.stderr
    steps = [tuple(line[1:-1].split()) for line in out.stdout.splitlines() if line.startswith("(")]
    assert check_plan(task_from_pddl(domain, problem), steps).valid
    up_problem = read_pddl(domain, problem)
    with OneshotPlanner(name="llmflax") as planner:
        result = planner.solve(up_problem, timeout=30)
    assert result.status == UPStatus.SOLVED_SATISFICING and up_validate(up_problem, result.plan)


def test_action_costs_are_planned_with_and_the_plan_cost_is_reported():
    domain, problem = files("costs")
    out = cli("solve", domain, problem)
    assert out.returncode == 0, out.stderr
    # the direct road a-d costs 10, the way round 3: a search that ignores costs takes the short one
    assert out.stdout.splitlines()[-1] == "; cost = 3", out.stdout
    up_problem = read_pddl(domain, problem)
    with OneshotPlanner(name="llmflax") as planner:
        result = planner.solve(up_problem, timeout=30)
    assert result.status == UPStatus.SOLVED_SATISFICING
    valid, cost = up_cost(up_problem, result.plan)
    assert valid and cost == 3 and result.metrics["plan_cost"] == "3"


def test_a_up_problem_with_adl_and_action_costs_solves_and_validates():
    room, box = UserType("Room"), UserType("Box")
    at = Fluent("at", BoolType(), r=room)
    clean = Fluent("clean", BoolType(), b=box)
    dusty = Fluent("dusty", BoolType(), r=room)
    move = InstantaneousAction("move", a=room, b=room)
    a, b = move.parameters
    move.add_precondition(at(a))
    move.add_precondition(Or(Not(dusty(b)), dusty(a)))
    move.add_effect(at(a), False)
    move.add_effect(at(b), True)
    x = Variable("x", box)
    sweep = InstantaneousAction("sweep", r=room)
    (r,) = sweep.parameters
    sweep.add_precondition(at(r))
    sweep.add_effect(clean(x), True, condition=at(r), forall=[x])
    problem = Problem("sweep")
    for f in (at, clean, dusty):
        problem.add_fluent(f, default_initial_value=False)
    problem.add_actions([move, sweep])
    r1, r2 = Object("r1", room), Object("r2", room)
    problem.add_objects([r1, r2, Object("b1", box), Object("b2", box)])
    problem.set_initial_value(at(r1), True)
    problem.add_goal(Forall(clean(x), x))
    problem.add_goal(at(r2))
    problem.add_quality_metric(MinimizeActionCosts({move: 2, sweep: 5}))
    task, _ = task_from_up(problem)
    assert task.has_costs and not task.strips
    assert "forall" in domain_pddl(task) and "(:metric minimize (total-cost))" in problem_pddl(task)
    with OneshotPlanner(name="llmflax") as planner:
        result = planner.solve(problem, timeout=30)
    assert result.status == UPStatus.SOLVED_SATISFICING
    valid, cost = up_cost(problem, result.plan)
    assert valid and cost == 7 and result.metrics["plan_cost"] == "7"


def test_rules_generate_and_validate_read_adl_domains(tmp_path):
    domain, _ = files("adl")
    out = cli("rules", "generate", "--llm-backend", "analytic", domain, "-o", tmp_path / "rules.json")
    assert out.returncode == 0, out.stderr
    out = cli("rules", "validate", "--domain", domain, tmp_path / "rules.json")
    assert out.returncode == 0, out.stdout + out.stderr


def test_planner_loop_on_adl_task_validates_on_the_original():
    task = task_from_pddl(*files("adl"))
    result = LLMFlaxPlanner(rules="none").solve_task(task, timeout=30)
    assert result.plan is not None and check_plan(task, result.plan).valid
