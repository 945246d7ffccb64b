"""The ``llmflax`` UP engine: factory registration, params, statuses, timeout, threads."""

from __future__ import annotations

import threading
import time

import pytest
import unified_planning
from unified_planning.engines import PlanGenerationResultStatus as Status
from unified_planning.shortcuts import (BoolType, Fluent, InstantaneousAction, IntType, Object, OneshotPlanner,
                                        Problem, UserType)

import up_llmflax  # noqa: F401  (registers the engine)
from conftest import DATA, MAZE_DOMAIN, REPO, fd_processes, fd_temp_dirs, shared_path, up_problem, up_validate
from up_llmflax.errors import ConfigError, RuleError


def solve(problem, timeout=30, **params):
    with OneshotPlanner(name="llmflax", params=params) as planner:
        return planner.solve(problem, timeout=timeout)


def test_engine_is_registered_and_credited():
    assert "llmflax" in unified_planning.environment.get_environment().factory.engines
    with OneshotPlanner(name="llmflax") as planner:
        assert planner.name == "llmflax"
        assert planner.get_credits().name == "LLM-Flax"


@pytest.mark.parametrize("config", ["pure", "ploi", "flax"])
def test_fixtures_solve_with_valid_plans(config):
    for domain, problem in [(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl"),
                            (DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")]:
        p = up_problem(domain, problem)
        res = solve(p, config=config)
        assert res.status == Status.SOLVED_SATISFICING, [m.message for m in res.log_messages]
        assert up_validate(p, res.plan)
        assert res.engine_name == "llmflax" and res.metrics["stage"]


def test_manual_rules_found_by_fingerprint_for_a_up_problem():
    p = up_problem(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    from up_llmflax.task.from_up import task_from_up
    from up_llmflax.planner import LLMFlaxPlanner

    task, _ = task_from_up(p)
    rules = LLMFlaxPlanner(rules="manual").rules_for(task)
    assert rules.provenance["method"] == "manual" and len(rules.relaxation) == 2
    assert LLMFlaxPlanner().rules_for(task).source == rules.source  # auto picks the same


def test_unsolvable_statuses():
    p = up_problem(DATA / "unsolvable" / "domain.pddl", DATA / "unsolvable" / "problem.pddl")
    assert solve(p).status == Status.UNSOLVABLE_PROVEN


def test_python_built_problem_with_odd_names():
    Loc = UserType("Place Type")
    at = Fluent("At!", BoolType(), l=Loc)
    link = Fluent("link", BoolType(), a=Loc, b=Loc)
    move = InstantaneousAction("Move To", a=Loc, b=Loc)
    move.add_precondition(at(move.parameter("a")))
    move.add_precondition(link(move.parameter("a"), move.parameter("b")))
    move.add_effect(at(move.parameter("b")), True)
    move.add_effect(at(move.parameter("a")), False)
    p = Problem("odd names")
    objs = [Object(n, Loc) for n in ["Start", "1st", "and", "end"]]
    for f in (at, link):
        p.add_fluent(f, default_initial_value=False)
    p.add_action(move)
    p.add_objects(objs)
    p.set_initial_value(at(objs[0]), True)
    for a, b in zip(objs, objs[1:]):
        p.set_initial_value(link(a, b), True)
    p.add_goal(at(objs[-1]))
    res = solve(p)
    assert res.status == Status.SOLVED_SATISFICING and len(res.plan.actions) == 3
    assert up_validate(p, res.plan)


def test_default_true_fluents_are_grounded():
    T = UserType("t")
    free = Fluent("free", BoolType(), x=T)
    done = Fluent("done", BoolType(), x=T)
    act = InstantaneousAction("mark", x=T)
    act.add_precondition(free(act.parameter("x")))
    act.add_effect(done(act.parameter("x")), True)
    p = Problem("defaults")
    a, b = Object("a", T), Object("b", T)
    p.add_fluent(free, default_initial_value=True)
    p.add_fluent(done, default_initial_value=False)
    p.add_action(act)
    p.add_objects([a, b])
    p.set_initial_value(free(b), False)
    p.add_goal(done(a))
    res = solve(p)
    assert res.status == Status.SOLVED_SATISFICING and up_validate(p, res.plan)
    p.add_goal(done(b))
    assert solve(p).status == Status.UNSOLVABLE_PROVEN


def test_unsupported_kinds_get_a_reason():
    T = UserType("t")
    level = Fluent("level", IntType(0, 10), x=T)
    p = Problem("numeric")
    x = Object("x", T)
    p.add_fluent(level, default_initial_value=0)
    p.add_object(x)
    act = InstantaneousAction("inc", y=T)
    act.add_effect(level(act.parameter("y")), level(act.parameter("y")) + 1)
    p.add_action(act)
    p.add_goal(level(x) > 3)
    res = solve(p)
    assert res.status == Status.UNSUPPORTED_PROBLEM
    assert "unsupported problem features" in res.log_messages[0].message


def test_the_problem_kind_is_computed_once_per_call(monkeypatch):
    """UP's mixins compute the kind before they hand over, and so did we: twice per call, 0.1 s
    each on a 750-object problem. Ours computes it once, and still makes the mixins' checks."""
    p = up_problem(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    calls = []
    kind = type(p).kind
    monkeypatch.setattr(type(p), "kind", property(lambda self: calls.append(1) or kind.fget(self)))
    with OneshotPlanner(name="llmflax") as planner:
        assert planner.solve(p, timeout=20).status == Status.SOLVED_SATISFICING
        assert len(calls) == 1
        final = list(planner.get_solutions(p, timeout=20))[-1]
    assert final.status == Status.SOLVED_SATISFICING and len(calls) == 2
    with OneshotPlanner(name="llmflax") as planner:
        planner.optimality_metric_required = True  # what UP's factory sets for an optimality guarantee
        with pytest.raises(unified_planning.exceptions.UPUsageError, match="no quality metrics"):
            planner.solve(p, timeout=20)


def test_conditional_effects_are_supported_and_the_plan_validates():
    T = UserType("t")
    f, g = Fluent("f", BoolType(), x=T), Fluent("g", BoolType(), x=T)
    act = InstantaneousAction("a", x=T)
    act.add_effect(g(act.parameter("x")), True, condition=f(act.parameter("x")))
    p = Problem("cond")
    o = Object("o", T)
    p.add_fluent(f, default_initial_value=True)
    p.add_fluent(g, default_initial_value=False)
    p.add_action(act)
    p.add_object(o)
    p.add_goal(g(o))
    res = solve(p)
    assert res.status == Status.SOLVED_SATISFICING and up_validate(p, res.plan)


def test_bad_params_and_bad_rule_files_fail_loudly(tmp_path):
    with pytest.raises(ConfigError, match="'rulez'"):
        with OneshotPlanner(name="llmflax", params={"rulez": "manual"}):
            pass
    with pytest.raises(ConfigError, match="config"):
        with OneshotPlanner(name="llmflax", params={"config": "fast"}):
            pass
    bad = tmp_path / "rules.json"
    bad.write_text('{"rule0": {"precond": {"islight": ["0"]}, "delete_objects": [0], "delete_effects": {}, "add_effects": {}}}')
    p = up_problem(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    with pytest.raises(RuleError) as info:
        solve(p, rules=str(bad))
    assert str(bad) in str(info.value) and "rule0.precond.islight[0]" in str(info.value)
    with pytest.raises(RuleError, match="no shipped artifact tagged 'llm'"):
        solve(p, rules="llm")
    other = REPO / "domains" / "sokomindplus" / "rules" / "manual.json"
    with pytest.raises(RuleError, match="predicates_fingerprint"):
        solve(p, rules=str(other))


def test_timeout_is_honoured_on_a_15x15_problem_without_leftovers():
    # neither plain FD nor flax with uniform scores solves this problem within 60 s (measured), so
    # 2 s certainly end in TIMEOUT
    p = up_problem(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_15x15_hard", "problem_0.pddl"))
    for config in ("pure", "flax"):
        t0 = time.monotonic()
        res = solve(p, timeout=2, config=config, scorer="uniform")
        elapsed = time.monotonic() - t0
        assert elapsed < 2.5, (config, elapsed)
        assert res.status == Status.TIMEOUT and res.plan is None, (config, [m.message for m in res.log_messages])
        assert res.metrics["status"] == "timeout" and res.metrics["stage"] == "None", config
    assert fd_processes() == []
    assert fd_temp_dirs() == []


def test_two_engines_at_once_in_threads():
    problems = [up_problem(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl"),
                up_problem(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")]
    results = [None, None]

    def work(i):
        with OneshotPlanner(name="llmflax", params={"config": "flax"}) as planner:
            results[i] = planner.solve(problems[i], timeout=30)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for p, r in zip(problems, results):
        assert r.status == Status.SOLVED_SATISFICING and up_validate(p, r.plan)


def test_output_stream_gets_the_trace():
    import io

    p = up_problem(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")
    out = io.StringIO()
    with OneshotPlanner(name="llmflax") as planner:
        planner.solve(p, timeout=30, output_stream=out)
    # a task this small is planned whole first (our loop), so the trace has that one attempt
    assert "pure: 8/8 objects -> solved" in out.getvalue() and "solved by pure" in out.getvalue()
